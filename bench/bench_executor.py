"""Executor benchmark: localization on a Dask cluster of 1 vs 2 workers; the old fork pools vs the layer.

Usage::

    .venv/bin/python bench/bench_executor.py [--preset paper-site] [--frames 2000]
        [--repeats 3] [--old-tree DIR] [--json]

The preset's study and localization runs are rendered once into a cache
folder (``$KFMAP_CACHE`` or ``~/.cache/kfmap/bench``, not timed) and the map
is built once (not timed here). Then, in the same run:

- ``dask_1_s`` / ``dask_2_s``: :func:`kfcore.mapping.localize_frames` of
  ``--frames`` frames (the localization run's frames over and over, as
  symlinks in one image folder: the workers read them from the files) on a
  ``dask.distributed.LocalCluster`` on 127.0.0.1 of 1 and of 2 worker
  processes (one thread each; the clusters are started before the clock),
  alternating, medians over ``--repeats``; ``dask_speedup`` = their ratio
  (target of issue #11: >= 1.8);
- ``cluster_start_s`` / ``fork_start_s``: starting a 2-worker LocalCluster and
  client vs forking a 2-process pool (why local runs keep forking);
- with ``--old-tree DIR`` (the tree before the layer, e.g.
  ``git archive <commit> kfcore | tar -x -C DIR``): ``build_s`` and
  ``localize_s`` of ``--workers`` local processes, old tree vs this tree, each
  in a fresh interpreter (``kf``'s own path: frames from the PNG folder),
  alternating, medians over ``--repeats``; ``*_ratio_new_vs_old`` > 1 means
  the layer is slower.

Timings are noisy on a shared 2-core machine; the ratios compare peers of the
same run.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from kfcore import sim  # noqa: E402
from kfcore.io import load_map, open_frames, save_map  # noqa: E402
from kfcore.mapping import Localizer, build_map, localize_frames, make_executor  # noqa: E402

sys.path.insert(0, str(REPO / "bench"))
from bench_pipeline import rendered  # noqa: E402  (the cached preset renders)


def repeated_frames(src: Path, n: int, folder: Path) -> Path:
    """An image folder of ``n`` symlinks cycling over the frames of ``src``."""
    originals = sorted(src.glob("*.png"))
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        (folder / f"{i:06d}.png").symlink_to(originals[i % len(originals)])
    return folder


# one timed step in a fresh interpreter on a given tree: prints the seconds
_STEP = r"""
import sys, time
sys.path.insert(0, sys.argv[1])
from kfcore.io import load_map, open_frames
from kfcore.mapping import Localizer, build_map, localize_frames
what, frames, workers = sys.argv[2], sys.argv[3], int(sys.argv[4])
if what in ("build", "save"):
    from kfcore.io import open_input, save_map
    found = open_input(sys.argv[5])
    t = time.perf_counter()
    kmap = build_map(open_frames(frames), found.camera, workers=workers)
    if what == "save":        # the map of this tree (schema versions may differ between trees)
        save_map(kmap, sys.argv[6], overwrite=True, progress=False)
else:
    loc = Localizer(load_map(sys.argv[5]))
    t = time.perf_counter()
    localize_frames(loc, open_frames(frames), workers=workers)
