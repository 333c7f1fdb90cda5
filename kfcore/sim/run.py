"""A simulated run: scene + camera + sampled trajectory, frames rendered on demand."""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Iterator, Mapping

import cv2
import numpy as np
import pandas as pd

from kfcore.camera import Camera, motion_from_relative_pose, relative
from kfcore.sim.geometry import points_in_convex
from kfcore.sim.nuisances import Nuisances, apply_photometric, occluder_footprint
from kfcore.sim.odometry import OdometryParams, WheelOdometry, odometry_params, simulate_odometry
from kfcore.sim.presets import load_scene
from kfcore.sim.render import Renderer, make_camera
from kfcore.sim.scene_model import Scene
from kfcore.sim.trajectory import Trajectory, sample_trajectory

__all__ = ["Frame", "Run", "simulate", "parse_size"]


@dataclass(frozen=True)
class Frame:
    """One simulated frame with its ground truth."""

    index: int
    timestamp: float
    image: np.ndarray
    pose: np.ndarray  # (x, y, heading)
    region: str
    kidnapped: int


def parse_size(size) -> tuple[int, int]:
    """``(width, height)`` from a pair or a ``"320x240"`` string, validated."""
    if isinstance(size, str):
        parts = size.lower().split("x")
        if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
            raise ValueError(f"size must look like 320x240, got {size!r}")
        size = (int(parts[0]), int(parts[1]))
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"size must be (width, height), got {size!r}") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise ValueError(f"image size must be between 16 and 4096 pixels a side, got {w}x{h}")
    return w, h


class Run:
    """A run of the simulator: ground truth table plus frames rendered on demand.

    Attributes
    ----------
    scene : Scene
    run_name : str
    camera : Camera
        Intrinsics at the run's image size, ``ceiling_height`` = the scene's
        default ``T_z`` (ceiling height above the camera).
    groundtruth : pandas.DataFrame
        ``index, timestamp, x, y, heading, region, kidnapped``.
    trajectory : Trajectory
        The sampled path with its timed segments.
    nuisances : Nuisances
    odometry_params : OdometryParams
        The errors of the wheel odometry (:attr:`odometry`).
    seed : int
    color : bool
    """

    def __init__(self, scene: Scene, run_name: str, *, size=(320, 240), seed: int = 0,
                 color: bool = False, nuisances: Nuisances | Mapping | None = None,
                 odometry: OdometryParams | Mapping | None = None):
        self.scene = scene
        if run_name not in scene.runs:
            known = ", ".join(scene.runs) or "none"
            raise ValueError(f"scene {scene.name!r} has no run {run_name!r}; runs: {known}")
        self.run_name = run_name
        self.spec = scene.runs[run_name]
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        self.seed = int(seed)
        self.color = bool(color)
        if nuisances is None:
            nuisances = Nuisances.from_dict(self.spec.nuisances)
        elif isinstance(nuisances, Mapping):
            nuisances = Nuisances.from_dict(nuisances)
        elif not isinstance(nuisances, Nuisances):
            raise ValueError(f"nuisances must be a Nuisances, a mapping or None, got {nuisances!r}")
        self.nuisances = nuisances
        self.odometry_params: OdometryParams = odometry_params(
            self.spec.odometry if odometry is None else odometry)
        self._odometry: WheelOdometry | None = None
        self.size = parse_size(size)
        self.camera: Camera = make_camera(scene, self.size)
        self.trajectory: Trajectory = sample_trajectory(scene, self.spec)
        self.groundtruth: pd.DataFrame = self.trajectory.table
        self._poses = self.groundtruth[["x", "y", "heading"]].to_numpy()
        self._times = self.groundtruth["timestamp"].to_numpy()
        self._flags = self.groundtruth["kidnapped"].to_numpy()
        self._renderer: Renderer | None = None

    @property
    def renderer(self) -> Renderer:
        """The renderer (its texture atlas is built on first use)."""
        if self._renderer is None:
            self._renderer = Renderer(self.scene, self.camera, color=self.color)
        return self._renderer

    @property
    def fps(self) -> float:
        return self.spec.fps

    @property
    def odometry(self) -> WheelOdometry:
        """The robot's wheel odometry at the frames' timestamps (computed on first use).

        It starts at the ground-truth pose of frame 0 and drifts as
        :attr:`odometry_params` say; carries (kidnaps) are not in it. Its seed
        is ``odometry_params.seed``, else the run's seed.
        """
        if self._odometry is None:
            self._odometry = simulate_odometry(self.trajectory.segments, self._times, self._poses[0],
                                               self.odometry_params, seed=self.seed)
        return self._odometry

    def __len__(self) -> int:
        return len(self.groundtruth)

    def __repr__(self) -> str:
        return (f"Run(scene={self.scene.name!r}, run={self.run_name!r}, frames={len(self)}, "
                f"size={self.size[0]}x{self.size[1]}, seed={self.seed})")

    def pose(self, i: int) -> np.ndarray:
        return self._poses[self._check(i)].copy()

    def _check(self, i) -> int:
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise ValueError(f"frame index must be an integer, got {i!r}")
        n = len(self)
        if not -n <= i < n:
            raise ValueError(f"frame index {i} out of range for a run of {n} frames")
        return int(i) % n

    def _blur_px(self, i: int):
        if self.nuisances.motion_blur_s <= 0 or i == 0 or self._flags[i] != 0:
            return (0.0, 0.0)
        prev, cur = self._poses[i - 1], self._poses[i]
        dt = self._times[i] - self._times[i - 1]
        if dt <= 0:
            return (0.0, 0.0)
        _, tau = motion_from_relative_pose(relative(prev, cur))
        sx, sy = self.camera.pixels_per_metre
        f = self.nuisances.motion_blur_s / dt
        return (float(tau[0] * sx * f), float(tau[1] * sy * f))

    def person_at(self, i: int):
        """Footprint of the walking person in frame ``i`` (None if not visible)."""
        i = self._check(i)
        t = float(self._times[i])
        if not self.nuisances.occluder:
            return None
        p = self.nuisances.occluder_period_s
        t0 = math.floor(t / p) * p
        j = int(np.clip(np.searchsorted(self._times, t0), 0, len(self) - 1))
        fp = occluder_footprint(self.nuisances, t, self._poses[j], self.seed)
        if fp is None:
            return None
        cur = self.scene.region_of(self._poses[i, :2])
        sp = self.scene.spaces[int(cur)]
        if not np.all(sp.contains(fp)):
            return None
        if points_inside_any(sp, self._poses[i, :2], fp):
            return None
        return fp

    def render(self, i: int) -> np.ndarray:
        """Image of frame ``i``: uint8 ``(H, W)``, or ``(H, W, 3)`` RGB with ``color``."""
        i = self._check(i)
        if self._flags[i] == 2:
            img = self._render_carried(i)
        else:
            img = self.renderer.render(self._poses[i], person=self.person_at(i))
        return apply_photometric(img, self.nuisances, index=i, timestamp=float(self._times[i]),
                                 seed=self.seed, blur_px=self._blur_px(i))

    def _render_carried(self, i: int) -> np.ndarray:
        """A frame taken while carried: the view from the nearest point on the floor plan,
        strongly blurred (the robot swings in the carrier's hands)."""
        x, y, h = self._poses[i]
        xy = np.array([x, y])
        if self.scene.region_of(xy) < 0:
            best = None
            for sp in self.scene.spaces:
                centre = sp.polygon.mean(0)
                for a, b in sp.edges():
                    e = b - a
                    t = float(np.clip((xy - a) @ e / float(e @ e), 0, 1))
                    p = a + t * e
                    p = p + 0.02 * (centre - p) / max(np.hypot(*(centre - p)), 1e-9)
                    d = float(np.hypot(*(p - xy)))
                    if best is None or d < best[0]:
                        best = (d, p)
            xy = best[1]
        img = self.renderer.render((xy[0], xy[1], h))
        return cv2.GaussianBlur(img, (0, 0), 4.0)

    def frame(self, i: int) -> Frame:
        i = self._check(i)
        row = self.groundtruth.iloc[i]
        return Frame(index=i, timestamp=float(row["timestamp"]), image=self.render(i),
                     pose=self._poses[i].copy(), region=str(row["region"]),
                     kidnapped=int(row["kidnapped"]))

    def frames(self, start: int = 0, stop: int | None = None, step: int = 1) -> Iterator[Frame]:
        """Frames rendered one at a time (never the whole video in memory)."""
        for i in range(*slice(start, stop, step).indices(len(self))):
            yield self.frame(i)

    def __iter__(self):
        return self.frames()


