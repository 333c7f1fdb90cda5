"""``kf build VIDEO_OR_DIR --out MAP.zarr``: keyframe extraction + global map + store.

Also holds the helpers the other pipeline commands share: where the frames
of an input are, where its camera comes from (``--camera camera.yaml``, the
simulator's ``scene.yaml`` or flags), and the parsing of a pose.

A simulator output folder (``kf simulate ... --out DIR``) can be given as
``DIR``: its ``frames/`` are used, its ``scene.yaml`` gives the camera, and
the first pose of its ``frames.csv`` anchors the map (so the map is in the
scene's metres), unless ``--camera`` / ``--origin`` say otherwise.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
from pathlib import Path
import shlex
import sys

import numpy as np

from kfcore.cli import UserError

CAMERA_FLAGS = ("fx", "fy", "cx", "cy", "width", "height", "ceiling_height")


@dataclass
class InputFrames:
    """Where the frames of a command-line input are, and what lies beside them."""

    frames: Path              # video file or image folder
    scene_yaml: Path | None   # a simulator scene.yaml beside (camera block)
    frames_csv: Path | None   # a simulator frames.csv beside (timestamps, ground truth)
    groundtruth: Path | None  # groundtruth.tum beside


def resolve_input(path) -> InputFrames:
    """The frames of ``path`` (a video, an image folder or a simulator output folder)."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such video file or image folder")
    if p.is_dir() and (p / "frames").is_dir():
        base, frames = p, p / "frames"      # a `kf simulate` output folder
    else:
        base, frames = p.parent, p          # a video, or the frames folder itself

    def beside(name):
        return base / name if (base / name).is_file() else None

    return InputFrames(frames=frames, scene_yaml=beside("scene.yaml"),
                       frames_csv=beside("frames.csv"), groundtruth=beside("groundtruth.tum"))


def add_camera_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("camera (a YAML file, the simulator's scene.yaml, or flags)")
    g.add_argument("--camera", metavar="CAMERA.yaml",
                   help="YAML with fx, fy, cx, cy, width, height, ceiling_height (metres above "
                        "the camera), at the top level or under 'camera:' (a simulator "
                        "scene.yaml works)")
    g.add_argument("--fx", type=float, help="focal length, pixels (columns)")
    g.add_argument("--fy", type=float, help="focal length, pixels (rows)")
    g.add_argument("--cx", type=float, help="principal point column, pixels")
    g.add_argument("--cy", type=float, help="principal point row, pixels")
    g.add_argument("--width", type=int, help="image width, pixels")
    g.add_argument("--height", type=int, help="image height, pixels")
    g.add_argument("--ceiling-height", dest="ceiling_height", type=float,
                   help="ceiling height above the camera (T_z), metres")
    g.add_argument("--fov", type=float,
                   help="horizontal field of view, degrees (instead of fx, fy, cx, cy)")


