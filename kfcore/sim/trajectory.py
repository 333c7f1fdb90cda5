"""Robot paths from waypoints, coverage sweeps and kidnaps, sampled at a frame rate.

A path is a list of timed segments (drive straight, turn in place, pause,
carried by a person); frames are taken at ``t = k / fps``. Driving is only
allowed through free floor: a segment that leaves the building, goes through
a wall instead of a doorway, or into furniture is an error naming the step.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import pandas as pd

from kfcore.camera import wrap_angle
from kfcore.sim.geometry import points_in_convex
from kfcore.sim.scene_model import RunSpec, Scene, SceneError, Space, Step

__all__ = ["Segment", "Trajectory", "plan_run", "coverage_waypoints", "sample_trajectory",
           "frame_count", "MAX_FRAMES_PER_RUN"]

#: Kidnap flags of a frame.
NORMAL, PUT_DOWN, CARRIED = 0, 1, 2

#: The most frames a run may produce (counting those taken while carried), about 18.5 hours
#: at 3 frames/s; checked when the run is planned, before anything is rendered or written.
MAX_FRAMES_PER_RUN = 200_000


@dataclass(frozen=True)
class Segment:
    """A timed piece of a path: poses interpolate linearly from ``start`` to ``end``.

    ``kind`` is ``drive``, ``turn``, ``pause`` or ``carry``; ``step`` names
    the scene step it came from.
    """

    kind: str
    t0: float
    t1: float
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    step: str = ""

    def pose_at(self, t: np.ndarray) -> np.ndarray:
        d = self.t1 - self.t0
        a = np.clip((t - self.t0) / d, 0.0, 1.0) if d > 0 else np.ones_like(t)
        x0, y0, h0 = self.start
        x1, y1, h1 = self.end
        dh = h1 - h0  # already unwrapped by construction
        return np.stack([x0 + a * (x1 - x0), y0 + a * (y1 - y0),
                         np.asarray(wrap_angle(h0 + a * dh))], axis=-1)


@dataclass(frozen=True)
class Trajectory:
    """A sampled run: one row per kept frame, and the segments it came from."""

    table: pd.DataFrame  # index, timestamp, x, y, heading, region, kidnapped
    segments: tuple[Segment, ...]
    fps: float
    duration: float

    def __len__(self) -> int:
        return len(self.table)


def coverage_waypoints(space: Space, *, spacing: float = 0.5, margin: float = 0.5,
                       along: str = "x", start=None) -> list[tuple[float, float]]:
    """Boustrophedon lanes sweeping a convex space, kept ``margin`` from walls and furniture.

    Lanes run along ``along`` (``"x"`` or ``"y"``), ``spacing`` apart. A lane
    that meets an (inflated) furniture footprint is shortened from the side
    that piece of furniture is on. The sweep starts at the corner nearest
    ``start``. Returns the lane ends in driving order.
    """
    poly = space.polygon
    ax = 0 if along == "x" else 1
    ox = 1 - ax
    lo, hi = poly[:, ox].min() + margin, poly[:, ox].max() - margin
    if hi < lo:
        raise ValueError(f"space {space.name!r} is too small for a coverage sweep with margin {margin} m")
    n = max(1, int(math.floor((hi - lo) / spacing + 1e-9)) + 1)
    offsets = lo + (hi - lo - (n - 1) * spacing) / 2 + spacing * np.arange(n)
    lanes = []
    for c in offsets:
        a, b = _chord(poly, ox, c)
        if a is None:
            continue
        a, b = a + margin, b - margin
        for f in space.furniture:
            fp = f.footprint()
            flo, fhi = fp[:, ox].min() - margin, fp[:, ox].max() + margin
            if not (flo <= c <= fhi):
                continue
            alo, ahi = fp[:, ax].min() - margin, fp[:, ax].max() + margin
            if ahi <= a or alo >= b:
                continue
            if (alo + ahi) / 2 < (a + b) / 2:
                a = max(a, ahi)
            else:
                b = min(b, alo)
        if b - a > 0.05:
            lanes.append((a, b, c))
    if not lanes:
        raise ValueError(f"space {space.name!r} leaves no room for a coverage sweep")
    pts = []
    for a, b, c in lanes:
        p, q = [0.0, 0.0], [0.0, 0.0]
        p[ax], p[ox], q[ax], q[ox] = a, c, b, c
        pts.append((tuple(p), tuple(q)))
    start = np.asarray(start if start is not None else pts[0][0], dtype=float)
    # Choose the corner to begin with: first or last lane, from either end.
    best = None
    for order in (pts, pts[::-1]):
        for flip in (False, True):
            first = order[0][1] if flip else order[0][0]
            d = float(np.hypot(*(np.asarray(first) - start)))
            if best is None or d < best[0]:
                best = (d, order, flip)
    _, order, flip = best
    out = []
    for i, (p, q) in enumerate(order):
        if (i % 2 == 1) != flip:
            p, q = q, p
        out.extend([p, q])
    return out


def _chord(poly, ox, c):
    """Extent along the other axis of the convex polygon at coordinate ``c`` on axis ``ox``."""
    ax = 1 - ox
    vals = []
    for p, q in zip(poly, np.roll(poly, -1, axis=0)):
        if (p[ox] - c) * (q[ox] - c) <= 0 and p[ox] != q[ox]:
            t = (c - p[ox]) / (q[ox] - p[ox])
            vals.append(p[ax] + t * (q[ax] - p[ax]))
        elif p[ox] == q[ox] == c:
            vals.extend([p[ax], q[ax]])
    if len(vals) < 2:
        return None, None
    return min(vals), max(vals)


def _error(step: Step | None, scene: Scene, message: str) -> SceneError:
    if step is None:
        return SceneError(f"{scene.source}: {message}")
    where = f"{scene.source}:{step.line}" if step.line and scene.source != "<dict>" else scene.source
    return SceneError(f"{where}: {step.path}: {message}")


def _check_drive(scene: Scene, p0, p1, step: Step | None):
    """A straight drive must stay on free floor and change space only through doorways."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    dist = float(np.hypot(*(p1 - p0)))
    n = max(2, int(math.ceil(dist / 0.02)) + 1)
    pts = p0 + np.linspace(0, 1, n)[:, None] * (p1 - p0)
    reg = scene.region_of(pts)
    if np.any(reg < 0):
        bad = pts[np.argmax(reg < 0)]
        raise _error(step, scene, f"the path leaves the building near ({bad[0]:.2f}, {bad[1]:.2f})")
    for i in np.flatnonzero(reg[1:] != reg[:-1]):
        a, b = scene.spaces[reg[i]].name, scene.spaces[reg[i + 1]].name
        mid = (pts[i] + pts[i + 1]) / 2
        ok = False
        for d in scene.doorways:
            if set(d.between) == {a, b} and float(np.hypot(*(mid - np.asarray(d.at)))) <= d.width / 2:
                ok = True
        if not ok:
            raise _error(step, scene, f"the path goes through the wall between {a!r} and {b!r} at "
                                      f"({mid[0]:.2f}, {mid[1]:.2f}), not through a doorway")
    for s in scene.spaces:
        for f in s.furniture:
            inside = points_in_convex(f.footprint(), pts, tol=0.05)
            if np.any(inside):
                bad = pts[np.argmax(inside)]
                raise _error(step, scene, f"the path runs into a {f.kind} of {s.name!r} near "
                                          f"({bad[0]:.2f}, {bad[1]:.2f})")


