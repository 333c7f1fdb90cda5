"""The scene model of the simulator: the dataclasses a scene file becomes.

A scene describes a building (rooms and corridors as convex floor polygons,
doorways joining them, ceilings, walls, furniture, ceiling objects), the camera
on the robot, and named runs (waypoint paths at a frame rate). The parser
(:mod:`kfcore.sim.scene`) fills these; the trajectory planner, the renderer and
the texture maker read them. Schema: ``docs/scene-schema.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Mapping

import numpy as np

from kfcore.sim.geometry import points_in_convex, polygon_area, segment_point_distance

__all__ = [
    "SceneError", "Surface", "CeilingObject", "Furniture", "WallFeature", "Space", "Doorway",
    "CameraSpec", "Step", "RunSpec", "Scene", "shared_edge",
    "CEILING_OBJECT_MODELS", "FURNITURE_KINDS", "STEP_KINDS", "SPACE_KINDS", "TEXTURE_ANCHORS",
]

#: Built-in ceiling object models and their default size (metres, along x and y).
CEILING_OBJECT_MODELS = {
    "lamp_panel": (1.2, 0.3),
    "square_lamp": (0.6, 0.6),
    "ac_outlet": (0.6, 0.6),
    "smoke_detector": (0.12, 0.12),
    "sprinkler": (0.06, 0.06),
}
FURNITURE_KINDS = ("cupboard", "shelf", "box")
STEP_KINDS = ("goto", "turn", "pause", "coverage", "kidnap", "speed")
SPACE_KINDS = ("room", "corridor")
#: Where a surface's texture is laid from (see :class:`Surface`).
TEXTURE_ANCHORS = ("world", "corner", "centre")


class SceneError(ValueError):
    """A scene description problem; the message names the key path and line."""


# ---------------------------------------------------------------------------
# dataclasses
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Surface:
    """How a ceiling or a wall looks: a scikit-image photograph, tiled and tinted.

    ``tint`` multiplies the RGB channels (gray output uses its luminance);
    ``tile`` is the size of one texture tile in metres; ``contrast`` scales
    the texture around its mean. ``anchor`` says where the texture is laid
    from: ``world`` (fixed to the building; every wall gets its own
    pseudo-random phase), ``corner`` (from the space's lowest ``x, y`` corner
    and each wall's start, so two spaces of the same shape look exactly
    alike) or ``centre`` (a tile corner at the space's centre and at each
    wall's middle: the mirrored tiling is then symmetric under a 180 degree
    turn about the centre); ``offset`` shifts the texture from there, metres
    (``x, y`` on a ceiling; along the wall and up on a wall).
    """

    texture: str
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    tile: float = 2.0
    contrast: float = 1.0
    anchor: str = "world"
    offset: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class CeilingObject:
    """A flat object on the ceiling (lamp panel, AC outlet, smoke detector...)."""

    model: str
    at: tuple[float, float]
    angle_deg: float = 0.0
    size: tuple[float, float] | None = None

    @property
    def extent(self) -> tuple[float, float]:
        return self.size or CEILING_OBJECT_MODELS[self.model]


@dataclass(frozen=True)
class Furniture:
    """A vertical box standing on the floor (cupboard, shelf)."""

    kind: str
    box: tuple[float, float, float, float]  # x0, y0, x1, y1 before rotation
    height: float
    surface: Surface
    angle_deg: float = 0.0

    def footprint(self) -> np.ndarray:
        """Corners ``(4, 2)`` counter-clockwise, rotated about the box centre."""
        x0, y0, x1, y1 = self.box
        c = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
        pts = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float) - c
        a = math.radians(self.angle_deg)
        r = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        return pts @ r.T + c


@dataclass(frozen=True)
class WallFeature:
    """A window or a closed door painted on a wall of a space."""

    kind: str  # "window" or "door"
    at: tuple[float, float]
    width: float
    bottom: float
    top: float


@dataclass(frozen=True)
class Space:
    """A room or corridor: a convex floor polygon (counter-clockwise) and its looks."""

    name: str
    kind: str
    polygon: np.ndarray
    ceiling: Surface
    walls: Surface
    ceiling_height: float | None = None
    ceiling_objects: tuple[CeilingObject, ...] = ()
    furniture: tuple[Furniture, ...] = ()
    wall_features: tuple[WallFeature, ...] = ()

    @property
    def area(self) -> float:
        return polygon_area(self.polygon)

    def contains(self, points, *, tol: float = 1e-9) -> np.ndarray:
        return points_in_convex(self.polygon, points, tol=tol)

    def edges(self):
        p = self.polygon
        return list(zip(p, np.roll(p, -1, axis=0)))


@dataclass(frozen=True)
class Doorway:
    """An opening in the wall shared by two spaces, centred at ``at``."""

    between: tuple[str, str]
    at: tuple[float, float]
    width: float
    height: float


@dataclass(frozen=True)
class CameraSpec:
    """The camera on the robot: height above the floor, field of view, tilt, lens distortion
    (``k1, k2, p1, p2, k3``: OpenCV's model, as in :class:`kfcore.camera.Camera`)."""

    height: float = 0.15
    fov_deg: float = 100.0
    tilt_deg: float = 0.0
    tilt_azimuth_deg: float = 0.0
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0


@dataclass(frozen=True)
class Step:
    """One step of a path.

    kinds: ``goto`` (``to=(x, y)``, drive straight after turning in place to
    face it), ``turn`` (``angle`` degrees in place, ``rate`` deg/s),
    ``pause`` (``seconds``), ``coverage`` (boustrophedon sweep of ``space``
    with lanes ``spacing`` apart, ``margin`` from walls and furniture),
    ``kidnap`` (lift the robot and put it down at ``to=(x, y)`` facing
    ``heading`` degrees after ``seconds`` of carrying), ``speed`` (new default
    ``speed`` m/s and/or turn ``rate`` deg/s).
    """

    kind: str
    params: Mapping[str, Any]
    path: str  # key path in the scene file, for error messages
    line: int | None = None


@dataclass(frozen=True)
class RunSpec:
    """A named run: start pose, frame rate, steps, what to do with carried frames.

    ``nuisances`` and ``odometry`` are the scene file's blocks (plain data,
    validated by :class:`kfcore.sim.Nuisances` and
    :class:`kfcore.sim.odometry.OdometryParams`).
    """

    name: str
    fps: float
    start: tuple[float, float, float]  # x, y, heading (radians)
    steps: tuple[Step, ...]
    speed: float = 0.25
    turn_rate_deg: float = 30.0
    keep_carried: bool = False
    nuisances: Mapping[str, Any] = field(default_factory=dict)
    odometry: Mapping[str, Any] = field(default_factory=dict)
    line: int | None = None  # of the run in the scene file, for error messages


@dataclass(frozen=True)
class Scene:
    """A whole building with its camera and runs (see ``docs/scene-schema.md``).

    ``ceiling_height`` is the site default, metres above the floor; a space
    may override it, but the camera model of a run (and hence a keyframe map's
    metres) uses the default: ``T_z = ceiling_height - camera.height``.
    """

    name: str
    ceiling_height: float
    camera: CameraSpec
    spaces: tuple[Space, ...]
    doorways: tuple[Doorway, ...]
    runs: Mapping[str, RunSpec]
    description: str = ""
    source: str = "<dict>"
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False)

    @property
    def tz(self) -> float:
        """``T_z``: the default ceiling height above the camera."""
        return self.ceiling_height - self.camera.height

    def space(self, name: str) -> Space:
        for s in self.spaces:
            if s.name == name:
                return s
        raise KeyError(name)

    def space_height(self, space: Space) -> float:
        return space.ceiling_height if space.ceiling_height is not None else self.ceiling_height

    def region_of(self, points) -> np.ndarray:
        """Index of the space containing each point ``(..., 2)``, -1 outside."""
        pts = np.asarray(points, dtype=float)
        out = np.full(pts.shape[:-1], -1, dtype=int)
        for i, s in enumerate(self.spaces):
            out = np.where((out < 0) & s.contains(pts, tol=1e-6), i, out)
        return out

    def bounds(self) -> tuple[float, float, float, float]:
        allp = np.concatenate([s.polygon for s in self.spaces])
        return (float(allp[:, 0].min()), float(allp[:, 1].min()),
                float(allp[:, 0].max()), float(allp[:, 1].max()))

    def to_dict(self) -> dict:
        """The scene as plain data (what ``scene.yaml`` holds), loadable again."""
        return _plain(self.raw)


def _plain(obj):
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def shared_edge(a: Space, b: Space, point, *, tol: float = 0.02):
    """The edge of ``a`` through ``point`` that ``b`` also has an edge along, or None."""
    pt = np.asarray(point, dtype=float)
    for pa, qa in a.edges():
        if segment_point_distance(pa, qa, pt) > tol:
            continue
        for pb, qb in b.edges():
            if segment_point_distance(pb, qb, pt) <= tol:
                ea = (qa - pa) / np.hypot(*(qa - pa))
                eb = (qb - pb) / np.hypot(*(qb - pb))
                if abs(ea[0] * eb[1] - ea[1] * eb[0]) < 1e-6:
                    return (pa, qa), (pb, qb)
    return None
