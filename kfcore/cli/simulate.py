"""``kf simulate``: render a simulated run (frames, ground truth, scene) to a folder."""

from __future__ import annotations

import argparse

from kfcore.cli import UserError, arguments
from kfcore.sim import Nuisances, list_presets, load_scene, simulate, write_run

__all__ = ["register", "run_command"]


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate",
        help="render a simulated upward-looking camera run with ground truth",
        description="Render a run of a built-in preset or a scene file (YAML/JSON, schema in "
                    "docs/scene-schema.md): frames/000000.png..., groundtruth.tum, odometry.tum, frames.csv, "
                    "scene.yaml, and video.mp4 with --video.",
    )
    p.add_argument("scene", nargs="?", metavar="PRESET_OR_SCENE.yaml",
                   type=arguments.preset_or_scene, help="preset name (see --list) or scene file")
    p.add_argument("--out", metavar="DIR", type=arguments.output_folder,
                   help="output folder (created)")
    p.add_argument("--run", default="study",
                   help="run of the scene (default: study; the presets have study, localize)")
    p.add_argument("--size", default="320x240", type=arguments.frame_size,
                   help="image size WxH (default: 320x240)")
    p.add_argument("--seed", type=arguments.non_negative_int, default=0,
                   help="seed of the nuisances (default: 0)")
    p.add_argument("--video", action="store_true", help="also write video.mp4")
    p.add_argument("--color", action="store_true", help="RGB frames instead of gray")
    p.add_argument("--clean", action="store_true",
                   help="no nuisances (noise, exposure drift, blur), whatever the scene says")
    p.add_argument("--overwrite", action="store_true", help="replace a non-empty --out folder")
    p.add_argument("--list", action="store_true", help="list the built-in presets and exit")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_command)


def run_command(args: argparse.Namespace) -> int:
    if args.list:
        for name in list_presets():
            scene = load_scene(name)
            runs = ", ".join(f"{r} ({len(simulate(scene, r))} frames)" for r in scene.runs)
            print(f"{name:16s} {scene.description or scene.name}  runs: {runs}")
        return 0
    if not args.scene:
        raise UserError("give a preset name or a scene file (or --list)")
    if not args.out:
        raise UserError("--out DIR is required")
    scene = load_scene(args.scene)
    if args.run not in scene.runs:
        raise UserError(f"--run {args.run!r}: the scene {scene.name} has no such run "
                        f"(its runs: {', '.join(scene.runs)})")
    run = simulate(scene, args.run, size=args.size, seed=args.seed, color=args.color,
                   nuisances=Nuisances() if args.clean else None)
    out = write_run(run, args.out, video=args.video, progress=not args.quiet,
                    overwrite=args.overwrite)
    print(f"wrote {len(run)} frames of {scene.name}/{args.run} ({run.size[0]}x{run.size[1]}) to {out}")
    return 0
