"""Rendering speed of kfcore.sim: median frames/s at 320x240 and 640x480, one core.

    .venv/bin/python bench/bench_sim.py [--preset paper-site] [--run study] [--frames 200] [--json]

Frames are spread evenly over the whole run (rooms, corridors, doorways), the
texture atlas is built before timing, OpenCV is limited to one thread. Two
figures per size: clean frames, and frames with the run's nuisances (noise,
exposure drift, motion blur as the scene file sets them). Wall-clock and
process CPU time are both reported: on a shared machine the CPU-time figure is
the one-core speed, the wall-clock one what you got.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import cv2


def measure(preset: str, run_name: str, size, n_frames: int, nuisances) -> dict:
    from kfcore import sim

    run = sim.simulate(preset, run_name, size=size, nuisances=nuisances)
    t0 = time.perf_counter()
    run.render(0)  # builds the atlas
    setup = time.perf_counter() - t0
    n = len(run)
    idx = [int(i * (n - 1) / max(1, n_frames - 1)) for i in range(n_frames)]
    times, cpu = [], []
    for i in idx:
        t, c = time.perf_counter(), time.process_time()
        run.render(i)
        cpu.append(time.process_time() - c)
        times.append(time.perf_counter() - t)
    med = statistics.median(times)
    med_cpu = statistics.median(cpu)
    return {"size": f"{size[0]}x{size[1]}", "frames": len(idx), "median_ms": med * 1e3,
            "median_fps": 1.0 / med, "p90_ms": sorted(times)[int(0.9 * len(times))] * 1e3,
            "median_cpu_ms": med_cpu * 1e3, "median_cpu_fps": 1.0 / max(med_cpu, 1e-9),
            "atlas_build_s": setup}


def main(argv=None) -> int:
    """Print (or ``--json``) the median rendering speed at 320x240 and 640x480."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", default="paper-site")
    p.add_argument("--run", default="study")
    p.add_argument("--frames", type=int, default=200)
    p.add_argument("--json", action="store_true", help="print one JSON document")
    args = p.parse_args(argv)
    cv2.setNumThreads(1)
    from kfcore.sim import Nuisances

    results = []
    for size in ((320, 240), (640, 480)):
        for label, nz in (("clean", Nuisances()), ("nuisances", None)):
            r = measure(args.preset, args.run, size, args.frames, nz)
            r["mode"] = label
            results.append(r)
            if not args.json:
                print(f"{args.preset}/{args.run} {r['size']:>8s} {label:9s}: median "
                      f"{r['median_fps']:6.1f} frames/s wall ({r['median_ms']:.2f} ms, p90 "
                      f"{r['p90_ms']:.2f} ms), {r['median_cpu_fps']:6.1f} frames/s of CPU time; "
                      f"atlas {r['atlas_build_s']:.2f} s", flush=True)
    # the quick-start promise: the whole tiny run (scene, plan, atlas, every frame) in < 2 s
    from kfcore import sim

    t, c = time.perf_counter(), time.process_time()
    tiny = sim.simulate("tiny")
    for frame in tiny.frames():
        pass
    tiny_s, tiny_cpu = time.perf_counter() - t, time.process_time() - c
    if not args.json:
        print(f"tiny/study: {len(tiny)} frames simulated and rendered in {tiny_s:.2f} s wall "
              f"({tiny_cpu:.2f} s CPU)")
    if args.json:
        print(json.dumps({"preset": args.preset, "run": args.run, "results": results,
                          "tiny_run": {"frames": len(tiny), "seconds": tiny_s,
                                       "cpu_seconds": tiny_cpu}}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
