"""``kf build VIDEO_OR_DIR --out MAP.zarr``: keyframe extraction + global map + store.

Also holds the helpers the other pipeline commands share: opening the input
with its camera (:func:`open_command_input`: :func:`kfcore.io.open_input`,
then ``--camera camera.yaml`` and the camera flags), and the parsing of a pose.

A simulator output folder (``kf simulate ... --out DIR``) can be given as
``DIR``: its ``frames/`` are used, its ``scene.yaml`` gives the camera, and
the first pose of its ``frames.csv`` anchors the map (so the map is in the
scene's metres), unless ``--camera`` / ``--origin`` say otherwise. A
``camera.yaml`` beside the frames is used before a ``scene.yaml``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import shlex
from pathlib import Path
import sys

import numpy as np

from kfcore import CAMERA_FIELDS, OPTICS_FIELDS, Camera
from kfcore.cli import UserError, arguments
from kfcore.cli._scheduler import add_scheduler_argument, open_executor
from kfcore.cli._sessions import (EXIT_NOTHING_PLACED, append_session, existing_map_store,
                                 load_append_target)
from kfcore.io import Input, open_input, rectified_frames, save_map
from kfcore.mapping import build_map, map_health, read_odometry
from kfcore.matching import MatchParams, check_frame_matches_camera

__all__ = ["register", "run", "add_camera_arguments", "add_keyframe_arguments",
           "add_feature_arguments", "camera_flags", "open_command_input", "parse_pose",
           "first_pose_of_frames_table", "match_params_from_args"]

#: The camera flags (``--fx`` ... ``--ceiling-height``): the seven fields every camera has
#: (distortion and tilt come from a camera file).
CAMERA_FLAGS = CAMERA_FIELDS


def add_camera_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group(
        "camera (a YAML file, else a camera.yaml or the simulator's scene.yaml beside the "
        "frames; the flags complete or change it, or alone describe it)")
    g.add_argument("--camera", metavar="CAMERA.yaml", type=arguments.existing_file,
                   help="YAML with fx, fy, cx, cy, width, height, ceiling_height (metres above "
                        "the camera), at the top level or under 'camera:' (a simulator "
                        "scene.yaml works)")
    g.add_argument("--fx", type=arguments.positive_float, help="focal length, pixels (columns)")
    g.add_argument("--fy", type=arguments.positive_float, help="focal length, pixels (rows)")
    g.add_argument("--cx", type=arguments.finite_float, help="principal point column, pixels")
    g.add_argument("--cy", type=arguments.finite_float, help="principal point row, pixels")
    g.add_argument("--width", type=arguments.positive_int, help="image width, pixels")
    g.add_argument("--height", type=arguments.positive_int, help="image height, pixels")
    g.add_argument("--ceiling-height", dest="ceiling_height", type=arguments.positive_float,
                   help="ceiling height above the camera (T_z), metres")
    g.add_argument("--fov", type=arguments.real(1.0, 179.0, low_open=True, high_open=True),
                   help="horizontal field of view, degrees (instead of fx, fy, cx, cy)")


def camera_flags(args) -> dict:
    """The camera fields given as flags (``--fx`` ... ``--ceiling-height``; not ``--fov``)."""
    flags = {k: getattr(args, k, None) for k in CAMERA_FLAGS}
    return {k: v for k, v in flags.items() if v is not None}


def _camera_from_fields(data: dict, fov, frame_size, where: str) -> Camera:
    """A camera from field values (+ ``--fov``), the frames' size filling a missing width/height."""
    if fov is not None:
        w = int(data.get("width") or (frame_size[0] if frame_size else 0))
        h = int(data.get("height") or (frame_size[1] if frame_size else 0))
        if not (w and h):
            raise UserError("--fov needs the image size (--width/--height or readable frames)")
        if "ceiling_height" not in data:
            raise UserError(f"the camera ({where}) is missing ceiling_height: the ceiling height "
                            "above the camera in metres (--ceiling-height)")
        try:
            cam = Camera.from_fov(w, h, fov_deg=float(fov),
                                  ceiling_height=float(data["ceiling_height"]))
            # the file's lens distortion and tilt stay: --fov replaces the intrinsics only
            return dataclasses.replace(cam, **{k: float(data[k]) for k in OPTICS_FIELDS
                                               if data.get(k) is not None})
        except (TypeError, ValueError) as exc:
            raise UserError(f"bad camera ({where} + --fov): {exc}") from None
    if frame_size is not None:
        data.setdefault("width", frame_size[0])
        data.setdefault("height", frame_size[1])
    missing = [k for k in CAMERA_FLAGS if k not in data]
    if missing:
        what = ", ".join(missing)
        hint = (" (the ceiling height above the camera, metres: add it to the file or pass "
                "--ceiling-height)" if "ceiling_height" in missing else "")
        raise UserError(f"the camera ({where}) is missing {what}{hint}")
    try:
        return Camera.from_dict(data)
    except (TypeError, ValueError) as exc:
        raise UserError(f"bad camera ({where}): {exc}") from None


