"""Wheel odometry in map building (issue #9, part 6): verifying links and the metric scale per place.

Real robots have encoders. ``kf build --odometry FILE`` reads their poses (a
TUM file with one pose per frame, as the simulator's ``odometry.tum``) and
uses them twice:

1. **to verify the chain links**: the link between two keyframes must turn as
   the wheels turned between their frames (within ``heading_tolerance_deg``
   plus ``heading_drift_deg_per_m`` per metre driven) and move in the same
   direction (within ``direction_tolerance_deg``) by a length whose ratio to
   the wheels' lies in ``scale_range`` (the ceiling may be higher or lower
   than the camera file says). A link that disagrees is not used: the map
   breaks there, and the segment after it is anchored only by a verified
   anchor (:func:`kfcore.mapping.chain.segment_anchors`);
2. **to measure the metric scale of each place**: the camera file gives one
   ceiling height, and a room whose ceiling is higher looks smaller, so its
   links come out short by the ratio of the heights. For every place of the
   map (:func:`kfcore.mapping.places.places_from_structure`), the median
   ratio of wheel distance to link length over its links (those longer than
   ``min_baseline_m``), divided by the median over the whole map (so that
   the wheels' own scale error cancels and the camera file's height holds for
   the ceiling travelled under most), is its scale when it differs from 1 by more than
   :data:`SCALE_SIGNIFICANCE` standard errors (otherwise the camera file's
   height stands: noisy wheels must not rescale a room that is right); every
   link is multiplied by the scale of its place before the pose graph (the map records it per keyframe in
   ``provenance["odometry"]["keyframe_scale"]``).

Without odometry the map is built as before, on the camera file's single
ceiling height, and its health report says which height it assumed.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math

import numpy as np

from kfcore.camera import relative, wrap_angle
from kfcore.io.tum import read_tum
from kfcore.parameters import Parameters, number

__all__ = ["OdometryParams", "OdometryPoses", "read_odometry", "LinkOdometryCheck",
           "check_link_with_odometry", "link_scale_ratios", "scaled", "link_scale",
           "verify_chain_with_odometry", "place_scales"]


#: A place's measured scale replaces 1 only when it is this many standard errors away from it.
SCALE_SIGNIFICANCE = 3.0


@dataclass(frozen=True)
class OdometryParams(Parameters):
    """How map building uses wheel odometry (module docstring).

    Parameters
    ----------
    heading_tolerance_deg : float
        Largest difference of a link's turn from the wheels' (degrees) ...
    heading_drift_deg_per_m : float
        ... plus this much per metre driven between the two frames.
    direction_tolerance_deg : float
        Largest angle between a link's direction of motion and the wheels'
        (links shorter than ``min_baseline_m`` are not checked for it).
    scale_low, scale_high : float
        The ratio of wheel distance to link length a link may have (ceilings
        lower / higher than the camera file's); outside it the link is not used.
    min_baseline_m : float
        Links shorter than this (wheel distance) are checked for their turn
        only and do not measure the scale.
    """

    heading_tolerance_deg: float = number(3.0, low=0.0, low_open=True, unit="deg")
    heading_drift_deg_per_m: float = number(2.0, low=0.0, unit="deg")
    direction_tolerance_deg: float = number(20.0, low=0.0, high=180.0, low_open=True,
                                            unit="deg")
    scale_low: float = number(0.6, low=0.0, low_open=True)
    scale_high: float = number(1.7, low=1.0)
    min_baseline_m: float = number(0.3, low=0.0, low_open=True, unit="m")


@dataclass(frozen=True)
class OdometryPoses:
    """Odometry poses, one per frame of the video (frame index -> row)."""

    poses: np.ndarray
    timestamps: np.ndarray
    path: str

    def __len__(self) -> int:
        return len(self.poses)

    def motion(self, frame_a: int, frame_b: int) -> np.ndarray:
        """The wheels' relative pose of frame ``b`` in frame ``a``'s body frame."""
        return relative(self.poses[int(frame_a)], self.poses[int(frame_b)])

    def distance(self, frame_a: int, frame_b: int) -> float:
        """Distance driven between two frames (sum of the steps, metres)."""
        a, b = sorted((int(frame_a), int(frame_b)))
        steps = np.diff(self.poses[a:b + 1, :2], axis=0)
        return float(np.hypot(steps[:, 0], steps[:, 1]).sum())


def read_odometry(path, *, n_frames: int, frame_timestamps=None) -> OdometryPoses:
    """Read a TUM odometry file with one pose per frame; a one-line ValueError otherwise.

    Parameters
    ----------
    path : path
    n_frames : int
        Frames of the video: the file must have exactly as many poses.
    frame_timestamps : array_like, optional
        The frames' timestamps (seconds, e.g. from ``frames.csv``); the file's
        must match them within a millisecond.
    """
    traj = read_tum(path)
    if len(traj.poses) != int(n_frames):
        raise ValueError(f"odometry file {path} has {len(traj.poses)} poses for {n_frames} "
                         "frames: it must have one pose per frame")
    if frame_timestamps is not None:
        ts = np.asarray(frame_timestamps, np.float64)
        if ts.shape == traj.timestamps.shape:
            bad = np.flatnonzero(np.abs(ts - traj.timestamps) > 1e-3)
            if bad.size:
                j = int(bad[0])
                raise ValueError(f"odometry file {path}: pose {j} has timestamp "
                                 f"{traj.timestamps[j]:.6f} s but frame {j} was taken at "
                                 f"{ts[j]:.6f} s; the odometry must be sampled at the frames")
    if not np.isfinite(traj.poses).all():
        raise ValueError(f"odometry file {path} has non-finite poses")
    return OdometryPoses(poses=np.asarray(traj.poses, np.float64),
                         timestamps=np.asarray(traj.timestamps, np.float64), path=str(path))


@dataclass(frozen=True)
class LinkOdometryCheck:
    """What the wheels say of one link: agreement, and the scale ratio it measures."""

    agrees: bool
    why: str | None
    scale_ratio: float | None
    wheel_distance_m: float


def check_link_with_odometry(link_pose, frame_a: int, frame_b: int, odometry: OdometryPoses,
                             params: OdometryParams = OdometryParams()) -> LinkOdometryCheck:
    """Whether a link's relative pose agrees with the wheels between its two frames."""
    rel = np.asarray(link_pose, np.float64)
    wheels = odometry.motion(frame_a, frame_b)
    driven = odometry.distance(frame_a, frame_b)
    turn_err = abs(math.degrees(float(wrap_angle(rel[2] - wheels[2]))))
    allowed = params.heading_tolerance_deg + params.heading_drift_deg_per_m * driven
    if turn_err > allowed:
        return LinkOdometryCheck(False, f"turns {turn_err:.1f} deg away from the wheels "
                                        f"(allowed {allowed:.1f})", None, driven)
    wheel_len = math.hypot(wheels[0], wheels[1])
    link_len = math.hypot(rel[0], rel[1])
    if wheel_len < params.min_baseline_m:
        return LinkOdometryCheck(True, None, None, driven)
    cos = (rel[0] * wheels[0] + rel[1] * wheels[1]) / max(link_len * wheel_len, 1e-12)
    direction = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
    if direction > params.direction_tolerance_deg:
        return LinkOdometryCheck(False, f"moves {direction:.0f} deg away from the wheels' "
                                        "direction", None, driven)
    ratio = wheel_len / max(link_len, 1e-12)
    if not params.scale_low <= ratio <= params.scale_high:
        return LinkOdometryCheck(False, f"is {1 / ratio:.2f} times the wheels' length "
                                        f"(a period of a repeated pattern?)", None, driven)
    return LinkOdometryCheck(True, None, ratio, driven)


def link_scale_ratios(links, frame_indices, odometry: OdometryPoses,
                      params: OdometryParams = OdometryParams()) -> list[LinkOdometryCheck]:
    """:func:`check_link_with_odometry` of every link (``src``/``dst`` are keyframes)."""
    fi = np.asarray(frame_indices)
    return [check_link_with_odometry(l.relative_pose, fi[l.src], fi[l.dst], odometry, params)
            for l in links]


def scaled(link, scale: float):
    """A copy of a link whose translation is multiplied by ``scale``."""
    rel = np.asarray(link.relative_pose, np.float64).copy()
    rel[:2] *= scale
    return replace(link, relative_pose=rel)


def verify_chain_with_odometry(links, frame_indices, segments, windows, odometry: OdometryPoses,
                               params: OdometryParams = OdometryParams()):
    """Reject the chain links the wheels disagree with; the map breaks at each of them.

    Returns
    -------
    links : list of MapLink
        The same links, a rejected one with ``verified=False`` and a note.
    segments : numpy.ndarray
        The segments with a new one starting after every rejected link.
    windows : list of SimilarityWindow
        The windows, the check of a rejected link's window saying why.
    n_rejected : int
    """
    checks = link_scale_ratios(links, frame_indices, odometry, params)
    rejected = set()
    out = []
    for link, check in zip(links, checks):
        if link.kind == "chain" and not check.agrees:
            rejected.add(link.dst)
            out.append(replace(link, verified=False,
                               note=f"rejected by the wheel odometry: the link {check.why}"))
        else:
            out.append(link)
    seg = np.asarray(segments, np.int32).copy()
    if rejected:
        breaks = np.zeros(len(seg), np.int32)
        breaks[1:] = (np.diff(seg) > 0).astype(np.int32)
        for dst in rejected:
            breaks[dst] = 1
        seg = np.cumsum(breaks).astype(np.int32)
    new_windows = []
    for w in windows:
        note = next((l.note for l in out if not l.verified and l.src == w.keyframe), None)
        new_windows.append(replace(w, check=note) if note else w)
    return out, seg, new_windows, len(rejected)


def place_scales(place_of_keyframe, links, frame_indices, odometry: OdometryPoses,
                 params: OdometryParams = OdometryParams()) -> tuple[np.ndarray, dict]:
    """Metric scale of every keyframe: the median wheel / link length ratio of its place.

    Parameters
    ----------
    place_of_keyframe : (K,) int
        The place of each keyframe (e.g. ``PlaceGraph.place_of_keyframe``).
    links : list of MapLink
        The verified links measured against the wheels.

    Returns
    -------
    keyframe_scale : (K,) float
        1 where nothing measured it, or where the measurement does not differ
        from 1 beyond its standard error.
    per_place : dict
        place index -> ``{"scale": s, "links": n}`` (JSON-able, string keys).
    """
    place = np.asarray(place_of_keyframe)
    used = [l for l in links if l.verified]
    checks = link_scale_ratios(used, frame_indices, odometry, params)
    ratios: dict[int, list[float]] = {}
    for link, check in zip(used, checks):
        if check.scale_ratio is None or place[link.src] != place[link.dst]:
            continue
        ratios.setdefault(int(place[link.src]), []).append(check.scale_ratio)
    # relative to the median over the whole map: the wheels' own scale error (a tyre
    # a percent off) cancels, and the camera file's height is taken as right for the
    # ceiling the robot travelled under most
    everything = [r for values in ratios.values() for r in values]
    reference = float(np.median(everything)) if everything else 1.0
    scale = np.ones(len(place))
    per_place = {}
    for p in np.unique(place):
        values = np.asarray(ratios.get(int(p), []), np.float64) / reference
        s, se = 1.0, float("nan")
        if values.size:
            median = float(np.median(values))
            # the standard error of the median (robust spread / sqrt(n)); a place keeps the
            # camera file's height unless the wheels say otherwise beyond their own noise
            se = 1.4826 * float(np.median(np.abs(values - median))) / math.sqrt(values.size)
            if values.size >= 2 and abs(median - 1.0) > SCALE_SIGNIFICANCE * max(se, 1e-3):
                s = median
        scale[place == p] = s
        per_place[str(int(p))] = {"scale": s, "links": int(values.size),
                                  "standard_error": None if not math.isfinite(se) else se,
                                  "wheel_scale": reference}
    return scale, per_place


def link_scale(link, keyframe_scale) -> float:
    """The scale of a link: the mean of its two keyframes' scales."""
    return 0.5 * (float(keyframe_scale[link.src]) + float(keyframe_scale[link.dst]))