def plan_run(scene: Scene, run: RunSpec) -> list[Segment]:
    """Timed segments of a run (checked against walls, doorways and furniture)."""
    segs: list[Segment] = []
    t = 0.0
    x, y, h = run.start
    speed, rate = run.speed, math.radians(run.turn_rate_deg)

    def turn_to(target_h, step, r=None):
        nonlocal t, h
        dh = float(wrap_angle(target_h - h))
        if abs(dh) < 1e-9:
            return
        dur = abs(dh) / (r or rate)
        segs.append(Segment("turn", t, t + dur, (x, y, h), (x, y, h + dh), step.path))
        t += dur
        h = float(wrap_angle(h + dh))

    def drive_to(tx, ty, step, v=None):
        nonlocal t, x, y
        d = math.hypot(tx - x, ty - y)
        if d < 1e-9:
            return
        _check_drive(scene, (x, y), (tx, ty), step)
        turn_to(math.atan2(ty - y, tx - x), step)
        dur = d / (v or speed)
        segs.append(Segment("drive", t, t + dur, (x, y, h), (tx, ty, h), step.path))
        t += dur
        x, y = tx, ty

    for step in run.steps:
        p = step.params
        if step.kind == "goto":
            drive_to(*p["to"], step, p.get("speed"))
        elif step.kind == "turn":
            r = math.radians(p["rate"]) if "rate" in p else rate
            dh = math.radians(p["angle"])
            dur = abs(dh) / r
            if dur > 0:
                segs.append(Segment("turn", t, t + dur, (x, y, h), (x, y, h + dh), step.path))
                t += dur
                h = float(wrap_angle(h + dh))
        elif step.kind == "pause":
            segs.append(Segment("pause", t, t + p["seconds"], (x, y, h), (x, y, h), step.path))
            t += p["seconds"]
        elif step.kind == "speed":
            speed = p["speed"]
            if "rate" in p:
                rate = math.radians(p["rate"])
        elif step.kind == "coverage":
            space = scene.space(p["space"])
            try:
                wps = coverage_waypoints(space, spacing=p["spacing"], margin=p["margin"],
                                         along=p["along"], start=(x, y))
            except ValueError as exc:
                raise _error(step, scene, str(exc)) from None
            for wx, wy in wps:
                drive_to(wx, wy, step, p.get("speed"))
        elif step.kind == "kidnap":
            tx, ty = p["to"]
            th = p["heading"]
            dh = float(wrap_angle(th - h))
            segs.append(Segment("carry", t, t + p["seconds"], (x, y, h), (tx, ty, h + dh), step.path))
            t += p["seconds"]
            x, y, h = tx, ty, float(wrap_angle(th))
    if not segs:
        raise _error(None, scene, f"run {run.name!r} does not move: its path is empty")
    n = frame_count(t, run.fps)
    if n > MAX_FRAMES_PER_RUN:
        where = f"{scene.source}:{run.line}" if run.line and scene.source != "<dict>" else scene.source
        raise SceneError(f"{where}: runs.{run.name}: the run would produce {_count(n)} frames "
                         f"({_count(t)} s at {run.fps:g} frames/s); a run may produce at most "
                         f"{MAX_FRAMES_PER_RUN:,} frames")
    return segs


