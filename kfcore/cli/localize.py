"""``kf localize MAP.zarr VIDEO_OR_DIR --out traj.tum [--csv per-frame.csv]``.

Every frame is localized on its own (no state from earlier frames). Each gets a
status: "localized", "ambiguous" (another place of the map looks the same from
there) or "not_localized" (below the similarity threshold). Only localized
frames go to the TUM file (``--emit-ambiguous`` adds the ambiguous frames' best
guesses); the CSV lists every frame with its status and evidence. The frames must come from the map's camera:
a ``--camera`` (or a ``camera.yaml`` or the simulator's ``scene.yaml`` beside
the frames) that differs from the camera stored in the map is refused.

``--track`` follows pose hypotheses over the sequence instead
(:func:`kfcore.mapping.track_frames`): the path tells identical places apart,
a kidnap restarts the global search, and the CSV gains the columns
``hypotheses``, ``resolved_by_track`` and ``global_search``.
"""

from __future__ import annotations

import argparse

import os
from pathlib import Path

from kfcore import CAMERA_FIELDS, OPTICS_FIELDS, field_rule
from kfcore.cli import UserError, arguments
from kfcore.cli._scheduler import add_scheduler_argument, open_executor
from kfcore.cli.build import add_camera_arguments, open_command_input
from kfcore.io import (frame_timestamps, has_places, load_map, load_places, read_frames_table,
                       rectified_frames)
from kfcore.mapping import (DEFAULT_MIN_SIMILARITY, Localizer, LocalizerParams, PlaceGraph,
                            TrackerParams, places_of_run,
                            localize_frames, track_frames)

__all__ = ["register", "run", "cameras_differ", "timestamps_for", "add_localizer_arguments",
           "localizer_settings"]

#: Relative tolerance when comparing the frames' camera with the map's.
CAMERA_RTOL = 1e-3


def cameras_differ(a, b) -> list[str]:
    """Names of the camera fields that differ between two cameras (distortion and tilt too:
    the map's frames were rectified with its camera's)."""
    out = []
    for k in CAMERA_FIELDS:
        va, vb = float(getattr(a, k)), float(getattr(b, k))
        if abs(va - vb) > CAMERA_RTOL * max(1.0, abs(va), abs(vb)):
            out.append(f"{k} {vb:g} (frames) vs {va:g} (map)")
    for k in OPTICS_FIELDS:
        va, vb = float(getattr(a, k, 0.0)), float(getattr(b, k, 0.0))
        if abs(va - vb) > CAMERA_RTOL * max(0.01, abs(va), abs(vb)):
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
    """``--shortlist``, ``--max-searches``, ``--retrieval`` (see ``LocalizerParams``)."""
    parser.add_argument("--shortlist", type=arguments.non_negative_int, default=8,
                        help="keyframes compared per frame, chosen by ORB descriptor votes "
                             "(default 8; 0 = compare every keyframe in full)")
    parser.add_argument("--max-searches", dest="max_searches", type=arguments.non_negative_int,
                        default=3,
                        help="subblock searches per frame among the shortlist, in decreasing "
                             "number of ceiling points (default 3; 0 = no limit: the exact "
                             "best S of the shortlist)")
    retrieval = field_rule(LocalizerParams.__dataclass_fields__["retrieval"])
    parser.add_argument("--retrieval", choices=retrieval["choices"], default=None,
                        help="how the shortlist votes find the nearest keyframe descriptors: "
                             "flat = exhaustive (faiss), brute = exhaustive (OpenCV, the "
                             "reference; same votes), ivf / hnsw = approximate, sub-linear in "
                             f"the map (default {LocalizerParams().retrieval})")