def _camera_dict_from_yaml(path: Path) -> dict:
    import yaml

    if not path.exists():
        raise FileNotFoundError(f"camera file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise UserError(f"{path} is not a readable YAML file ({exc})") from None
    if isinstance(data, dict) and isinstance(data.get("camera"), dict):
        data = data["camera"]
    if not isinstance(data, dict):
        raise UserError(f"{path} does not describe a camera (expected a mapping with "
                        f"{', '.join(CAMERA_FLAGS)})")
    return dict(data)


def resolve_camera(args, *, inputs: InputFrames | None = None, frame_size=None,
                   required: bool = True):
    """The camera of a command: ``--camera`` file, else a scene.yaml beside the input, + flags.

    Returns ``(camera or None, description of where it came from)``.
    """
    from kfcore.camera import Camera

    data, where = {}, None
    if getattr(args, "camera", None):
        path = Path(args.camera)
        data, where = _camera_dict_from_yaml(path), str(path)
    elif inputs is not None and inputs.scene_yaml is not None:
        try:
            data, where = _camera_dict_from_yaml(inputs.scene_yaml), str(inputs.scene_yaml)
        except UserError:
            data, where = {}, None
        if not all(k in data for k in ("fx", "fy", "cx", "cy")):
            data, where = {}, None
    flags = {k: getattr(args, k, None) for k in CAMERA_FLAGS}
    flags = {k: v for k, v in flags.items() if v is not None}
    fov = getattr(args, "fov", None)
    if flags or fov is not None:
        where = f"{where} + flags" if where else "flags"
    data.update(flags)
    if not data and fov is None:
        if not required:
            return None, None
        raise UserError("no camera: give --camera camera.yaml (fx, fy, cx, cy, width, height, "
                        "ceiling_height), or the flags --fov/--fx.. --ceiling-height")
    if fov is not None:
        w = int(data.get("width") or (frame_size[0] if frame_size else 0))
        h = int(data.get("height") or (frame_size[1] if frame_size else 0))
        if not (w and h):
            raise UserError("--fov needs the image size (--width/--height or readable frames)")
        if "ceiling_height" not in data:
            raise UserError(f"the camera ({where}) is missing ceiling_height: the ceiling height "
                            "above the camera in metres (--ceiling-height)")
        cam = Camera.from_fov(w, h, fov_deg=float(fov), ceiling_height=float(data["ceiling_height"]))
        return cam, where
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
        return Camera.from_dict(data), where
    except (TypeError, ValueError) as exc:
        raise UserError(f"bad camera ({where}): {exc}") from None


def parse_pose(text: str, *, what: str = "--origin") -> np.ndarray:
    """``"x,y,heading"`` (metres, radians) to an array."""
    try:
        vals = [float(v) for v in text.replace(" ", "").split(",")]
    except ValueError:
        raise UserError(f"{what} must be x,y,heading (metres, radians), got {text!r}") from None
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise UserError(f"{what} must be three finite numbers x,y,heading, got {text!r}")
    return np.array(vals)


def first_pose_of_frames_csv(path: Path) -> np.ndarray | None:
    import pandas as pd

    try:
        df = pd.read_csv(path, nrows=1)
        return np.array([float(df["x"][0]), float(df["y"][0]), float(df["heading"][0])])
    except Exception:
        return None


def match_params_from_args(args):
    from kfcore.matching.params import MatchParams

    changes = {}
    if getattr(args, "features", None):
        changes["feature_type"] = args.features
    if getattr(args, "n_features", None):
        changes["n_features"] = args.n_features
    return MatchParams(**changes)


def open_input_frames(inputs: InputFrames):
    from kfcore.io.frame_source import open_frames

    return open_frames(inputs.frames)


# ----------------------------------------------------------------------------- command
def register(subparsers) -> None:
    p = subparsers.add_parser(
        "build", help="build a keyframe map from a study video or image folder",
        description="Keyframe extraction (W frames, ratio x S_max rule), global poses by SE(2) "
                    "composition, and an atomic write of the zarr map store.")
    p.add_argument("input", metavar="VIDEO_OR_DIR",
                   help="video file, image folder, or a `kf simulate` output folder")
    p.add_argument("--out", required=True, metavar="MAP.zarr", help="map store to write")
    add_camera_arguments(p)
    p.add_argument("--window", type=int, default=50, help="W: frames compared with each keyframe")
    p.add_argument("--ratio", type=float, default=0.5, help="next keyframe: last S >= ratio*S_max")
    p.add_argument("--workers", type=int, default=1, help="processes for the similarities")
    p.add_argument("--origin", metavar="X,Y,HEADING",
                   help="pose of the first keyframe (default: the first pose of a simulator "
                        "frames.csv beside the frames, else 0,0,0)")
    p.add_argument("--features", choices=("orb", "sift"), help="feature type (default orb)")
    p.add_argument("--n-features", dest="n_features", type=int, help="keypoints per frame")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def _command_line(args) -> str:
    """The ``kf build`` call, rebuilt from the parsed arguments (for the provenance)."""
    parts = ["kf", "build", str(args.input), "--out", str(args.out), "--window",
             str(args.window), "--ratio", str(args.ratio), "--workers", str(args.workers)]
    for flag, value in (("--camera", args.camera), ("--origin", args.origin),
                        ("--features", args.features), ("--n-features", args.n_features)):
        if value is not None:
            parts += [flag, str(value)]
    for k in CAMERA_FLAGS + ("fov",):
        v = getattr(args, k, None)
        if v is not None:
            parts += [f"--{k.replace('_', '-')}", str(v)]
    return " ".join(shlex.quote(p) for p in parts)


def run(args) -> int:
    from kfcore.mapping.global_map import build_map
    from kfcore.io.store import save_map

    inputs = resolve_input(args.input)
    source = open_input_frames(inputs)
    camera, where = resolve_camera(args, inputs=inputs, frame_size=source.frame_size)
    if source.frame_size != (camera.width, camera.height):
        raise UserError(f"the frames of {inputs.frames} are {source.frame_size[0]}x"
                        f"{source.frame_size[1]} but the camera ({where}) is "
                        f"{camera.width}x{camera.height}")
    if args.origin:
        origin, origin_from = parse_pose(args.origin), "--origin"
    elif inputs.frames_csv is not None and first_pose_of_frames_csv(inputs.frames_csv) is not None:
        origin, origin_from = first_pose_of_frames_csv(inputs.frames_csv), str(inputs.frames_csv)
    else:
        origin, origin_from = np.zeros(3), "default"
    params = match_params_from_args(args)
    progress = not args.no_progress
    print(f"kf build: {inputs.frames} ({len(source) if source.n_frames else '?'} frames), "
          f"camera from {where}, origin {origin.round(3).tolist()} ({origin_from})",
          file=sys.stderr)
    kmap = build_map(source, camera, params, window=args.window, ratio=args.ratio,
                     workers=args.workers, origin=origin, tqdm_bar=progress,
                     source_path=inputs.frames,
                     command=_command_line(args))
    save_map(kmap, args.out, overwrite=True, progress=progress)
    n = int(kmap.provenance.get("frames_read", 0))
    share = 100.0 * len(kmap) / n if n else float("nan")
    print(f"{len(kmap)} keyframes from {n} frames ({share:.1f} %), {kmap.n_segments} segment(s), "
          f"{len(kmap.links)} links -> {args.out}")
    return 0
