"""``kf demo [--out DIR] [--preset paper-site] [--workers N] [--quick]``: the main job.

Simulates a preset's study and localization runs (``kfcore.sim``), builds the
keyframe map from the study frames, localizes every frame of the other run,
evaluates against ground truth, runs the two baselines on the same frames,
writes a report (``DIR/report.html`` + PNGs) and prints the tables.
``--quick`` runs the small ``tiny`` preset (seconds, for tests and a first look).

Output folder::

    DIR/study/      frames/, groundtruth.tum, frames.csv, scene.yaml
    DIR/localize/   the same for the localization run
    DIR/map.zarr    the keyframe map
    DIR/traj.tum, DIR/per-frame.csv                       the method
    DIR/traj_every_k.tum, DIR/traj_feature_only.tum       the baselines
    DIR/summary.json, DIR/report.html, DIR/*.png
"""

from __future__ import annotations

import json
from pathlib import Path
import shutil
import socket
import sys
import time

import numpy as np

from kfcore import sim
from kfcore.cli import UserError, arguments, serve
from kfcore.cli._scheduler import add_scheduler_argument, open_executor
from kfcore.cli.localize import add_localizer_arguments, localizer_settings
from kfcore.cli.mosaic import write_mosaic_png
from kfcore.evaluation import (MethodResult, comparison_text, evaluate, read_frames_csv, region_lookup,
                               write_report)
from kfcore.io import Trajectory, open_input, read_tum, save_map
from kfcore.mapping import (FeatureOnlyLocalizer, Localizer, build_map, every_k_map, frame_coverage,
                            localize_frames, make_mosaic, select_frames, shortlist_recall)

__all__ = ["register", "run", "check_demo_runs", "DEMO_RUNS"]


def register(subparsers) -> None:
    p = subparsers.add_parser("demo", help="simulate, build, localize, evaluate, report",
                              description=__doc__.splitlines()[0])
    p.add_argument("--out", default="kf-demo", metavar="DIR", type=arguments.output_folder,
                   help="output folder (its demo files are replaced; a new folder is removed "
                        "again when the demo fails)")
    p.add_argument("--preset", default="paper-site", type=arguments.preset_or_scene,
                   help="simulator preset or scene file (default paper-site)")
    p.add_argument("--quick", action="store_true", help="the tiny preset (seconds)")
    p.add_argument("--workers", type=arguments.workers, default=2, help="processes (default 2)")
    add_scheduler_argument(p)
    p.add_argument("--size", default="320x240", type=arguments.frame_size,
                   help="frame size WxH (default 320x240)")
    p.add_argument("--seed", type=arguments.non_negative_int, default=0,
                   help="seed of the simulator's nuisances (default 0)")
    add_localizer_arguments(p)
    p.add_argument("--check-shortlist", dest="check_shortlist", type=arguments.non_negative_int,
                   default=0,
                   metavar="EVERY",
                   help="also compare the shortlist with the full comparison on every "
                        "EVERY-th localization frame (slow; 0 = off)")
    p.add_argument("--every", type=arguments.positive_int, default=1, metavar="N",
                   help="localize every N-th frame of the localization run only (default 1)")
    p.add_argument("--no-baselines", dest="baselines", action="store_false")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--serve", action="store_true",
                   help="then serve the workbench on the demo map (127.0.0.1; Ctrl-C stops it)")
    p.add_argument("--port", type=arguments.port, default=5006,
                   help="with --serve: port (default 5006, or a free one when it is taken)")
    p.set_defaults(func=run)


#: The runs the demo simulates: it maps the first and localizes the second on that map.
DEMO_RUNS = ("study", "localize")


def check_demo_runs(preset: str) -> None:
    """UserError (one line) unless the preset has the runs the demo needs (:data:`DEMO_RUNS`).

    A preset of several robots (``three-robots``: runs ``robot1`` ... and
    ``localize``) has no study run: its maps are built with ``kf build-many``
    and joined with ``kf merge``.
    """
    runs = list(sim.load_scene(preset).runs)
    missing = [r for r in DEMO_RUNS if r not in runs]
    if missing:
        raise UserError(
            f"--preset {preset} has no {' or '.join(repr(r) for r in missing)} run (its runs: "
            f"{', '.join(runs) or 'none'}); the demo maps a 'study' run and localizes a "
            "'localize' run: for the runs of several robots, kf simulate each run, build their "
            "maps with kf build-many and join them with kf merge (or kf build-many --merge)")


