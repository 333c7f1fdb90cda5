"""``kf mosaic MAP.zarr --out mosaic.png``: the keyframes drawn at their global poses.

Writes the PNG and, beside it, ``<name>.json`` with the scale and the
world <-> pixel transform (world ``+x`` right, ``+y`` up; pixel ``(col, row)``
is at ``x = x_min + col * m``, ``y = y_max - row * m``).

Only keyframes whose poses are in one frame are drawn together
(:func:`kfcore.mapping.mosaic.pose_frames`): by default the map's frame (the
first segment and the segments anchored to it). A segment left unanchored is
left out, with a warning on stderr; ``--segment N`` draws the frame of segment
``N`` instead, and ``--panels`` also writes every unanchored segment to a
panel of its own, ``<name>-segment<N>.png`` (and its ``.json``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import sys

import cv2
import numpy as np

from kfcore.cli import UserError, arguments
from kfcore.io import load_map
from kfcore.mapping import frame_of_segment, make_mosaic, pose_frames

__all__ = ["register", "run", "draw_poses", "write_mosaic_png", "panel_path"]


def draw_poses(mosaic, poses, *, color=(0, 0, 255)) -> np.ndarray:
    """The mosaic in colour (BGR) with a dot and a heading tick per pose."""
    img = cv2.cvtColor(mosaic.image, cv2.COLOR_GRAY2BGR)
    length = 0.3 / mosaic.metres_per_pixel
    for x, y, h in poses:
        c, r = mosaic.world_to_pixel(np.array([x, y]))
        tip = (c + length * np.cos(h), r - length * np.sin(h))
        cv2.circle(img, (int(round(c)), int(round(r))), 3, color, -1, cv2.LINE_AA)
        cv2.line(img, (int(round(c)), int(round(r))), (int(round(tip[0])), int(round(tip[1]))),
                 color, 1, cv2.LINE_AA)
    return img


def write_mosaic_png(mosaic, path, *, poses=None) -> Path:
    """PNG and its ``.json`` transform beside, both written beside and renamed.

    Both temporary files are written first, then renamed one after the other;
    on any error neither is left behind (and an earlier pair stays as it was).
    """
    path = Path(path)
    meta_path = path.with_suffix(".json")
    for target in (path, meta_path):
        if target.is_dir():
            raise UserError(f"{target} is a folder; give the name of a file to write")
    img = mosaic.image if poses is None else draw_poses(mosaic, poses)
    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise UserError(f"could not encode the mosaic as PNG for {path}")
    meta = {"metres_per_pixel": mosaic.metres_per_pixel, "x_min": mosaic.x_min,
            "y_max": mosaic.y_max, "width": int(mosaic.image.shape[1]),
            "height": int(mosaic.image.shape[0]), "extent": list(mosaic.extent),
            "world_to_pixel": mosaic.world_to_pixel_matrix.tolist(),
            "convention": "pixel (col, row) centre = world (x_min + col*m, y_max - row*m); "
                          "+x right, +y up"}
    tmp_png = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp_meta = meta_path.with_name(f".{meta_path.name}.tmp-{os.getpid()}")
    try:
        tmp_png.write_bytes(buf.tobytes())
        tmp_meta.write_text(json.dumps(meta, indent=2))
        os.replace(tmp_png, path)
        os.replace(tmp_meta, meta_path)
    finally:
        for tmp in (tmp_png, tmp_meta):
            if tmp.exists():
                tmp.unlink()
    return path


def register(subparsers) -> None:
    p = subparsers.add_parser("mosaic", help="draw a map's keyframes into one ceiling image",
                              description=__doc__.splitlines()[0])
    p.add_argument("map", metavar="MAP.zarr")
    p.add_argument("--out", required=True, metavar="mosaic.png",
                   type=arguments.output_file(".png"),
                   help="PNG to write (and its transform, the same name with .json)")
    p.add_argument("--scale", type=arguments.positive_float, default=None, metavar="M_PER_PX",
                   help="metres per mosaic pixel (default: the keyframes' own, 1/s)")
    p.add_argument("--max-side", dest="max_side", type=arguments.integer(2), default=4000,
                   help="largest side, pixels (default 4000; the scale is raised to fit)")
    p.add_argument("--poses", action="store_true", help="draw the keyframe poses")
    p.add_argument("--segment", type=arguments.integer(0), default=None, metavar="N",
                   help="draw the pose frame of segment N (default: the map's frame, the first "
                        "segment and those anchored to it)")
    p.add_argument("--panels", action="store_true",
                   help="also write each unanchored segment to OUT-segment<N>.png (+ .json)")
    p.set_defaults(func=run)


def panel_path(out, segment: int) -> Path:
    """Where ``--panels`` writes the panel of ``segment``: ``<out stem>-segment<N>.png``."""
    out = Path(out)
    return out.with_name(f"{out.stem}-segment{int(segment)}{out.suffix}")


def _check_target(path: Path) -> None:
    for target in (path, path.with_suffix(".json")):
        if target.is_dir():
            raise UserError(f"--out: {target} would replace a folder")


def run(args) -> int:
    _check_target(Path(args.out))
    kmap = load_map(args.map)
    if args.segment is not None:
        if args.panels:
            raise UserError("--panels and --segment are exclusive: --panels writes the map's "
                            "frame and every unanchored segment")
        try:
            drawn = frame_of_segment(kmap, args.segment)
        except ValueError as exc:
            raise UserError(f"--segment: {exc}") from None
    else:
        drawn = pose_frames(kmap)[0]
    panels = [g for g in pose_frames(kmap)[1:]] if args.panels else []
    for group in panels:
        _check_target(panel_path(args.out, group[0]))
    # every image is drawn before the first file is written
    mosaics = [(Path(args.out), make_mosaic(kmap, metres_per_pixel=args.scale,
                                            max_side=args.max_side, segments=drawn))]
    mosaics += [(panel_path(args.out, g[0]), make_mosaic(kmap, metres_per_pixel=args.scale,
                                                          max_side=args.max_side, segments=g))
                for g in panels]
    for path, mosaic in mosaics:
        write_mosaic_png(mosaic, path, poses=kmap.poses[mosaic.keyframes] if args.poses
                         else None)
        h, w = mosaic.image.shape
        what = ", ".join(map(str, mosaic.segments))
        print(f"{len(mosaic.keyframes)} of {len(kmap)} keyframes (segment(s) {what}) -> {path} "
              f"({w}x{h} px, {mosaic.metres_per_pixel:.4f} m/px, pixel (0,0) at world "
              f"({mosaic.x_min:.3f}, {mosaic.y_max:.3f}) m; transform in "
              f"{path.with_suffix('.json')})")
    main = mosaics[0][1]
    if main.warning and not panels:
        print(f"WARNING: {main.warning}; draw them with --segment N, or --panels for one "
              "image per unanchored segment", file=sys.stderr)
    elif main.warning:
        print(f"WARNING: {main.warning}; each is in its own panel above", file=sys.stderr)
    return 0
