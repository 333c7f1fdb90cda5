"""``kf localize MAP.zarr VIDEO_OR_DIR --out traj.tum [--csv per-frame.csv]``.

Every frame is localized on its own (no state from earlier frames). Frames
below the similarity threshold are "not localized": left out of the TUM file,
listed in the CSV with the reason. The frames must come from the map's camera:
a ``--camera`` (or the simulator's ``scene.yaml`` beside the frames) that
differs from the camera stored in the map is refused.
"""

from __future__ import annotations

import argparse


import numpy as np

from kfcore.cli import UserError
from kfcore.cli.build import add_camera_arguments, resolve_camera, resolve_input

#: Relative tolerance when comparing the frames' camera with the map's.
CAMERA_RTOL = 1e-3


def cameras_differ(a, b) -> list[str]:
    """Names of the camera fields that differ between two cameras."""
    out = []
    for k in ("fx", "fy", "cx", "cy", "width", "height", "ceiling_height"):
        va, vb = float(getattr(a, k)), float(getattr(b, k))
        if abs(va - vb) > CAMERA_RTOL * max(1.0, abs(va), abs(vb)):
            out.append(f"{k} {vb:g} (frames) vs {va:g} (map)")
    return out


def timestamps_for(inputs, args, n_hint=None):
    """``(mapping index -> seconds, description)`` for the frames of an input."""
    import pandas as pd

    path = getattr(args, "frames", None) or inputs.frames_csv
    if path is not None:
        try:
            df = pd.read_csv(path)
        except Exception as exc:
            raise UserError(f"cannot read the frames table {path} ({exc})") from None
        if "timestamp" not in df.columns:
            raise UserError(f"{path} has no 'timestamp' column")
        idx = df["index"].to_numpy(int) if "index" in df.columns else np.arange(len(df))
        return dict(zip(idx.tolist(), df["timestamp"].to_numpy(float).tolist())), str(path)
    fps = float(args.fps)
    return (lambda i: i / fps), f"frame index / {fps:g} fps"


def add_localizer_arguments(parser: argparse.ArgumentParser) -> None:
    """``--shortlist`` and ``--max-searches`` (see :class:`kfcore.mapping.localize.Localizer`)."""
    parser.add_argument("--shortlist", type=int, default=8,
                        help="keyframes compared per frame, chosen by ORB descriptor votes "
                             "(default 8; 0 = compare every keyframe in full)")
    parser.add_argument("--max-searches", dest="max_searches", type=int, default=3,
                        help="subblock searches per frame among the shortlist, in decreasing "
                             "number of ceiling points (default 3; 0 = no limit: the exact "
                             "best S of the shortlist)")


def localizer_options(args) -> dict:
    """The :class:`kfcore.mapping.localize.Localizer` keywords of :func:`add_localizer_arguments`."""
    if args.shortlist < 0:
        raise UserError(f"--shortlist must be >= 0, got {args.shortlist}")
    if args.max_searches < 0:
        raise UserError(f"--max-searches must be >= 0, got {args.max_searches}")
    return {"shortlist": args.shortlist or None, "max_searches": args.max_searches or None}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "localize", help="localize every frame of a video or folder on a map",
        description="Each frame independently: the keyframe with the highest similarity S, its "
                    "relative pose composed with that keyframe's global pose; below the "
                    "threshold a frame is not localized (no pose).")
    p.add_argument("map", metavar="MAP.zarr")
    p.add_argument("input", metavar="VIDEO_OR_DIR",
                   help="video file, image folder, or a `kf simulate` output folder")
    p.add_argument("--out", required=True, metavar="traj.tum", help="TUM trajectory to write")
    p.add_argument("--csv", metavar="per-frame.csv", help="per-frame table (all frames)")
    add_camera_arguments(p)
    p.add_argument("--min-similarity", dest="min_similarity", type=float, default=None,
                   help="S below which a frame is not localized (default: "
                        "kfcore.mapping.localize.DEFAULT_MIN_SIMILARITY = 10)")
    add_localizer_arguments(p)
    p.add_argument("--workers", type=int, default=1, help="processes")
    p.add_argument("--frames", metavar="frames.csv",
                   help="timestamps per frame index (default: a frames.csv beside the frames)")
    p.add_argument("--fps", type=float, default=3.0,
                   help="frame rate for timestamps when there is no frames.csv")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from kfcore.mapping.localize import DEFAULT_MIN_SIMILARITY, Localizer, localize_frames
    from kfcore.io.store import load_map
    from kfcore.cli.build import open_input_frames

    kmap = load_map(args.map)
    inputs = resolve_input(args.input)
    source = open_input_frames(inputs)
    cam, where = resolve_camera(args, inputs=inputs, frame_size=source.frame_size,
                                required=False)
    if cam is not None:
        diff = cameras_differ(kmap.camera, cam)
        if diff:
            raise UserError(f"the frames' camera ({where}) is not the camera the map "
                            f"{args.map} was built with: {'; '.join(diff)}")
    if source.frame_size != (kmap.camera.width, kmap.camera.height):
        raise UserError(f"the frames of {inputs.frames} are {source.frame_size[0]}x"
                        f"{source.frame_size[1]} but the map {args.map} was built with a "
                        f"{kmap.camera.width}x{kmap.camera.height} camera")
    options = localizer_options(args)
    stamps, stamps_from = timestamps_for(inputs, args)
    loc = Localizer(kmap, min_similarity=DEFAULT_MIN_SIMILARITY if args.min_similarity is None
                    else args.min_similarity, **options)
    run_ = localize_frames(loc, source, timestamps=stamps, workers=args.workers,
                           tqdm_bar=not args.no_progress)
    run_.write_tum(args.out)
    if args.csv:
        run_.to_frame().to_csv(args.csv, index=False, float_format="%.6f")
    n, m = len(run_), int(run_.localized.sum())
    print(f"{m} of {n} frames localized ({100.0 * m / n:.1f} %), {n - m} not localized; "
          f"timestamps from {stamps_from} -> {args.out}"
          + (f", {args.csv}" if args.csv else ""))
    return 0
