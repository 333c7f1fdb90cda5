"""Scene files of the simulator: the YAML/JSON schema, validation, parsing.

The file is read into the dataclasses of :mod:`kfcore.sim.scene_model`
(re-exported here). The schema is documented in ``docs/scene-schema.md``.
Every error names the key path and, for files, the line:
``scene.yaml:23: spaces[1].polygon: ...``. Every run is planned at load
time, so a path through a wall or into furniture is a load-time error.

JSON files are read by the same YAML parser (JSON is YAML), so they get line
numbers too.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from kfcore.camera import Camera
from kfcore.yaml_files import YamlFileError, read_yaml
from kfcore.sim.geometry import (clip_convex, is_convex, make_ccw, points_in_convex, polygon_area,
                                 segment_point_distance)
from kfcore.sim.nuisances import Nuisances
from kfcore.sim.odometry import OdometryParams
from kfcore.sim.scene_model import (
    CEILING_OBJECT_MODELS, FURNITURE_KINDS, SPACE_KINDS, STEP_KINDS, TEXTURE_ANCHORS, CameraSpec,
    CeilingObject, Doorway, Furniture, RunSpec, Scene, SceneError, Space, Step, Surface,
    WallFeature, shared_edge,
)
from kfcore.sim.scene_model import _plain
from kfcore.sim.synthetic import TEXTURES
from kfcore.sim.trajectory import plan_run

__all__ = [
    "SceneError", "Surface", "CeilingObject", "Furniture", "WallFeature", "Space", "Doorway",
    "CameraSpec", "Step", "RunSpec", "Scene", "parse_scene", "read_scene_file",
    "CEILING_OBJECT_MODELS", "FURNITURE_KINDS", "STEP_KINDS", "shared_edge",
    "FPS_RANGE", "SPEED_RANGE", "TURN_RATE_RANGE", "MAX_PAUSE_S", "MAX_CARRY_S", "MIN_SPACING_M",
    "MAX_SITE_M", "DISTORTION_KEYS",
]

# Bounds of the numbers that make a run (values outside cannot be a real robot, and would make
# runs of astronomical length); the number of frames is capped too
# (kfcore.sim.trajectory.MAX_FRAMES_PER_RUN).
#: Frame rate of a run, frames/s.
FPS_RANGE = (0.01, 120.0)
#: Driving speed, m/s.
SPEED_RANGE = (0.01, 3.0)
#: Turning rate in place, deg/s.
TURN_RATE_RANGE = (1.0, 3600.0)
#: Longest pause, s.
MAX_PAUSE_S = 3600.0
#: Longest carry of a kidnap, s.
MAX_CARRY_S = 600.0
#: Narrowest lane spacing of a coverage sweep, m.
MIN_SPACING_M = 0.05
#: Largest extent of a building, m.
MAX_SITE_M = 1000.0
#: The lens distortion keys of a scene's camera (OpenCV's model, :class:`kfcore.camera.Camera`).
DISTORTION_KEYS = ("k1", "k2", "p1", "p2", "k3")

# ---------------------------------------------------------------------------
# reading with line numbers
# ---------------------------------------------------------------------------
def read_scene_file(path) -> tuple[dict, dict]:
    """Parse a YAML or JSON file into plain data and a ``{key path: line}`` table.

    Read by :func:`kfcore.yaml_files.read_yaml` (no aliases, at most 1 MiB,
    one-line errors ``file:line: problem``), whose errors become
    :class:`SceneError`; an empty file is an error too.
    """
    path = Path(path)
    try:
        data, lines = read_yaml(path, what="scene file")
    except YamlFileError as exc:
        raise SceneError(str(exc)) from None
    if data is None:
        raise SceneError(f"{path}: the file is empty")
    return data, lines


def _fmt(path: tuple) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "<top level>"


class _Reader:
    """Typed access to the raw data with errors naming key path and line."""

    def __init__(self, lines: Mapping[tuple, int], source: str):
        self.lines = lines
        self.source = source

    def error(self, path: tuple, message: str) -> SceneError:
        # the line of the key itself, else of the nearest enclosing key that has one
        p = tuple(path)
        line = self.lines.get(p)
        while line is None and p:
            p = p[:-1]
            line = self.lines.get(p)
        where = f"{self.source}:{line}" if line is not None and self.source != "<dict>" else self.source
        return SceneError(f"{where}: {_fmt(path)}: {message}")

    def mapping(self, value, path) -> Mapping:
        if not isinstance(value, Mapping):
            raise self.error(path, f"expected a mapping (key: value), got {type(value).__name__}")
        return value

    def sequence(self, value, path, *, min_len: int = 0) -> list:
        if not isinstance(value, (list, tuple)):
            raise self.error(path, f"expected a list, got {type(value).__name__}")
        if len(value) < min_len:
            raise self.error(path, f"needs at least {min_len} item(s), got {len(value)}")
        return list(value)

    def require(self, m: Mapping, key: str, path) -> Any:
        if key not in m:
            raise self.error(path, f"missing key '{key}'")
        return m[key]

    def check_keys(self, m: Mapping, allowed: Sequence[str], path):
        for k in m:
            if k not in allowed:
                raise self.error(tuple(path) + (k,),
                                 f"unknown key '{k}'; allowed: {', '.join(allowed)}")

    def number(self, value, path, *, positive: bool = False, nonneg: bool = False,
               lo: float | None = None, hi: float | None = None) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(path, f"expected a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise self.error(path, f"must be finite, got {value!r}")
        if positive and v <= 0:
            raise self.error(path, f"must be > 0, got {value!r}")
        if nonneg and v < 0:
            raise self.error(path, f"must be >= 0, got {value!r}")
        if lo is not None and v < lo:
            raise self.error(path, f"must be >= {lo}, got {value!r}")
        if hi is not None and v > hi:
            raise self.error(path, f"must be <= {hi}, got {value!r}")
        return v

    def string(self, value, path, *, choices: Sequence[str] | None = None, what: str = "value") -> str:
        if not isinstance(value, str) or not value:
            raise self.error(path, f"expected a non-empty name, got {value!r}")
        if choices is not None and value not in choices:
            raise self.error(path, f"unknown {what} {value!r}; known: {', '.join(choices)}")
        return value

    def point(self, value, path, n: int = 2) -> tuple:
        seq = self.sequence(value, path)
        if len(seq) != n:
            raise self.error(path, f"expected {n} numbers, got {len(seq)}")
        return tuple(self.number(v, tuple(path) + (i,)) for i, v in enumerate(seq))


# ---------------------------------------------------------------------------
# parsing
# ---------------------------------------------------------------------------
def parse_scene(data: Mapping, *, lines: Mapping[tuple, int] | None = None,
                source: str = "<dict>") -> Scene:
    """Build and validate a :class:`Scene` from plain data (a parsed YAML/JSON file).

    Raises
    ------
    SceneError
        With the key path (and line, for files) of the first problem found.
    """
    r = _Reader(lines or {}, source)
    top = r.mapping(data, ())
    r.check_keys(top, ("name", "description", "ceiling_height", "camera", "spaces", "doorways",
                       "runs"), ())
    name = r.string(r.require(top, "name", ()), ("name",))
    ceiling_height = r.number(r.require(top, "ceiling_height", ()), ("ceiling_height",),
                              positive=True)
    camera = _parse_camera(r, top.get("camera", {}), ("camera",))
    raw_spaces = r.sequence(r.require(top, "spaces", ()), ("spaces",), min_len=1)
    spaces = tuple(_parse_space(r, s, ("spaces", i)) for i, s in enumerate(raw_spaces))
    names = [s.name for s in spaces]
    for i, n in enumerate(names):
        if n in names[:i]:
            raise r.error(("spaces", i, "name"), f"duplicate space name {n!r}")
    _check_overlaps(r, spaces)
    corners = np.concatenate([s.polygon for s in spaces])
    extent = float(np.max(np.ptp(corners, axis=0)))
    if extent > MAX_SITE_M:
        raise r.error(("spaces",), f"the building spans {extent:g} m; a site may span at most "
                                   f"{MAX_SITE_M:g} m")
    for i, s in enumerate(spaces):
        h = s.ceiling_height if s.ceiling_height is not None else ceiling_height
        where = ("spaces", i, "ceiling_height") if s.ceiling_height is not None else ("ceiling_height",)
        if h <= camera.height + 0.05:
            raise r.error(where, f"camera looks at nothing: the ceiling of {s.name!r} ({h} m) is "
                                 f"not above the camera ({camera.height} m above the floor)")
        for j, f in enumerate(s.furniture):
            if f.height >= h:
                raise r.error(("spaces", i, "furniture", j, "height"),
                              f"furniture of {f.height} m does not fit under the {h} m ceiling")
        for j, w in enumerate(s.wall_features):
            if w.top > h:
                raise r.error(("spaces", i, "windows" if w.kind == "window" else "doors", j, "top"),
                              f"{w.kind} top {w.top} m is above the {h} m ceiling")
    doorways = tuple(_parse_doorway(r, d, ("doorways", i), spaces, ceiling_height)
                     for i, d in enumerate(r.sequence(top.get("doorways", []), ("doorways",))))
    scene = Scene(name=name, ceiling_height=ceiling_height, camera=camera, spaces=spaces,
                  doorways=doorways, runs={}, description=str(top.get("description", "")),
                  source=source, raw=_plain(data))
    raw_runs = r.mapping(top.get("runs", {}), ("runs",))
    runs = {}
    for rname, rdata in raw_runs.items():
        runs[str(rname)] = _parse_run(r, str(rname), rdata, ("runs", rname), scene)
    object.__setattr__(scene, "runs", runs)
    # plan every run now, so a path through a wall or into furniture is a load-time error
    for run in runs.values():
        plan_run(scene, run)
    return scene


def _parse_camera(r: _Reader, data, path) -> CameraSpec:
    m = r.mapping(data, path)
    r.check_keys(m, ("height", "fov_deg", "tilt_deg", "tilt_azimuth_deg") + DISTORTION_KEYS, path)
    height = r.number(m.get("height", 0.15), path + ("height",), nonneg=True)
    fov = r.number(m.get("fov_deg", 100.0), path + ("fov_deg",), lo=10.0, hi=150.0)
    tilt = r.number(m.get("tilt_deg", 0.0), path + ("tilt_deg",), lo=0.0)
    if tilt > 10.0:
        raise r.error(path + ("tilt_deg",), f"only a small tilt is modelled (<= 10 deg), got {tilt}")
    az = r.number(m.get("tilt_azimuth_deg", 0.0), path + ("tilt_azimuth_deg",))
    lens = {k: r.number(m.get(k, 0.0), path + (k,)) for k in DISTORTION_KEYS}
    # the camera at the simulator's default size: distortion or tilt that folds the image is
    # refused here, naming the key (Camera's message starts with the field)
    try:
        probe = dataclasses.replace(Camera.from_fov(320, 240, fov_deg=fov, ceiling_height=1.0),
                                    tilt_deg=tilt, tilt_azimuth_deg=az, **lens)
    except ValueError as exc:
        message = str(exc).removeprefix("Camera.")
        key = message.split(" ", 1)[0].rstrip(":")
        raise r.error(path + ((key,) if key in m else ()),
                      message.removeprefix(f"{key}: ")) from None
    # Rays at the image corner must still point upwards, or the camera sees below the horizon
    # (the ray of the corner is the undistorted one, 4:3 image).
    corner = np.array([math.tan(math.radians(fov / 2)), 0.75 * math.tan(math.radians(fov / 2))])
    ray = probe.undistort_normalized(corner) if probe.has_distortion else corner
    half_diag = math.degrees(math.atan(float(np.hypot(*ray))))
    if half_diag + tilt >= 89.0:
        raise r.error(path + ("fov_deg",), f"camera looks at nothing: with fov {fov} deg and tilt "
                                           f"{tilt} deg the image corners look below the horizon")
    return CameraSpec(height=height, fov_deg=fov, tilt_deg=tilt, tilt_azimuth_deg=az, **lens)


def _parse_surface(r: _Reader, data, path, *, default_tile: float = 2.0) -> Surface:
    if isinstance(data, str):
        data = {"texture": data}
    m = r.mapping(data, path)
    r.check_keys(m, ("texture", "tint", "tile", "contrast", "anchor", "offset"), path)
    tex = r.string(r.require(m, "texture", path), path + ("texture",), choices=TEXTURES,
                   what="texture")
    tint = m.get("tint", [1.0, 1.0, 1.0])
    if isinstance(tint, (int, float)) and not isinstance(tint, bool):
        tint = [tint] * 3
    tint = r.point(tint, path + ("tint",), 3)
    for i, t in enumerate(tint):
        r.number(t, path + ("tint", i), lo=0.0, hi=3.0)
    tile = r.number(m.get("tile", default_tile), path + ("tile",), positive=True)
    contrast = r.number(m.get("contrast", 1.0), path + ("contrast",), lo=0.0, hi=4.0)
    anchor = r.string(m.get("anchor", "world"), path + ("anchor",), choices=TEXTURE_ANCHORS,
                      what="texture anchor")
    offset = r.point(m.get("offset", [0.0, 0.0]), path + ("offset",))
    return Surface(texture=tex, tint=tint, tile=tile, contrast=contrast, anchor=anchor,
                   offset=offset)


def _parse_space(r: _Reader, data, path) -> Space:
    m = r.mapping(data, path)
    r.check_keys(m, ("name", "kind", "rect", "polygon", "ceiling", "walls", "ceiling_height",
                     "ceiling_objects", "furniture", "windows", "doors"), path)
    name = r.string(r.require(m, "name", path), path + ("name",))
    kind = r.string(m.get("kind", "room"), path + ("kind",), choices=SPACE_KINDS, what="kind")
    if "rect" in m and "polygon" in m:
        raise r.error(path, "give either 'rect' or 'polygon', not both")
    if "rect" in m:
        x0, y0, x1, y1 = r.point(m["rect"], path + ("rect",), 4)
        if x1 <= x0 or y1 <= y0:
            raise r.error(path + ("rect",), "rect must be [x0, y0, x1, y1] with x1 > x0 and y1 > y0")
        poly = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)
    elif "polygon" in m:
        pts = r.sequence(m["polygon"], path + ("polygon",), min_len=3)
        poly = np.array([r.point(p, path + ("polygon", i)) for i, p in enumerate(pts)])
        if abs(polygon_area(poly)) < 1e-6:
            raise r.error(path + ("polygon",), "the polygon has no area")
        poly = make_ccw(poly)
        if not is_convex(poly):
            raise r.error(path + ("polygon",), "the polygon must be convex (split a concave "
                                               "space into convex rooms joined by doorways)")
    else:
        raise r.error(path, "missing key 'rect' (or 'polygon')")
    ceiling = _parse_surface(r, r.require(m, "ceiling", path), path + ("ceiling",))
    walls = _parse_surface(r, r.require(m, "walls", path), path + ("walls",))
    ch = m.get("ceiling_height")
    ch = None if ch is None else r.number(ch, path + ("ceiling_height",), positive=True)
    objects = []
    for i, o in enumerate(r.sequence(m.get("ceiling_objects", []), path + ("ceiling_objects",))):
        p = path + ("ceiling_objects", i)
        om = r.mapping(o, p)
        r.check_keys(om, ("model", "at", "angle_deg", "size"), p)
        model = r.string(r.require(om, "model", p), p + ("model",),
                         choices=tuple(CEILING_OBJECT_MODELS), what="ceiling object model")
        at = r.point(r.require(om, "at", p), p + ("at",))
        if not points_in_convex(poly, np.array(at)):
            raise r.error(p + ("at",), f"ceiling object at {list(at)} is outside space {name!r}")
        size = om.get("size")
        if size is not None:
            size = r.point(size, p + ("size",))
            for j, v in enumerate(size):
                r.number(v, p + ("size", j), positive=True)
        objects.append(CeilingObject(model=model, at=at,
                                     angle_deg=r.number(om.get("angle_deg", 0.0), p + ("angle_deg",)),
                                     size=size))
    furniture = []
    for i, f in enumerate(r.sequence(m.get("furniture", []), path + ("furniture",))):
        p = path + ("furniture", i)
        fm = r.mapping(f, p)
        r.check_keys(fm, ("kind", "box", "height", "surface", "angle_deg"), p)
        fkind = r.string(fm.get("kind", "cupboard"), p + ("kind",), choices=FURNITURE_KINDS,
                         what="furniture kind")
        box = r.point(r.require(fm, "box", p), p + ("box",), 4)
        if box[2] <= box[0] or box[3] <= box[1]:
            raise r.error(p + ("box",), "box must be [x0, y0, x1, y1] with x1 > x0 and y1 > y0")
        fur = Furniture(kind=fkind, box=box,
                        height=r.number(r.require(fm, "height", p), p + ("height",), positive=True),
                        surface=_parse_surface(r, r.require(fm, "surface", p), p + ("surface",),
                                               default_tile=1.0),
                        angle_deg=r.number(fm.get("angle_deg", 0.0), p + ("angle_deg",)))
        if not np.all(points_in_convex(poly, fur.footprint(), tol=1e-6)):
            raise r.error(p + ("box",), f"furniture is not inside space {name!r}")
        furniture.append(fur)
    features = []
    for key, fkind in (("windows", "window"), ("doors", "door")):
        for i, w in enumerate(r.sequence(m.get(key, []), path + (key,))):
            p = path + (key, i)
            wm = r.mapping(w, p)
            r.check_keys(wm, ("at", "width", "bottom", "top"), p)
            at = r.point(r.require(wm, "at", p), p + ("at",))
            dist = min(segment_point_distance(a, b, np.array(at)) for a, b in
                       zip(poly, np.roll(poly, -1, axis=0)))
            if dist > 0.02:
                raise r.error(p + ("at",), f"{fkind} at {list(at)} is not on a wall of {name!r} "
                                           f"({dist:.2f} m away)")
            bottom = r.number(wm.get("bottom", 0.9 if fkind == "window" else 0.0), p + ("bottom",),
                              nonneg=True)
            top = r.number(wm.get("top", 2.1 if fkind == "window" else 2.0), p + ("top",),
                           positive=True)
            if top <= bottom:
                raise r.error(p + ("top",), f"top ({top}) must be above bottom ({bottom})")
            features.append(WallFeature(kind=fkind, at=at,
                                        width=r.number(r.require(wm, "width", p), p + ("width",),
                                                       positive=True),
                                        bottom=bottom, top=top))
    return Space(name=name, kind=kind, polygon=poly, ceiling=ceiling, walls=walls,
                 ceiling_height=ch, ceiling_objects=tuple(objects), furniture=tuple(furniture),
                 wall_features=tuple(features))


def _check_overlaps(r: _Reader, spaces: Sequence[Space]):
    for i, a in enumerate(spaces):
        for j in range(i):
            b = spaces[j]
            inter = clip_convex(a.polygon, b.polygon)
            if len(inter) >= 3 and abs(polygon_area(inter)) > 1e-4:
                raise r.error(("spaces", i), f"space {a.name!r} overlaps space {b.name!r} "
                                             f"({abs(polygon_area(inter)):.2f} m^2)")


def _parse_doorway(r: _Reader, data, path, spaces, default_height) -> Doorway:
    m = r.mapping(data, path)
    r.check_keys(m, ("between", "at", "width", "height"), path)
    between = r.sequence(r.require(m, "between", path), path + ("between",))
    if len(between) != 2:
        raise r.error(path + ("between",), "expected the names of two spaces")
    names = [s.name for s in spaces]
    for i, n in enumerate(between):
        r.string(n, path + ("between", i), choices=names, what="space")
    if between[0] == between[1]:
        raise r.error(path + ("between",), "a doorway joins two different spaces")
    at = r.point(r.require(m, "at", path), path + ("at",))
    width = r.number(r.require(m, "width", path), path + ("width",), positive=True)
    height = r.number(m.get("height", 2.0), path + ("height",), positive=True)
    a, b = (spaces[names.index(n)] for n in between)
    edges = shared_edge(a, b, at)
    if edges is None:
        raise r.error(path + ("at",), f"camera looks at nothing: the doorway at {list(at)} is not "
                                      f"on a wall shared by {a.name!r} and {b.name!r}, so it "
                                      f"would open onto the outside")
    at_np = np.array(at)
    for (p, q), sp in zip(edges, (a, b)):
        e = (q - p) / np.hypot(*(q - p))
        lo, hi = (at_np - p) @ e - width / 2, (at_np - p) @ e + width / 2
        if lo < -1e-6 or hi > np.hypot(*(q - p)) + 1e-6:
            raise r.error(path + ("width",), f"the doorway ({width} m) does not fit in the wall of "
                                             f"{sp.name!r}")
    for sp in (a, b):
        h = sp.ceiling_height if sp.ceiling_height is not None else default_height
        if height > h:
            raise r.error(path + ("height",), f"doorway higher ({height} m) than the ceiling of "
                                              f"{sp.name!r} ({h} m)")
    return Doorway(between=(a.name, b.name), at=at, width=width, height=height)


def _parse_run(r: _Reader, name: str, data, path, scene: Scene) -> RunSpec:
    m = r.mapping(data, path)
    r.check_keys(m, ("fps", "start", "path", "speed", "turn_rate_deg", "keep_carried", "nuisances",
                     "odometry"), path)
    fps = _bounded(r, m.get("fps", 3.0), path + ("fps",), FPS_RANGE, "frames/s")
    start = r.point(r.require(m, "start", path), path + ("start",), 3)
    start = (start[0], start[1], math.radians(start[2]))
    speed = _bounded(r, m.get("speed", 0.25), path + ("speed",), SPEED_RANGE, "m/s")
    rate = _bounded(r, m.get("turn_rate_deg", 30.0), path + ("turn_rate_deg",), TURN_RATE_RANGE,
                    "deg/s")
    keep = m.get("keep_carried", False)
    if not isinstance(keep, bool):
        raise r.error(path + ("keep_carried",), f"expected true or false, got {keep!r}")
    nuis = r.mapping(m.get("nuisances", {}), path + ("nuisances",))
    try:
        Nuisances.from_dict(nuis)
    except ValueError as exc:
        raise r.error(path + ("nuisances",), str(exc)) from None
    odometry = _parse_odometry(r, m.get("odometry", {}), path + ("odometry",))
    _check_position(r, scene, start[:2], path + ("start",), "the start")
    steps = []
    for i, s in enumerate(r.sequence(r.require(m, "path", path), path + ("path",), min_len=1)):
        steps.append(_parse_step(r, s, path + ("path", i), scene))
    return RunSpec(name=name, fps=fps, start=start, steps=tuple(steps), speed=speed,
                   turn_rate_deg=rate, keep_carried=keep, nuisances=dict(nuis),
                   odometry=odometry, line=r.lines.get(path))


def _bounded(r: _Reader, value, path, bounds, unit: str) -> float:
    """A number within ``bounds = (lo, hi)``; outside, one line saying it cannot be real."""
    v = r.number(value, path, positive=True)
    lo, hi = bounds
    if not lo <= v <= hi:
        raise r.error(path, f"{value!r} {unit} cannot be real: it must be between {lo:g} and "
                            f"{hi:g} {unit}")
    return v


def _parse_odometry(r: _Reader, data, path) -> dict:
    """The run's ``odometry`` block, each key checked by :class:`OdometryParams`."""
    m = r.mapping(data, path)
    names = tuple(OdometryParams.__dataclass_fields__)
    r.check_keys(m, names, path)
    for key, value in m.items():
        try:
            OdometryParams.from_dict({key: value})
        except ValueError as exc:
            raise r.error(path + (key,), str(exc).replace("OdometryParams.", "")) from None
    return dict(m)