print(time.perf_counter() - t)
"""


def timed_step(tree: Path, what: str, frames: Path, workers: int, *extra: str) -> float:
    done = subprocess.run([sys.executable, "-c", _STEP, str(tree), what, str(frames),
                           str(workers), *extra], capture_output=True, text=True, cwd=tree)
    if done.returncode:
        raise RuntimeError(f"{what} on {tree} failed: {done.stderr.strip()[-2000:]}")
    return float(done.stdout.strip().splitlines()[-1])


def _noop(_):
    return 0


def _dask_part(args, out: dict, localizer, many: Path) -> None:
    """Start-up times, then localization on a 1-worker and a 2-worker LocalCluster, in turn."""
    import distributed  # lazy: only this part needs it

    # -- start-up: fork pool vs LocalCluster + client
    t = time.perf_counter()
    with mp.get_context("fork").Pool(2) as pool:
        pool.map(_noop, range(2))
    out["fork_start_s"] = round(time.perf_counter() - t, 3)
    t = time.perf_counter()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                                  processes=True, dashboard_address=":0") as cl, \
            make_executor(scheduler=cl.scheduler_address) as ex:
        list(ex.map(lambda s, i: i, range(2)))
        out["cluster_start_s"] = round(time.perf_counter() - t, 3)

    # -- dask: 1 worker vs 2 workers, alternating
    clusters = {n: distributed.LocalCluster(n_workers=n, threads_per_worker=1,
                                            host="127.0.0.1", processes=True,
                                            dashboard_address=":0") for n in (1, 2)}
    times: dict = {1: [], 2: []}
    reference = None
    executors: dict = {}
    try:
        executors = {n: make_executor(scheduler=cl.scheduler_address)
                     for n, cl in clusters.items()}
        for _ in range(args.repeats):
            for n in (1, 2):
                source = open_frames(many)
                t = time.perf_counter()
                run = localize_frames(localizer, source, workers=executors[n])
                times[n].append(time.perf_counter() - t)
                if reference is None:
                    reference = run.poses.tobytes()
                assert run.poses.tobytes() == reference, "the clusters disagree"
                print(f"dask {n} worker(s): {times[n][-1]:.1f} s", file=sys.stderr)
    finally:
        for ex in executors.values():
            ex.close()
        for cl in clusters.values():
            cl.close()
    out["dask_1_s"] = round(statistics.median(times[1]), 2)
    out["dask_2_s"] = round(statistics.median(times[2]), 2)
    out["dask_speedup"] = round(out["dask_1_s"] / out["dask_2_s"], 3)
    out["dask_2_fps"] = round(args.frames / out["dask_2_s"], 1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper-site")
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--frames", type=int, default=2000, help="frames localized on the cluster")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2, help="local processes (old vs new)")
    ap.add_argument("--old-tree", dest="old_tree", type=Path, default=None,
                    help="a copy of the tree before the executor layer (kfcore/ inside)")
    ap.add_argument("--localize-frames", dest="localize_frames", type=int, default=300,
                    help="frames of the old-vs-new localization")
    ap.add_argument("--no-dask", dest="dask", action="store_false",
                    help="skip the Dask part (only the old-vs-new comparison, with --old-tree)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    study = rendered(args.preset, "study", args.size)
    other = rendered(args.preset, "localize", args.size)
    camera = sim.simulate(args.preset, run="study", size=args.size).camera
    out: dict = {"preset": args.preset, "frames": args.frames, "repeats": args.repeats}
    with tempfile.TemporaryDirectory(prefix="bench-executor-") as tmp:
        tmp = Path(tmp)
        map_path = tmp / "map.zarr"
        save_map(build_map(open_frames(study / "frames"), camera, workers=args.workers),
                 map_path, progress=False)
        localizer = Localizer(load_map(map_path))
        if args.dask:
            many = repeated_frames(other / "frames", args.frames, tmp / "many")
            _dask_part(args, out, localizer, many)

        # -- old fork pools vs the layer (local processes), fresh interpreters, alternating
        if args.old_tree is not None:
            few = repeated_frames(other / "frames", args.localize_frames, tmp / "few")
            maps = {"old": tmp / "old.zarr", "new": map_path}
            timed_step(args.old_tree, "save", study / "frames", args.workers, str(study),
                       str(maps["old"]))
            for what, frames in (("build", study / "frames"), ("localize", few)):
                runs: dict = {"old": [], "new": []}
                for _ in range(args.repeats):
                    for tag, tree in (("old", args.old_tree), ("new", REPO)):
                        extra = str(study) if what == "build" else str(maps[tag])
                        runs[tag].append(timed_step(tree, what, frames, args.workers, extra))
                        print(f"{what} {tag}: {runs[tag][-1]:.2f} s", file=sys.stderr)
                old, new = statistics.median(runs["old"]), statistics.median(runs["new"])
                out[f"{what}_old_s"], out[f"{what}_new_s"] = round(old, 2), round(new, 2)
                out[f"{what}_ratio_new_vs_old"] = round(new / old, 3)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for k, v in out.items():
            print(f"{k:>28}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