def frame_count(duration: float, fps: float) -> int:
    """Frames sampled at ``k / fps`` over ``[0, duration]`` (the carried ones included).

    Astronomical counts are clipped at 10**18 (they are refused anyway).
    """
    x = duration * fps
    if not math.isfinite(x) or x > 1e18:
        return 10**18
    return int(math.floor(x + 1e-9)) + 1


def _count(v: float) -> str:
    return f"{v:,.0f}" if v < 1e9 else f"{v:.3g}"


def sample_trajectory(scene: Scene, run: RunSpec, segments=None) -> Trajectory:
    """Frames at ``k / fps`` along the run's segments, with region and kidnap flags.

    ``kidnapped`` is 0 normally, 2 while carried (those rows only when
    ``run.keep_carried``), and 1 on the first frame after the robot is put down.
    """
    segs = list(segments if segments is not None else plan_run(scene, run))
    duration = segs[-1].t1
    n = frame_count(duration, run.fps)
    if n > MAX_FRAMES_PER_RUN:  # segments given by the caller, not planned here
        raise SceneError(f"{scene.source}: runs.{run.name}: the run would produce {_count(n)} frames; "
                         f"a run may produce at most {MAX_FRAMES_PER_RUN:,} frames")
    times = np.arange(n) / run.fps
    ends = np.array([s.t1 for s in segs])
    which = np.minimum(np.searchsorted(ends, times, side="right"), len(segs) - 1)
    # a time exactly at a segment end belongs to the next segment (if any)
    poses = np.empty((n, 3))
    flags = np.zeros(n, dtype=np.int64)
    for k, seg in enumerate(segs):
        sel = which == k
        if np.any(sel):
            poses[sel] = seg.pose_at(times[sel])
            if seg.kind == "carry":
                flags[sel] = CARRIED
    # the first frame at or after a carry's end is the put-down frame
    for k, seg in enumerate(segs):
        if seg.kind == "carry":
            after = np.flatnonzero((times >= seg.t1 - 1e-9) & (flags != CARRIED))
            if len(after):
                flags[after[0]] = PUT_DOWN
    region_idx = scene.region_of(poses[:, :2])
    names = np.array([scene.spaces[i].name if i >= 0 else "outside" for i in region_idx], dtype=object)
    keep = np.ones(n, dtype=bool) if run.keep_carried else flags != CARRIED
    table = pd.DataFrame({
        "index": np.arange(int(keep.sum()), dtype=np.int64),
        "timestamp": times[keep],
        "x": poses[keep, 0],
        "y": poses[keep, 1],
        "heading": poses[keep, 2],
        "region": names[keep].astype(str),
        "kidnapped": flags[keep],
    })
    return Trajectory(table=table, segments=tuple(segs), fps=run.fps, duration=duration)