def _check_position(r: _Reader, scene: Scene, xy, path, what: str):
    idx = int(scene.region_of(np.asarray(xy, dtype=float)))
    if idx < 0:
        raise r.error(path, f"{what} {list(xy)} is outside the building (in no room or corridor)")
    for f in scene.spaces[idx].furniture:
        if points_in_convex(f.footprint(), np.asarray(xy, dtype=float), tol=0.1):
            raise r.error(path, f"{what} {list(xy)} is inside a {f.kind} of {scene.spaces[idx].name!r}")


def _parse_step(r: _Reader, data, path, scene: Scene) -> Step:
    m = r.mapping(data, path)
    kinds = [k for k in STEP_KINDS if k in m]
    if "speed" in kinds and ("goto" in kinds or "coverage" in kinds):
        kinds.remove("speed")  # the speed of that goto / coverage, not a step of its own
    if len(kinds) != 1:
        raise r.error(path, f"a step needs exactly one of: {', '.join(STEP_KINDS)}")
    kind = kinds[0]
    line = r.lines.get(path)
    if kind == "goto":
        r.check_keys(m, ("goto", "speed"), path)
        to = r.point(m["goto"], path + ("goto",))
        _check_position(r, scene, to, path + ("goto",), "waypoint")
        params = {"to": to}
        if "speed" in m:
            params["speed"] = _bounded(r, m["speed"], path + ("speed",), SPEED_RANGE, "m/s")
    elif kind == "turn":
        r.check_keys(m, ("turn", "rate"), path)
        params = {"angle": r.number(m["turn"], path + ("turn",))}
        if "rate" in m:
            params["rate"] = _bounded(r, m["rate"], path + ("rate",), TURN_RATE_RANGE, "deg/s")
    elif kind == "pause":
        r.check_keys(m, ("pause",), path)
        params = {"seconds": _bounded(r, m["pause"], path + ("pause",), (1e-3, MAX_PAUSE_S), "s")}
    elif kind == "speed":
        r.check_keys(m, ("speed", "rate"), path)
        params = {"speed": _bounded(r, m["speed"], path + ("speed",), SPEED_RANGE, "m/s")}
        if "rate" in m:
            params["rate"] = _bounded(r, m["rate"], path + ("rate",), TURN_RATE_RANGE, "deg/s")
    elif kind == "coverage":
        r.check_keys(m, ("coverage", "spacing", "margin", "along", "speed"), path)
        sname = r.string(m["coverage"], path + ("coverage",),
                         choices=[s.name for s in scene.spaces], what="space")
        params = {"space": sname,
                  "spacing": _bounded(r, m.get("spacing", 0.5), path + ("spacing",),
                                      (MIN_SPACING_M, MAX_SITE_M), "m"),
                  "margin": r.number(m.get("margin", 0.5), path + ("margin",), nonneg=True),
                  "along": r.string(m.get("along", "x"), path + ("along",), choices=("x", "y"),
                                    what="axis")}
        if "speed" in m:
            params["speed"] = _bounded(r, m["speed"], path + ("speed",), SPEED_RANGE, "m/s")
    else:  # kidnap
        r.check_keys(m, ("kidnap", "carry"), path)
        to = r.point(m["kidnap"], path + ("kidnap",), 3)
        _check_position(r, scene, to[:2], path + ("kidnap",), "the kidnap target")
        params = {"to": to[:2], "heading": math.radians(to[2]),
                  "seconds": _bounded(r, m.get("carry", 4.0), path + ("carry",), (1e-3, MAX_CARRY_S),
                                      "s")}
    return Step(kind=kind, params=params, path=_fmt(path), line=line)