def open_command_input(args, *, camera_required: bool = True) -> Input:
    """Open ``args.input`` (:func:`kfcore.io.open_input`) with the camera the command line says.

    The camera is ``--camera FILE`` (its values completed or changed by the
    camera flags), else the camera beside the frames (``camera.yaml``, else
    the simulator's ``scene.yaml``; changed by the flags), else the flags
    alone (``--fov`` or ``--fx`` ...; the frames' size when ``--width`` /
    ``--height`` are not given). ``Input.camera_source`` says which.

    Raises
    ------
    UserError
        No camera (when ``camera_required``), or flags that do not make one.
    FileNotFoundError, ValueError
        From :func:`kfcore.io.open_input`: one line naming the path and the problem.
    """
    flags = camera_flags(args)
    fov = getattr(args, "fov", None)
    camera_file = getattr(args, "camera", None)
    if camera_file and (flags or fov is not None):
        where = f"{camera_file} + flags"
        try:
            camera = Camera.from_yaml(camera_file, overrides=flags)
        except ValueError as exc:
            raise UserError(str(exc)) from None
        if fov is not None:
            camera = _camera_from_fields(camera.to_dict(), fov, None, where)
        found = dataclasses.replace(open_input(args.input, camera=camera), camera_source=where)
    else:
        found = open_input(args.input, camera=camera_file)
        if flags or fov is not None:
            data = {**(found.camera.to_dict() if found.camera else {}), **flags}
            where = f"{found.camera_source} + flags" if found.camera else "flags"
            camera = _camera_from_fields(data, fov, found.frame_size, where)
            first = found.frames.read(0)
            found.frames.close()
            try:
                check_frame_matches_camera(first, camera, name=f"frame 0 of {found.frames_path}")
            except ValueError as exc:
                raise UserError(f"{exc}; camera from {where}") from None
            found = dataclasses.replace(found, camera=camera, camera_source=where,
                                        frames=rectified_frames(found.frames, camera))
    if camera_required and found.camera is None:
        raise UserError("no camera: give --camera camera.yaml (fx, fy, cx, cy, width, height, "
                        "ceiling_height), put a camera.yaml beside the frames, or use the flags "
                        "--fov/--fx.. --ceiling-height")
    return found


def parse_pose(text: str, *, what: str = "--origin") -> np.ndarray:
    """``"x,y,heading"`` (metres, radians) to an array."""
    try:
        vals = [float(v) for v in text.replace(" ", "").split(",")]
    except ValueError:
        raise UserError(f"{what} must be x,y,heading (metres, radians), got {text!r}") from None
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise UserError(f"{what} must be three finite numbers x,y,heading, got {text!r}")
    return np.array(vals)


def first_pose_of_frames_table(table) -> np.ndarray | None:
    """``(x, y, heading)`` of the first row of a simulator ``frames.csv`` table, or ``None``."""
    if table is None or len(table) == 0 or not {"x", "y", "heading"} <= set(table.columns):
        return None
    try:
        return np.array([float(table["x"].iloc[0]), float(table["y"].iloc[0]),
                         float(table["heading"].iloc[0])])
    except (TypeError, ValueError):
        return None


def match_params_from_args(args) -> MatchParams:
    """The :class:`kfcore.matching.MatchParams` of ``--features``, ``--n-features`` and
    ``--working-width`` (as ``kf pairs`` has it; ``none`` = full resolution)."""
    changes = {}
    if getattr(args, "features", None) is not None:
        changes["feature_type"] = args.features
    if getattr(args, "n_features", None) is not None:
        changes["n_features"] = args.n_features
    if hasattr(args, "working_width"):
        changes["working_width"] = args.working_width
    return MatchParams(**changes)


def add_keyframe_arguments(parser: argparse.ArgumentParser) -> None:
    """``--window`` and ``--ratio``: keyframe extraction (``kf build``, ``kf build-many``)."""
    p = parser
    p.add_argument("--window", type=arguments.positive_int, default=50,
                   help="W: frames compared with each keyframe")
    p.add_argument("--ratio", type=arguments.real(0.0, 1.0, low_open=True), default=0.5,
                   help="next keyframe: last S >= ratio*S_max, in (0, 1]")


def add_feature_arguments(parser: argparse.ArgumentParser) -> None:
    """``--features`` and ``--n-features`` (``kf build``, ``kf build-many``)."""
    p = parser
    p.add_argument("--features", choices=("orb", "sift"), help="feature type (default orb)")
    p.add_argument("--n-features", dest="n_features",
                   type=arguments.from_rule(MatchParams, "n_features"),
                   help=f"keypoints per frame (default {MatchParams().n_features})")