def points_inside_any(space, robot_xy, footprint) -> bool:
    """Whether the person would stand on the robot or in furniture."""
    if points_in_convex(footprint, np.asarray(robot_xy, float), tol=0.3):
        return True
    for f in space.furniture:
        if np.any(points_in_convex(f.footprint(), footprint, tol=0.05)):
            return True
    return False


def simulate(scene_or_name, run: str = "study", *, size=(320, 240), seed: int = 0,
             color: bool = False, nuisances=None, odometry=None) -> Run:
    """Simulate a run of a scene (a :class:`Scene`, a preset name or a scene file).

    Parameters
    ----------
    scene_or_name : Scene, str or path
        ``"paper-site"``, ``"kidnap-site"``, ``"tiny"``, a YAML/JSON file, or a Scene.
    run : str
        Name of the run in the scene (``"study"`` or ``"localize"`` in the presets).
    size : (int, int) or str
        Image ``(width, height)``, e.g. ``(320, 240)`` or ``"640x480"``.
    seed : int
        Seed of every random nuisance; same seed, same bytes.
    color : bool
        RGB frames instead of gray.
    nuisances : Nuisances or mapping, optional
        Overrides the run's ``nuisances`` block of the scene file; pass
        ``Nuisances()`` for clean frames.
    odometry : OdometryParams or mapping, optional
        Overrides the run's ``odometry`` block; ``OdometryParams.exact()``
        gives odometry without error.

    Returns
    -------
    Run
        Ground truth now, frames on demand (:meth:`Run.frames`, :meth:`Run.render`).
    """
    scene = scene_or_name if isinstance(scene_or_name, Scene) else load_scene(scene_or_name)
    return Run(scene, run, size=size, seed=seed, color=color, nuisances=nuisances,
               odometry=odometry)
