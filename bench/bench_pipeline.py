"""Pipeline benchmark: build the paper-site map, peak memory, localization frames/s.

Usage::

    .venv/bin/python bench/bench_pipeline.py [--preset paper-site] [--workers 2]
        [--repeats 3] [--localize-frames 300] [--shortlist 8] [--max-searches 3] [--json]

The preset's study and localization runs are rendered once into a cache
folder (``$KFMAP_CACHE`` or ``~/.cache/kfmap/bench``, not timed), then:

- ``build_s``: :func:`kfcore.mapping.build.build_map` streaming the study frames
  from the PNG folder with ``--workers`` processes (keyframe extraction, loop
  closures, poses), median over ``--repeats``;
- ``peak_rss_mb``: the largest sum of the resident memory of this process and
  its worker processes during a build, sampled every 20 ms with psutil
  (``ru_maxrss_children_mb`` is the largest single child, from getrusage);
- ``localize_fps``: frames per second of :func:`kfcore.mapping.localize.localize_frames`
  over the first ``--localize-frames`` frames of the localization run, with the
  same workers, median over repeats (the keyframe features are computed before
  the clock starts), with the localizer's defaults (``--shortlist 8
  --max-searches 3``);
- ``exact_localize_fps``: the same frames with the exact comparison (shortlist
  16, no search limit, 200 vote features), alternating with the runs above;
  ``ratio_fps_vs_exact``, and how often the two pick the same keyframe
  (``same_keyframe_as_exact``) and how far their positions differ at most.

Targets of issue 4: build <= 30 s, peak memory <= 1 GB, localization >= 30
frames/s on this 2-core machine. Timings are noisy on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import resource
import statistics
import sys
import threading
import time

import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kfcore import sim  # noqa: E402
from kfcore.io.frame_source import open_frames  # noqa: E402
from kfcore.mapping import build_map  # noqa: E402
from kfcore.mapping import Localizer, localize_frames  # noqa: E402


def cache_dir() -> Path:
    return Path(os.environ.get("KFMAP_CACHE", Path.home() / ".cache" / "kfmap")) / "bench"


def rendered(preset: str, run: str, size: str) -> Path:
    out = cache_dir() / f"{preset}-{run}-{size}"
    if not (out / "frames.csv").is_file():
        r = sim.simulate(preset, run=run, size=size)
        sim.write_run(r, out, progress=True, overwrite=True)
    return out


class PeakMemory:
    """Samples the RSS of this process + its children in a thread."""

    def __init__(self, interval: float = 0.02):
        self.interval = interval
        self.peak = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        me = psutil.Process()
        while not self._stop.is_set():
            total = 0
            try:
                total = me.memory_info().rss
                for c in me.children(recursive=True):
                    try:
                        total += c.memory_info().rss
                    except psutil.Error:
                        pass
            except psutil.Error:
                pass
            self.peak = max(self.peak, total)
            self._stop.wait(self.interval)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="paper-site")
    ap.add_argument("--size", default="320x240")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3, help="localization repeats")
    ap.add_argument("--build-repeats", dest="build_repeats", type=int, default=None,
                    help="build repeats (default: --repeats)")
    ap.add_argument("--localize-frames", dest="localize_frames", type=int, default=300)
    ap.add_argument("--shortlist", type=int, default=8, help="0 = every keyframe")
    ap.add_argument("--max-searches", dest="max_searches", type=int, default=3,
                    help="0 = no limit (the exact best of the shortlist)")
    ap.add_argument("--no-exact-peer", dest="exact_peer", action="store_false",
                    help="skip the peer run of the exact comparison (shortlist 16, no limit, "
                         "200 vote features)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    study = rendered(args.preset, "study", args.size)
    other = rendered(args.preset, "localize", args.size)
    camera = sim.simulate(args.preset, run="study", size=args.size).camera

    builds, peaks, kmap = [], [], None
    for _ in range(args.build_repeats or args.repeats):
        with PeakMemory() as mem:
            t = time.perf_counter()
            kmap = build_map(open_frames(study / "frames"), camera, workers=args.workers)
            builds.append(time.perf_counter() - t)
        peaks.append(mem.peak)
    child_maxrss_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss

    loc = Localizer(kmap, shortlist=args.shortlist or None, max_searches=args.max_searches or None)
    exact = Localizer(kmap, shortlist=16, max_searches=None, vote_features=200)
    frames = []
    for i, img in open_frames(other / "frames"):
        if i >= args.localize_frames:
            break
        frames.append((i, img))
    fps, fps_exact = [], []
    for _ in range(args.repeats):         # the two configurations alternate: same noise
        t = time.perf_counter()
        run = localize_frames(loc, frames, workers=args.workers)
        fps.append(len(frames) / (time.perf_counter() - t))
        if args.exact_peer:
            t = time.perf_counter()
            run_exact = localize_frames(exact, frames, workers=args.workers)
            fps_exact.append(len(frames) / (time.perf_counter() - t))
    out = {
        "preset": args.preset, "size": args.size, "workers": args.workers,
        "repeats": args.repeats, "build_repeats": args.build_repeats or args.repeats,
        "study_frames": int(kmap.provenance.get("frames_read", 0)),
        "keyframes": len(kmap), "build_s": statistics.median(builds),
        "build_s_all": builds, "peak_rss_mb": max(peaks) / 2 ** 20,
        "ru_maxrss_children_mb": child_maxrss_kb / 1024.0,
        "localize_frames": len(frames), "shortlist": loc.shortlist,
        "max_searches": loc.max_searches, "vote_features": loc.vote_features,
        "localize_fps": statistics.median(fps), "localize_fps_all": fps,
        "localized_share": float(run.localized.mean()),
        "mean_full_matches_per_frame": float(run.n_full_matches.mean()),
        "mean_subblock_searches_per_frame": float(run.n_searches.mean()),
        "mean_keyframes_compared_per_frame": float(run.n_compared.mean()),
        "cpu_count": os.cpu_count(),
    }
    if args.exact_peer:
        same = run.keyframe == run_exact.keyframe
        both = run.localized & run_exact.localized
        out.update({
            "exact_localize_fps": statistics.median(fps_exact),
            "exact_localize_fps_all": fps_exact,
            "ratio_fps_vs_exact": statistics.median(fps) / statistics.median(fps_exact),
            "same_keyframe_as_exact": float(same.mean()),
            "position_difference_to_exact_max_m": float(np.nanmax(np.hypot(
                *(run.poses[both, :2] - run_exact.poses[both, :2]).T))) if both.any() else None,
        })
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{args.preset} {args.size}: build {out['build_s']:.1f} s (median of "
              f"{out['build_repeats']}; target <= 30 s), {out['keyframes']} keyframes from "
              f"{out['study_frames']} frames")
        print(f"peak memory {out['peak_rss_mb']:.0f} MB (this process + workers; target <= 1024)"
              f", largest worker {out['ru_maxrss_children_mb']:.0f} MB")
        print(f"localization {out['localize_fps']:.1f} frames/s (median; target >= 30) with "
              f"{args.workers} workers, shortlist {loc.shortlist}, "
              f"{out['mean_subblock_searches_per_frame']:.1f} subblock searches per frame "
              f"({out['mean_full_matches_per_frame']:.1f} to the end)")
        if args.exact_peer:
            print(f"exact comparison (shortlist 16, no search limit): "
                  f"{out['exact_localize_fps']:.1f} frames/s in the same run; ratio "
                  f"{out['ratio_fps_vs_exact']:.2f}; same keyframe on "
                  f"{100 * out['same_keyframe_as_exact']:.1f} % of frames, positions differ by "
                  f"at most {out['position_difference_to_exact_max_m']:.4f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
