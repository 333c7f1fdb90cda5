"""``kf merge A.zarr B.zarr [C.zarr ...] --out M.zarr``: several maps in one.

The maps of several robots, or of one robot on several days, are joined from
their keyframe images alone (:func:`kfcore.mapping.merge_maps`): the merged
map is in the frame of the first map, every other map is placed only when
several neighbouring keyframe pairs agree on where it lies, and a map that
cannot be placed is left out and reported on one line (never fused on a
guess). The other maps' anchors (their build's ``--origin``) are ignored.

Every input is checked before anything is written: each must be a kfmap store
of the same schema version and of the same camera, no map may be given twice,
and a ``--scheduler`` must answer. When no map but the first can be placed,
nothing is written and the exit status is 1.
"""

from __future__ import annotations

import argparse
import shlex
import sys

from kfcore.cli import arguments
from kfcore.cli._scheduler import add_scheduler_argument, open_executor
from kfcore.cli._sessions import EXIT_NOTHING_PLACED, check_merge_inputs, report
from kfcore.io import load_map, save_map
from kfcore.mapping import MergeParams, merge_maps

__all__ = ["register", "run", "add_merge_arguments", "merge_params_from_args"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "merge", help="merge the maps of several robots or sessions into one map",
        description="Find where maps overlap from their images (histogram prefilter, descriptor "
                    "retrieval, verification by S), place each map only when several "
                    "neighbouring keyframe pairs agree, and solve one joint pose graph. The "
                    "merged map is in the frame of the first map; a map that cannot be placed "
                    "is left out and reported.")
    p.add_argument("maps", nargs="+", metavar="MAP.zarr", help="two or more map stores; the "
                   "first is the reference frame")
    p.add_argument("--out", required=True, metavar="M.zarr", type=arguments.map_store_output,
                   help="merged map store to write (a map store there is replaced)")
    add_merge_arguments(p)
    p.add_argument("--workers", type=arguments.workers, default=1,
                   help="processes for the keyframe pair matches")
    add_scheduler_argument(p)
    p.set_defaults(func=run)


def add_merge_arguments(parser: argparse.ArgumentParser) -> None:
    """The merge's own flags (``--min-agreeing-pairs``), shared with ``kf build --append``."""
    parser.add_argument("--min-agreeing-pairs", dest="min_agreeing_pairs",
                        type=arguments.from_rule(MergeParams, "min_agreeing_pairs"),
                        default=None,
                        help="agreeing keyframe pairs (of as many distinct keyframes) a map's "
                             f"placement needs (default {MergeParams().min_agreeing_pairs})")


def merge_params_from_args(args) -> MergeParams:
    """The :class:`kfcore.mapping.MergeParams` of the flags."""
    value = getattr(args, "min_agreeing_pairs", None)
    return MergeParams() if value is None else MergeParams(min_agreeing_pairs=value)


def _command_line(args) -> str:
    parts = ["kf", "merge", *[str(m) for m in args.maps], "--out", str(args.out)]
    if args.min_agreeing_pairs is not None:
        parts += ["--min-agreeing-pairs", str(args.min_agreeing_pairs)]
    return " ".join(shlex.quote(p) for p in parts)


def run(args) -> int:
    check_merge_inputs(args.maps)
    params = merge_params_from_args(args)
    maps = [load_map(path) for path in args.maps]
    with open_executor(args) as executor:   # a scheduler is reached before anything is written
        result = merge_maps(maps, sources=args.maps, params=params, executor=executor,
                            command=_command_line(args))
    report(result)
    if len(result.left_out) == len(maps) - 1:
        print(f"kf merge: no map could be placed on {args.maps[0]}; nothing written",
              file=sys.stderr)
        return EXIT_NOTHING_PLACED
    save_map(result.kmap, args.out, overwrite=True)
    print(f"-> {args.out}")
    return 0
