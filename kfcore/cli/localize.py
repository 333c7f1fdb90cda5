"""``kf localize MAP.zarr VIDEO_OR_DIR --out traj.tum [--csv per-frame.csv]``.

Every frame is localized on its own (no state from earlier frames). Frames
below the similarity threshold are "not localized": left out of the TUM file,
listed in the CSV with the reason. The frames must come from the map's camera:
a ``--camera`` (or a ``camera.yaml`` or the simulator's ``scene.yaml`` beside
the frames) that differs from the camera stored in the map is refused.
"""

from __future__ import annotations

import argparse

from kfcore.cli import UserError
from kfcore.cli.build import add_camera_arguments, open_command_input
from kfcore.io import frame_timestamps, load_map, read_frames_table
from kfcore.mapping import DEFAULT_MIN_SIMILARITY, Localizer, LocalizerParams, localize_frames

__all__ = ["register", "run", "cameras_differ", "timestamps_for", "add_localizer_arguments",
           "localizer_settings"]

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


def timestamps_for(found, args):
    """``(mapping index -> seconds, description)`` for the frames of an input.

    From ``--frames frames.csv``, else the ``frames.csv`` beside the frames
    (``found`` is the :class:`kfcore.io.Input`), else ``index / --fps``.
    """
    path = getattr(args, "frames", None)
    if path is not None:
        return frame_timestamps(read_frames_table(path)), str(path)
    stamps = found.timestamps()
    if stamps is not None:
        return stamps, str(found.frames_table_path)
    fps = float(args.fps)
    return (lambda i: i / fps), f"frame index / {fps:g} fps"


def add_localizer_arguments(parser: argparse.ArgumentParser) -> None:
    """``--shortlist`` and ``--max-searches`` (see :class:`kfcore.mapping.LocalizerParams`)."""
    parser.add_argument("--shortlist", type=int, default=8,
                        help="keyframes compared per frame, chosen by ORB descriptor votes "
                             "(default 8; 0 = compare every keyframe in full)")
    parser.add_argument("--max-searches", dest="max_searches", type=int, default=3,
                        help="subblock searches per frame among the shortlist, in decreasing "
                             "number of ceiling points (default 3; 0 = no limit: the exact "
                             "best S of the shortlist)")


def localizer_settings(args) -> LocalizerParams:
    """The :class:`kfcore.mapping.LocalizerParams` of the flags.

    Those of :func:`add_localizer_arguments`, and ``--min-similarity`` when the
    command has it (default :data:`kfcore.mapping.DEFAULT_MIN_SIMILARITY`).
    """
    if args.shortlist < 0:
        raise UserError(f"--shortlist must be >= 0, got {args.shortlist}")
    if args.max_searches < 0:
        raise UserError(f"--max-searches must be >= 0, got {args.max_searches}")
    min_similarity = getattr(args, "min_similarity", None)
    return LocalizerParams(
        min_similarity=DEFAULT_MIN_SIMILARITY if min_similarity is None else min_similarity,
        shortlist=args.shortlist or None, max_searches=args.max_searches or None)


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
                        "kfcore.mapping.DEFAULT_MIN_SIMILARITY = 10)")
    add_localizer_arguments(p)
    p.add_argument("--workers", type=int, default=1, help="processes")
    p.add_argument("--frames", metavar="frames.csv",
                   help="timestamps per frame index (default: a frames.csv beside the frames)")
    p.add_argument("--fps", type=float, default=3.0,
                   help="frame rate for timestamps when there is no frames.csv")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:

    kmap = load_map(args.map)
    found = open_command_input(args, camera_required=False)
    source, cam, where = found.frames, found.camera, found.camera_source
    if cam is not None:
        diff = cameras_differ(kmap.camera, cam)
        if diff:
            raise UserError(f"the frames' camera ({where}) is not the camera the map "
                            f"{args.map} was built with: {'; '.join(diff)}")
    kmap.camera.check_frame_size(*source.frame_size, name=f"the frames of {found.frames_path}",
                                 whose=f"the camera of the map {args.map}")
    settings = localizer_settings(args)
    stamps, stamps_from = timestamps_for(found, args)
    loc = Localizer(kmap, settings=settings)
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
