"""``kf eval traj.tum groundtruth.tum [--frames frames.csv] [--scene scene.yaml]``.

Position RMSE overall and per region, share of frames localized (always next
to the error), wrong-room frames (with the scene's polygons) and kidnap
recovery (with the simulator's ``frames.csv``). A ``frames.csv`` /
``scene.yaml`` lying beside ``groundtruth.tum`` is used when not given
(:func:`kfcore.io.find_companion_files`, the companion-file lookup of
:func:`kfcore.io.open_input`).
"""

from __future__ import annotations

import json
from pathlib import Path
import sys

from kfcore.cli import UserError, arguments
from kfcore.evaluation import evaluate_files
from kfcore.io import find_companion_files
from kfcore.sim import load_scene

__all__ = ["register", "run"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "eval", help="measure a TUM trajectory against ground truth",
        description="RMSE (m) overall and per region, share localized, wrong-room frames, "
                    "kidnap recovery. No alignment: the map is anchored at the study run's "
                    "first pose (the translation APE of evo_ape without --align).")
    p.add_argument("estimate", metavar="traj.tum")
    p.add_argument("groundtruth", metavar="groundtruth.tum")
    p.add_argument("--frames", metavar="frames.csv", type=arguments.existing_file,
                   help="regions and kidnap flags per timestamp (default: frames.csv beside "
                        "the ground truth)")
    p.add_argument("--scene", metavar="scene.yaml", type=arguments.existing_file,
                   help="scene whose polygons decide the region of an estimate (default: "
                        "scene.yaml beside the ground truth)")
    p.add_argument("--max-diff", dest="max_diff", type=arguments.non_negative_float,
                   default=0.01,
                   help="timestamp association tolerance, seconds")
    p.add_argument("--kidnap-tolerance", dest="kidnap_tolerance",
                   type=arguments.non_negative_float, default=0.5,
                   help="largest error (m) of a recovered kidnap")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    beside = find_companion_files(Path(args.groundtruth).parent)
    frames = args.frames if args.frames is not None else beside.frames_csv
    scene_path = args.scene if args.scene is not None else beside.scene_yaml
    scene = None
    if scene_path is not None:
        if not Path(scene_path).is_file():
            raise FileNotFoundError(f"scene file not found: {scene_path}")
        try:
            scene = load_scene(Path(scene_path))   # read_yaml: no aliases, at most 1 MiB
        except ValueError as exc:
            # the scene reader's messages start with the file (and its line)
            message = str(exc)
            if not message.startswith(str(scene_path)):
                message = f"cannot read the scene {scene_path}: {message}"
            raise UserError(message) from None
    ev = evaluate_files(args.estimate, args.groundtruth, frames_path=frames, scene=scene,
                        max_diff=args.max_diff, kidnap_tolerance=args.kidnap_tolerance)
    if ev.overall.n_localized == 0:
        print(f"kf eval: no pose of {args.estimate} matches a ground-truth timestamp "
              f"within {args.max_diff} s", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(ev.as_dict(), indent=2, allow_nan=True))
    else:
        print(f"{args.estimate} vs {args.groundtruth}"
              + (f" (regions from {frames})" if frames else "")
              + (f", wrong room from {scene_path}" if scene_path else ""))
        print(ev.table())
    return 0
