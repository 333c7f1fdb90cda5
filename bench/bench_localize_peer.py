"""Localization frames/s of this checkout against a peer checkout, in the same run.

```
.venv/bin/python bench/bench_localize_peer.py --peer /path/to/other/checkout \\
    --site paper=MAP.zarr,FRAMES_DIR [--site big=...] [--frames 300] [--rounds 3] [--workers 2]
```

``--peer`` is another checkout of this project (e.g. the previous release:
``git worktree add /tmp/peer <commit>``). Each round runs, for every site, one
child process per contender in turn (this checkout, then the peer, with the
peer's folder first on ``PYTHONPATH``), so both see the same background
load. A child loads the map and the first ``--frames`` frames into memory,
localizes them once untimed (warm-up: the forked workers' start), then times
:func:`kfcore.localize_frames` with ``--workers`` processes. Printed per site
and contender: the median frames/s over the rounds, the share localized,
and ``this / peer``. A site's frames/s over the first site's frames/s is the
"bigger map" ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, os, sys, time
os.environ.setdefault("OMP_NUM_THREADS", "1")
import numpy as np, cv2
cv2.setNumThreads(1)
import kfcore
from kfcore.io import open_frames
map_path, frames_path, n, workers = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
kmap = kfcore.load_map(map_path)
frames = [img for _, img in open_frames(frames_path)][:n]
loc = kfcore.Localizer(kmap)
kfcore.localize_frames(loc, frames[:4 * workers], workers=workers)
t = time.perf_counter()
run = kfcore.localize_frames(loc, frames, workers=workers)
dt = time.perf_counter() - t
print(json.dumps({"fps": len(frames) / dt, "localized": float(np.mean(run.localized)),
                  "kfcore": kfcore.__file__}))
"""


def _child(checkout: Path | None, site, n, workers) -> dict:
    env = dict(os.environ)
    if checkout is not None:
        env["PYTHONPATH"] = str(checkout) + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", CHILD, site[0], site[1], str(n), str(workers)],
                         env=env, capture_output=True, text=True, check=True,
                         cwd=str(checkout or HERE))
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--peer", required=True, type=Path)
    parser.add_argument("--site", action="append", required=True,
                        help="NAME=MAP.zarr,FRAMES_DIR (repeatable)")
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    sites = {}
    for item in args.site:
        name, _, paths = item.partition("=")
        map_path, _, frames = paths.partition(",")
        sites[name] = (map_path, frames)
    runs = {(s, c): [] for s in sites for c in ("this", "peer")}
    for r in range(args.rounds):
        for s, site in sites.items():
            for c, checkout in (("this", None), ("peer", args.peer.resolve())):
                got = _child(checkout, site, args.frames, args.workers)
                runs[(s, c)].append(got)
                print(f"round {r + 1} {s:8s} {c:5s} {got['fps']:6.1f} frames/s "
                      f"localized {got['localized']:.3f} ({got['kfcore']})", file=sys.stderr)
    summary = {}
    first = next(iter(sites))
    for s in sites:
        row = {}
        for c in ("this", "peer"):
            row[c] = statistics.median(g["fps"] for g in runs[(s, c)])
            row[c + "_localized"] = runs[(s, c)][-1]["localized"]
        row["this/peer"] = row["this"] / row["peer"]
        row["this vs first site"] = row["this"] / statistics.median(
            g["fps"] for g in runs[(first, "this")])
        summary[s] = row
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        for s, row in summary.items():
            print(f"{s:8s} this {row['this']:6.1f} frames/s  peer {row['peer']:6.1f}  "
                  f"this/peer {row['this/peer']:.2f}  localized {row['this_localized']:.3f} / "
                  f"{row['peer_localized']:.3f}  vs {first} {row['this vs first site']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
