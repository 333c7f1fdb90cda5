"""Undistortion + tilt rectification per frame: milliseconds per 320x240 frame, one core.

    .venv/bin/python bench/bench_rectify.py [--repeat 500] [--size 320x240] [--json]

The frames are real simulator frames of ``paper-site-tilted`` (tilt 4 deg, k1 -0.2, k2 0.03);
the :class:`kfcore.matching.rectify.Rectifier` maps are built before timing (their build time is
reported apart). Three cameras in turn within each round (distortion only, tilt only, both), so
they see the same background load; OpenCV is limited to one thread. Wall-clock and process CPU
medians are reported: on a shared machine the CPU figure is the one-core cost. For comparison,
the two-step way (``cv2.undistort`` then ``cv2.warpPerspective``) on the same frames.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time

import cv2
import numpy as np


def measure(repeat: int, size) -> dict:
    from kfcore.matching.rectify import Rectifier, level_homography
    from kfcore.sim import simulate

    run = simulate("paper-site-tilted", "study", size=size)
    both = run.camera
    cameras = {"distortion": dataclasses.replace(both, tilt_deg=0.0, tilt_azimuth_deg=0.0),
               "tilt": dataclasses.replace(both, k1=0.0, k2=0.0), "both": both}
    frames = [run.render(int(i)) for i in np.linspace(0, len(run) - 1, 8)]
    build_ms, rect = {}, {}
    for name, cam in cameras.items():
        t = time.perf_counter()
        rect[name] = Rectifier(cam)
        build_ms[name] = (time.perf_counter() - t) * 1e3
    K, dist = both.intrinsic_matrix, both.distortion_coefficients
    h_inv = np.linalg.inv(level_homography(both))

    def two_step(img):
        return cv2.warpPerspective(cv2.undistort(img, K, dist), h_inv, (both.width, both.height))

    runs = {name: r.apply for name, r in rect.items()}
    runs["two-step (undistort + warpPerspective)"] = two_step
    wall = {k: [] for k in runs}
    cpu = {k: [] for k in runs}
    for i in range(repeat):
        img = frames[i % len(frames)]
        for name, fn in runs.items():
            t, c = time.perf_counter(), time.process_time()
            fn(img)
            cpu[name].append(time.process_time() - c)
            wall[name].append(time.perf_counter() - t)
    return {"size": f"{size[0]}x{size[1]}", "repeat": repeat,
            "build_ms": build_ms,
            "valid_share": {k: r.valid_share for k, r in rect.items()},
            "median_ms": {k: statistics.median(v) * 1e3 for k, v in wall.items()},
            "median_cpu_ms": {k: statistics.median(v) * 1e3 for k, v in cpu.items()}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=500)
    parser.add_argument("--size", default="320x240")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    cv2.setNumThreads(1)
    out = measure(args.repeat, size)
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"rectification of {out['size']} frames, median of {out['repeat']} runs, one thread")
    for name in out["median_ms"]:
        extra = f", maps built in {out['build_ms'][name]:.1f} ms" if name in out["build_ms"] else ""
        print(f"  {name:40s} {out['median_ms'][name]:.3f} ms wall, "
              f"{out['median_cpu_ms'][name]:.3f} ms CPU{extra}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