def run(args) -> int:
    out = Path(args.out)
    check_demo_runs("tiny" if args.quick else args.preset)   # before any work or file
    with open_executor(args) as executor:     # a scheduler is reached before anything is written
        new_folder = not out.exists()
        try:
            _make_demo(args, out, executor)
        except BaseException:
            if new_folder:         # nothing partial is left: the folder did not exist before
                shutil.rmtree(out, ignore_errors=True)
            raise
    if args.serve:
        return _serve(out / "map.zarr", args.port)
    return 0


def _make_demo(args, out: Path, executor) -> None:
    """Every step of the demo into ``out`` (the flags were checked by the parser).

    The parallel work runs on ``executor`` (``--workers`` processes or the
    ``--scheduler`` cluster, whose workers read the frames the demo writes).
    """
    preset = "tiny" if args.quick else args.preset
    settings = localizer_settings(args)
    progress = not args.no_progress
    say = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    timings = {}

    t0 = time.perf_counter()
    study = sim.simulate(preset, run="study", size=args.size, seed=args.seed)
    other = sim.simulate(preset, run="localize", size=args.size, seed=args.seed)
    scene, camera = study.scene, study.camera
    out.mkdir(parents=True, exist_ok=True)
    sim.write_run(study, out / "study", progress=progress, overwrite=True)
    sim.write_run(other, out / "localize", progress=progress, overwrite=True)
    timings["simulate_s"] = time.perf_counter() - t0

    # -- the map -------------------------------------------------------------------
    gt_study = study.groundtruth
    origin = gt_study[["x", "y", "heading"]].to_numpy(float)[0]
    t0 = time.perf_counter()
    study_input = open_input(out / "study", camera=camera)
    source = study_input.frames
    kmap = build_map(source, camera, window=50, ratio=0.5, workers=executor, origin=origin,
                     tqdm_bar=progress, source_path=study_input.frames_path,
                     command=f"kf demo --preset {preset}")
    timings["build_s"] = time.perf_counter() - t0
    save_map(kmap, out / "map.zarr", overwrite=True, progress=False)
    n_study = len(gt_study)
    covered = frame_coverage(kmap, n_study)
    kf_err = np.hypot(*(kmap.poses[:, :2]
                        - gt_study[["x", "y"]].to_numpy(float)[kmap.frame_indices]).T)
    mosaic = make_mosaic(kmap)
    write_mosaic_png(mosaic, out / "mosaic.png")
    say(f"map: {len(kmap)} keyframes from {n_study} frames "
        f"({100.0 * len(kmap) / n_study:.2f} %), {kmap.n_segments} segment(s), "
        f"{100.0 * covered.mean():.1f} % of study frames overlap a keyframe, "
        f"keyframe pose error max {kf_err.max():.3f} m")

    # -- localization: the method and the baselines ------------------------------------
    loc_input = open_input(out / "localize", camera=camera)
    stamps = loc_input.timestamps()
    gt = read_tum(loc_input.groundtruth_path)
    frames_table = read_frames_csv(loc_input.frames_table_path)
    region_of = region_lookup(scene)
    if args.every > 1:
        keep = np.arange(len(gt)) % args.every == 0
        gt = Trajectory(timestamps=gt.timestamps[keep], poses=gt.poses[keep])
        frames_table = frames_table[np.arange(len(frames_table)) % args.every == 0]

    def loc_frames():
        src = loc_input.frames
        if args.every == 1:
            return src
        return select_frames(src, range(0, len(src), args.every))

    def run_method(name, localizer, tum_name, n_kf, note=""):
        t = time.perf_counter()
        res = localize_frames(localizer, loc_frames(),
                              timestamps=stamps, workers=executor, tqdm_bar=progress)
        dt = time.perf_counter() - t
        res.write_tum(out / tum_name)
        ev = evaluate(read_tum(out / tum_name) if res.localized.any() else
                      _empty_trajectory(), gt, frames=frames_table, region_of=region_of)
        timings[f"localize_{tum_name}_s"] = dt
        say(f"{name}: {len(res) / dt:.1f} frames/s")
        return MethodResult(name=name, run=res, evaluation=ev, n_keyframes=n_kf, note=note), res

    loc = Localizer(kmap, settings=settings)
    method, res = run_method("method (content similarity)", loc, "traj.tum", len(kmap))
    res.to_frame().to_csv(out / "per-frame.csv", index=False, float_format="%.6f")
    results = [method]
    if args.baselines:
        t = time.perf_counter()
        kmap_k = every_k_map(study_input.frames, camera,
                             n_keyframes=len(kmap), n_frames=n_study, origin=origin)
        timings["build_every_k_s"] = time.perf_counter() - t
        k = kmap_k.params["baseline"]["k"]
        r_a, _ = run_method(f"(a) every {k} frames", Localizer(kmap_k,
                            settings=settings), "traj_every_k.tum", len(kmap_k),
                            note=f"{len(kmap_k)} keyframes every {k} frames, "
                                 f"{kmap_k.n_segments} segment(s)")
        r_b, _ = run_method("(b) ORB inliers (RANSAC)", FeatureOnlyLocalizer(kmap),
                            "traj_feature_only.tum", len(kmap),
                            note="the method's keyframes, chosen by ORB RANSAC inliers")
        results += [r_a, r_b]

    shortlist_info = None
    if args.check_shortlist and loc.shortlist is not None:
        rec = shortlist_recall(loc, loc_frames(),
                               every=args.check_shortlist, workers=executor,
                               tqdm_bar=progress)
        diff = rec.pose_difference_m
        shortlist_info = {"frames_checked": rec.n_frames, "kept": rec.n_kept,
                          "recall": rec.recall, "misses": rec.misses,
                          "worst_rank_of_best": int(rec.rank_of_best.max())
                          if rec.rank_of_best.size else None,
                          "same_choice": rec.n_same_choice,
                          "pose_difference_max_m": float(np.nanmax(diff))
                          if np.isfinite(diff).any() else None}
        worst = shortlist_info["pose_difference_max_m"]
        say(f"shortlist of {loc.shortlist}: holds the full comparison's keyframe on "
            f"{rec.n_kept}/{rec.n_frames} frames (worst rank "
            f"{shortlist_info['worst_rank_of_best']}); the localizer picks it on "
            f"{rec.n_same_choice}/{rec.n_frames}, largest position difference "
            + ("n/a" if worst is None else f"{worst:.4f} m"))

    summary = {
        "preset": preset, "study_frames": n_study, "keyframes": len(kmap),
        "keyframe_share": len(kmap) / n_study, "segments": kmap.n_segments,
        "study_frames_covered": float(covered.mean()),
        "keyframe_pose_error_max_m": float(kf_err.max()),
        "localize_frames": len(gt), "localizer": loc.settings.to_dict(),
        # the shortlist in effect: None when the map has no more keyframes than the setting
        "shortlist_in_effect": loc.shortlist,
        "mosaic_m_per_px": mosaic.metres_per_pixel,
        **{k: round(v, 2) for k, v in timings.items()},
    }
    if shortlist_info:
        summary["shortlist_check"] = shortlist_info
    (out / "summary.json").write_text(json.dumps(
        {"summary": summary, "methods": {m.name: m.evaluation.as_dict() for m in results}},
        indent=2, default=float))
    page = write_report(out, kmap=kmap, mosaic=mosaic, results=results, groundtruth=gt,
                        scene=scene, study_xy=gt_study[["x", "y"]].to_numpy(float),
                        title=f"kfmap demo: {preset}",
                        summary={k: v for k, v in summary.items() if k != "shortlist_check"})
    print(f"preset {preset}: {len(kmap)} keyframes from {n_study} study frames "
          f"({100.0 * len(kmap) / n_study:.2f} %), {100.0 * covered.mean():.1f} % of study frames "
          f"overlap a keyframe; {len(gt)} frames localized on the map")
    print()
    print(method.evaluation.table())
    print()
    print(comparison_text(results))
    print()
    print(f"report: {page}")


def _serve(map_path: Path, port: int) -> int:
    """Serve the workbench on the demo map (the last step of the main job)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            port = 0  # taken: any free port
    print()
    # `kf serve MAP --port N` as its own parser reads it (every other flag at its default)
    parser = arguments.ArgumentParser(prog="kf")
    serve.register(parser.add_subparsers(dest="command"))
    return serve.run(parser.parse_args(["serve", str(map_path), "--port", str(port),
                                        "--address", "127.0.0.1"]))


def _empty_trajectory():
    return Trajectory(timestamps=np.zeros(0), poses=np.zeros((0, 3)))