# ----------------------------------------------------------------------------- command
def register(subparsers) -> None:
    p = subparsers.add_parser(
        "build", help="build a keyframe map from a study video or image folder",
        description="Keyframe extraction (W frames, ratio x S_max rule), global poses by SE(2) "
                    "composition, and an atomic write of the zarr map store.")
    p.add_argument("input", metavar="VIDEO_OR_DIR",
                   help="video file, image folder, or a `kf simulate` output folder")
    p.add_argument("--out", metavar="MAP.zarr", type=arguments.map_store_output,
                   help="map store to write (a map store there is replaced); required unless "
                        "--append")
    p.add_argument("--append", metavar="M.zarr", type=existing_map_store,
                   help="add the video as a new session of this map (kf merge's placement; "
                        "--origin is ignored): M.zarr is replaced by the merged map, or --out "
                        "is written; nothing is written when the session cannot be placed")
    add_camera_arguments(p)
    add_keyframe_arguments(p)
    p.add_argument("--workers", type=arguments.workers, default=1,
                   help="processes for the similarities")
    add_scheduler_argument(p)
    p.add_argument("--origin", metavar="X,Y,HEADING", type=arguments.pose,
                   help="pose of the first keyframe (default: the first pose of a simulator "
                        "frames.csv beside the frames, else 0,0,0)")
    p.add_argument("--odometry", metavar="FILE.tum", type=Path,
                   help="wheel odometry, one TUM pose per frame (the simulator writes "
                        "odometry.tum): verifies the links and measures the metric scale of "
                        "every place (rooms whose ceiling is not the camera file's height)")
    add_feature_arguments(p)
    p.add_argument("--working-width", metavar="W", default=MatchParams().working_width,
                   type=arguments.from_rule(MatchParams, "working_width"),
                   help=f"downsample wider frames to this width (default "
                        f"{MatchParams().working_width}; 'none' = full), as kf pairs")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def _command_line(args) -> str:
    """The ``kf build`` call, rebuilt from the parsed arguments (for the provenance)."""
    parts = ["kf", "build", str(args.input), "--window",
             str(args.window), "--ratio", str(args.ratio), "--workers", str(args.workers)]
    for flag, value in (("--out", args.out), ("--append", args.append),
                        ("--camera", args.camera), ("--origin", args.origin),
                        ("--odometry", args.odometry),
                        ("--features", args.features), ("--n-features", args.n_features)):
        if value is not None:
            parts += [flag, str(value)]
    if args.working_width != MatchParams().working_width:
        parts += ["--working-width", "none" if args.working_width is None
                  else str(args.working_width)]
    for k in CAMERA_FLAGS + ("fov",):
        v = getattr(args, k, None)
        if v is not None:
            parts += [f"--{k.replace('_', '-')}", str(v)]
    return " ".join(shlex.quote(p) for p in parts)


def _read_odometry(args, found):
    """The ``--odometry`` file read against the frames, or None; a UserError when it does not fit."""
    if args.odometry is None:
        return None
    n = found.frames.n_frames
    if n is None:
        raise UserError("--odometry needs a frame source whose length is known (an image "
                        "folder or a simulator output), to check one pose per frame")
    stamps = None
    if found.frames_table is not None and "timestamp" in found.frames_table.columns:
        stamps = found.frames_table["timestamp"].to_numpy(float)
    try:
        return read_odometry(args.odometry, n_frames=n, frame_timestamps=stamps)
    except (OSError, ValueError) as exc:
        raise UserError(f"--odometry: {exc}") from None


def run(args) -> int:
    if args.out is None and args.append is None:
        raise UserError("--out MAP.zarr is required (or --append M.zarr to add a session)")
    found = open_command_input(args)
    source, camera, where = found.frames, found.camera, found.camera_source
    target = load_append_target(args.append, camera) if args.append else None
    first_pose = first_pose_of_frames_table(found.frames_table)
    if args.origin:
        origin, origin_from = parse_pose(args.origin), "--origin"
    elif first_pose is not None:
        origin, origin_from = first_pose, str(found.frames_table_path)
    else:
        origin, origin_from = np.zeros(3), "default"
    params = match_params_from_args(args)
    odometry = _read_odometry(args, found)
    progress = not args.no_progress
    print(f"kf build: {found.frames_path} ({len(source) if source.n_frames else '?'} frames), "
          f"camera from {where}, origin {origin.round(3).tolist()} ({origin_from})",
          file=sys.stderr)
    with open_executor(args) as executor:   # a scheduler is reached before anything is written
        kmap = build_map(source, camera, params, window=args.window, ratio=args.ratio,
                         workers=executor, origin=origin, tqdm_bar=progress,
                         source_path=found.frames_path, odometry=odometry,
                         command=_command_line(args))
        if target is not None:
            kmap = append_session(target, kmap, args, found.frames_path, executor)
            if kmap is None:
                return EXIT_NOTHING_PLACED
    args.out = args.out or args.append
    save_map(kmap, args.out, overwrite=True, progress=progress)
    n = int(kmap.provenance.get("frames_read", 0))
    share = 100.0 * len(kmap) / n if n else float("nan")
    health = map_health(kmap)
    n_anchored = sum(1 for s in health.segments if s["anchored"])
    print(f"{len(kmap)} keyframes from {n} frames ({share:.1f} %), {kmap.n_segments} segment(s) "
          f"({n_anchored} in the map's frame), {len(kmap.used_links)} links used, "
          f"{len(kmap.rejected_links)} rejected -> {args.out}")
    for line in health.lines():
        print(f"  {line}" if not line.startswith("WARNING") else line)
    return 0