def localizer_settings(args) -> LocalizerParams:
    """The :class:`kfcore.mapping.LocalizerParams` of the flags.

    Those of :func:`add_localizer_arguments`, and ``--min-similarity`` when the
    command has it (default :data:`kfcore.mapping.DEFAULT_MIN_SIMILARITY`).
    """
    min_similarity = getattr(args, "min_similarity", None)
    retrieval = getattr(args, "retrieval", None)
    return LocalizerParams(
        min_similarity=DEFAULT_MIN_SIMILARITY if min_similarity is None else min_similarity,
        shortlist=args.shortlist or None, max_searches=args.max_searches or None,
        **({} if retrieval is None else {"retrieval": retrieval}))


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "localize", help="localize every frame of a video or folder on a map",
        description="Each frame independently: the keyframe with the highest similarity S, its "
                    "relative pose composed with that keyframe's global pose; below the "
                    "threshold a frame is not localized (no pose).")
    p.add_argument("map", metavar="MAP.zarr")
    p.add_argument("input", metavar="VIDEO_OR_DIR",
                   help="video file, image folder, or a `kf simulate` output folder")
    p.add_argument("--out", required=True, metavar="traj.tum", type=arguments.output_file(),
                   help="TUM trajectory to write")
    p.add_argument("--csv", metavar="per-frame.csv", type=arguments.output_file(),
                   help="per-frame table (all frames)")
    add_camera_arguments(p)
    p.add_argument("--min-similarity", dest="min_similarity", default=None,
                   type=arguments.from_rule(LocalizerParams, "min_similarity"),
                   help="S below which a frame is not localized (default: "
                        "kfcore.mapping.DEFAULT_MIN_SIMILARITY = 10)")
    add_localizer_arguments(p)
    p.add_argument("--workers", type=arguments.workers, default=1, help="processes")
    add_scheduler_argument(p)
    p.add_argument("--track", action="store_true",
                   help="follow pose hypotheses over the sequence (frames in order) instead of "
                        "localizing each frame alone: the path tells identical places apart, a "
                        "frame no hypothesis explains restarts the global search (one process; "
                        "--workers and --scheduler are ignored)")
    p.add_argument("--frames", metavar="frames.csv", type=arguments.existing_file,
                   help="timestamps per frame index (default: a frames.csv beside the frames)")
    p.add_argument("--fps", type=arguments.positive_float, default=3.0,
                   help="frame rate for timestamps when there is no frames.csv")
    p.add_argument("--emit-ambiguous", dest="emit_ambiguous", action="store_true",
                   help="also write the best guess of every ambiguous frame to the TUM file "
                        "(the CSV's status column flags them)")
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run)


def _write_csv(table, path) -> None:
    """The per-frame table, written beside and renamed (no half file, no leftover)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        table.to_csv(tmp, index=False, float_format="%.6f")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _stored_places(map_path, kmap):
    """The map's stored place graph (``kf places --write``), or None."""
    if not has_places(map_path):
        return None
    try:
        graph = PlaceGraph.from_record(load_places(map_path))
        graph.check_map(kmap)
    except ValueError:
        return None          # kf info / kf places report a bad group; localization goes on
    return graph


def run(args) -> int:
    if args.csv is not None and Path(args.csv).resolve() == Path(args.out).resolve():
        raise UserError(f"--csv and --out name the same file ({args.out})")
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
    if cam is None:
        # no camera with the frames: they are the map camera's, rectified as its frames were
        source = rectified_frames(source, kmap.camera)
    settings = localizer_settings(args)
    stamps, stamps_from = timestamps_for(found, args)
    loc = Localizer(kmap, settings=settings)
    graph = _stored_places(args.map, kmap)
    if getattr(args, "track", False):
        # with the map's places, the tracked moves between rooms follow the place graph
        run_ = track_frames(loc, source, timestamps=stamps, settings=TrackerParams(),
                            places=graph, tqdm_bar=not args.no_progress)
    else:
        with open_executor(args) as executor:   # reached before anything is written
            run_ = localize_frames(loc, source, timestamps=stamps, workers=executor,
                                   tqdm_bar=not args.no_progress)
    run_.write_tum(args.out, emit_ambiguous=args.emit_ambiguous)
    if args.csv:
        table = run_.to_frame(emit_ambiguous=args.emit_ambiguous)
        if graph is not None:
            place, share = places_of_run(graph, run_.similarities, run_.keyframe, run_.status)
            names = [p.name for p in graph.places]
            table["place"] = [names[i] if i >= 0 else "" for i in place]
            table["place_share"] = share
        _write_csv(table, args.csv)
    n, m = len(run_), int(run_.localized.sum())
    n_amb = int(round(run_.share_ambiguous * n))
    print(f"{m} of {n} frames localized ({100.0 * m / n:.1f} %), {n_amb} ambiguous"
          + (" (best guesses written)" if args.emit_ambiguous and n_amb else "")
          + f", {n - m - n_amb} not localized"
          + (f" ({int(run_.resolved_by_track.sum())} decided by the path)"
             if run_.resolved_by_track is not None else "")
          + f"; timestamps from {stamps_from} -> {args.out}"
          + (f", {args.csv}" if args.csv else ""))
    return 0
