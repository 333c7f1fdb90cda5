"""``kf build-many VIDEOS... --out DIR [--merge]``: one map per video, built in parallel, merged.

Each input (a video, an image folder, a ``kf simulate`` output folder) is
opened and its camera found as ``kf build`` does, every one of them before
any work; the maps are then built as tasks of one executor (``--workers``
local processes, or the workers of a ``--scheduler`` Dask cluster, which
open the inputs from the same paths), each map written to
``DIR/<input name>.zarr``. With ``--merge`` they are merged as ``kf merge``
does, in the order given, into ``DIR/merged.zarr``: the maps that cannot be
placed are reported and left out.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import shlex
import sys

import numpy as np

from kfcore import Camera
from kfcore.cli import UserError, arguments
from kfcore.cli._scheduler import add_scheduler_argument, open_executor
from kfcore.cli._sessions import EXIT_NOTHING_PLACED, report
from kfcore.cli.build import (add_camera_arguments, add_feature_arguments,
                              add_keyframe_arguments, first_pose_of_frames_table,
                              match_params_from_args, open_command_input)
from kfcore.cli.merge import add_merge_arguments, merge_params_from_args
from kfcore.io import open_input, save_map
from kfcore.mapping import build_map, merge_maps
from kfcore.matching import MatchParams

__all__ = ["register", "run", "build_one", "MERGED_NAME"]

#: The merged map's name in ``DIR``.
MERGED_NAME = "merged.zarr"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "build-many", help="build one map per video in parallel (and merge them)",
        description="One keyframe map per input, built as parallel tasks (local processes or "
                    "a Dask cluster), written to DIR/<name>.zarr; --merge merges them into "
                    f"DIR/{MERGED_NAME} in the order given (kf merge).")
    p.add_argument("inputs", nargs="+", metavar="VIDEO_OR_DIR",
                   help="videos, image folders or `kf simulate` output folders")
    p.add_argument("--out", required=True, metavar="DIR", type=arguments.output_folder,
                   help="folder of the maps (created; maps there are replaced)")
    p.add_argument("--merge", action="store_true",
                   help=f"merge the maps into DIR/{MERGED_NAME}")
    add_merge_arguments(p)
    add_camera_arguments(p)
    add_keyframe_arguments(p)
    p.add_argument("--workers", type=arguments.workers, default=1,
                   help="maps built at the same time (local processes)")
    add_scheduler_argument(p)
    add_feature_arguments(p)
    p.set_defaults(func=run)


def build_one(settings, item):
    """Build one map where the executor runs it: ``item = (input path, camera dict, origin)``."""
    path, camera, origin, command = item
    found = open_input(path, camera=Camera.from_dict(camera))
    try:
        return build_map(found.frames, found.camera, MatchParams.from_dict(settings["match"]),
                         window=settings["window"], ratio=settings["ratio"], workers=1,
                         origin=np.asarray(origin, np.float64), source_path=found.frames_path,
                         command=command)
    finally:
        found.frames.close()


def _name(path: str) -> str:
    p = Path(path)
    return (p.stem if p.is_file() else p.name) or "map"


def _inputs(args) -> list[tuple]:
    """Every input opened with its camera, its origin and its map's path, before any work."""
    out, names = [], {}
    for path in args.inputs:
        name = _name(path)
        if name in names:
            raise UserError(f"{path} and {names[name]} would both write {name}.zarr; give "
                            "inputs with different names")
        if name == Path(MERGED_NAME).stem and args.merge:
            raise UserError(f"{path} would write {MERGED_NAME}, the merged map's name")
        names[name] = path
        one = argparse.Namespace(**{**vars(args), "input": path})
        found = open_command_input(one)
        found.frames.close()
        first = first_pose_of_frames_table(found.frames_table)
        origin = np.zeros(3) if first is None else first
        command = " ".join(shlex.quote(p) for p in ["kf", "build-many", path, "--out",
                                                    str(args.out)])
        out.append((str(found.path), found.camera.to_dict(), [float(v) for v in origin],
                    command, Path(args.out) / f"{name}.zarr"))
    return out


def run(args) -> int:
    items = _inputs(args)
    settings = {"match": match_params_from_args(args).to_dict(), "window": args.window,
                "ratio": args.ratio}
    merge_params = merge_params_from_args(args)
    with open_executor(args) as executor:   # a scheduler is reached before anything is written
        maps = list(executor.map(build_one, [item[:4] for item in items], shared=settings))
        result = None
        if args.merge and len(maps) >= 2:
            result = merge_maps(maps, sources=[str(item[4]) for item in items],
                                params=merge_params, executor=executor,
                                command=" ".join(shlex.quote(a) for a in sys.argv))
    Path(args.out).mkdir(parents=True, exist_ok=True)
    for kmap, item in zip(maps, items):
        save_map(kmap, item[4], overwrite=True)
        print(f"{item[0]}: {len(kmap)} keyframes, {kmap.n_segments} segment(s) -> {item[4]}")
    if result is None:
        if args.merge:
            print("kf build-many: one map, nothing to merge", file=sys.stderr)
        return 0
    report(result, command="kf build-many")
    if len(result.left_out) == len(maps) - 1:
        print("kf build-many: no map could be placed on the first; no merged map written",
              file=sys.stderr)
        return EXIT_NOTHING_PLACED
    merged = Path(args.out) / MERGED_NAME
    save_map(result.kmap, merged, overwrite=True)
    print(f"-> {merged}")
    return 0
