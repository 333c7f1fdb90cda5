"""Speed of ``kf localize --track`` against single-frame localization (issue 13, part 3).

```
.venv/bin/python bench/bench_tracking.py MAP.zarr FRAMES [--frames N] [--repeat R]
                                         [--workers W] [--json]
```

Loads the map and the first ``N`` frames (default: all) into memory once,
builds one :class:`kfcore.Localizer`, then per round runs in turn
:func:`kfcore.localize_frames` with ``W`` worker processes (default 2, the
figure the tracker must match) and :func:`kfcore.track_frames` (one process),
so both see the same background load. Reports, per contender, the median
wall time over the rounds and the median CPU time (this process plus its
worker processes), frames per second, and the share of frames localized;
``track / single`` is the ratio of the wall medians (below 1: tracking is
faster). Timestamps come from the frames' ``frames.csv`` when there is one,
else ``index / 3 fps``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402

from kfcore import Localizer, load_map, localize_frames, open_input, track_frames  # noqa: E402


def _cpu() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _timed(fn):
    wall, cpu = time.perf_counter(), _cpu()
    result = fn()
    return result, time.perf_counter() - wall, _cpu() - cpu


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("map")
    parser.add_argument("frames")
    parser.add_argument("--frames", dest="n_frames", type=int, default=None)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    kmap = load_map(args.map)
    found = open_input(args.frames)
    n = len(found.frames) if args.n_frames is None else min(args.n_frames, len(found.frames))
    items = [(i, found.frames.read(i)) for i in range(n)]
    stamps = found.timestamps()
    if stamps is None:
        stamps = lambda i: i / 3.0  # noqa: E731
    localizer = Localizer(kmap)
    figures = {"single": [], "track": []}
    shares = {}
    for _ in range(max(1, args.repeat)):
        run, wall, cpu = _timed(lambda: localize_frames(localizer, items, timestamps=stamps,
                                                        workers=args.workers))
        figures["single"].append((wall, cpu))
        shares["single"] = run.share_localized
        run, wall, cpu = _timed(lambda: track_frames(localizer, items, timestamps=stamps))
        figures["track"].append((wall, cpu))
        shares["track"] = run.share_localized
    out = {"map": args.map, "frames": n, "repeat": max(1, args.repeat), "workers": args.workers}
    for name, rounds in figures.items():
        wall = statistics.median(w for w, _ in rounds)
        cpu = statistics.median(c for _, c in rounds)
        out[name] = {"wall_s": wall, "cpu_s": cpu, "frames_per_s": n / wall,
                     "share_localized": shares[name]}
    out["track_over_single_wall"] = out["track"]["wall_s"] / out["single"]["wall_s"]
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{n} frames of {args.frames} on {args.map}, {out['repeat']} round(s), medians")
        for name in figures:
            f = out[name]
            label = f"single (--workers {args.workers})" if name == "single" else "track"
            print(f"  {label:<22} wall {f['wall_s']:7.2f} s  cpu {f['cpu_s']:7.2f} s  "
                  f"{f['frames_per_s']:6.1f} frames/s  localized {100 * f['share_localized']:.1f} %")
        print(f"  track / single wall: {out['track_over_single_wall']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
