"""Merge benchmark (issue #11): three robots' maps of one building in one map, and other buildings.

Usage::

    .venv/bin/python bench/bench_merge.py [--work /tmp/bench_merge] [--repeats 3]
        [--other twin-rooms=MAP.zarr] [--other paper-site] [--no-localize] [--json]

In ``--work`` (made once, reused): the ``three-robots`` preset's runs robot1,
robot2, robot3 and localize rendered with ``kf simulate``; robot1's map built
with ``kf build`` (anchored at its true first pose, the default for a
simulator folder), robot2's and robot3's with ``--origin 0,0,0`` (frames of
their own, which the merge must find). Then:

- ``merge_s``: :func:`kfcore.mapping.merge_maps` of the three maps, loaded
  beforehand, median of ``--repeats`` runs (one process), and ``merge_cpu_s``
  its CPU time (what a machine shared with other work cannot slow down);
- ``keyframes``: the merged map's keyframe position errors against the ground
  truth of each keyframe's run (max and RMSE, per session and overall);
- ``localization``: ``kf localize`` of the separate localize run on the merged
  map, then ``kf eval``: share localized and RMSE;
- ``other``: for every other building (``--other NAME`` is a preset whose
  study run is simulated and built at ``--origin 0,0,0``, or ``NAME=MAP.zarr``
  an existing map), the merges ``[r1, r2, r3, other]``, ``[other, r1, r2, r3]``
  and ``[r1, other]``: how many times the other building was placed with
  (false merge) or on (false merge) the three-robot maps. Default:
  ``twin-rooms`` and ``tiny``; ``--other none``: none.

Targets: keyframes within 0.10 m of the truth; localization >= 95 % with
RMSE <= 0.10 m; another building left out (0 false merges); merge <= 10 s.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import statistics
import sys
import time

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kfcore.cli import main as kf  # noqa: E402
from kfcore.evaluation import evaluate_files  # noqa: E402
from kfcore.io import load_map  # noqa: E402
from kfcore.mapping.merge import LEFT_OUT, merge_maps  # noqa: E402

ROBOTS = ("robot1", "robot2", "robot3")


def _run(argv):
    code = kf(argv)
    if code != 0:
        raise SystemExit(f"kf {' '.join(argv)} failed with status {code}")


def prepare(work: Path) -> dict:
    """The runs and the three maps in ``work`` (made when missing)."""
    work.mkdir(parents=True, exist_ok=True)
    for run in ROBOTS + ("localize",):
        if not (work / run / "frames.csv").is_file():
            _run(["simulate", "three-robots", "--run", run, "--out", str(work / run),
                  "--overwrite", "--quiet"])
    maps = {}
    for n, run in enumerate(ROBOTS, start=1):
        path = work / f"r{n}.zarr"
        if not path.exists():
            _run(["build", str(work / run), "--out", str(path), "--no-progress"]
                 + ([] if n == 1 else ["--origin", "0,0,0"]))
        maps[run] = path
    return maps


def other_map(work: Path, spec: str) -> tuple[str, Path]:
    """``NAME=MAP.zarr`` as given, or a preset's study map built in ``work``."""
    if "=" in spec:
        name, path = spec.split("=", 1)
        return name, Path(path)
    path = work / f"other-{spec}.zarr"
    if not path.exists():
        _run(["simulate", spec, "--out", str(work / f"other-{spec}"), "--overwrite", "--quiet"])
        _run(["build", str(work / f"other-{spec}"), "--out", str(path), "--origin", "0,0,0",
              "--no-progress"])
    return spec, path


def keyframe_errors(kmap, work: Path, placements) -> dict:
    """Max and RMSE of the keyframe positions against each session's run's ground truth."""
    out, every = {}, []
    for placement, run in zip(placements, ROBOTS):
        truth = pd.read_csv(work / run / "frames.csv")[["x", "y"]].to_numpy(float)
        mine = kmap.session_of_keyframe == placement.sessions[0]
        if not mine.any():
            out[run] = None
            continue
        err = np.hypot(*(kmap.poses[mine, :2] - truth[kmap.frame_indices[mine]]).T)
        every.append(err)
        out[run] = {"keyframes": int(mine.sum()), "max_m": float(err.max()),
                    "rmse_m": float(np.sqrt(np.mean(err ** 2)))}
    err = np.concatenate(every)
    out["all"] = {"keyframes": int(err.size), "max_m": float(err.max()),
                  "rmse_m": float(np.sqrt(np.mean(err ** 2)))}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, default=Path("/tmp/bench_merge"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--other", action="append", default=None,
                    help="another building: a preset name or NAME=MAP.zarr (repeatable)")
    ap.add_argument("--no-localize", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    paths = prepare(args.work)
    maps = [load_map(paths[run]) for run in ROBOTS]
    sources = [str(paths[run]) for run in ROBOTS]
    times, cpu, result = [], [], None
    for _ in range(args.repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        result = merge_maps(maps, sources=sources)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    report = {"merge_s": statistics.median(times), "merge_runs_s": times,
              "merge_cpu_s": statistics.median(cpu),
              "placements": [p.as_dict() for p in result.placements],
              "keyframes": keyframe_errors(result.kmap, args.work, result.placements)}
    if not args.no_localize:
        from kfcore.io import save_map

        merged = save_map(result.kmap, args.work / "merged.zarr", overwrite=True)
        traj = args.work / "localize.tum"
        _run(["localize", str(merged), str(args.work / "localize"), "--out", str(traj),
              "--no-progress"])
        ev = evaluate_files(traj, args.work / "localize" / "groundtruth.tum",
                            frames_path=args.work / "localize" / "frames.csv")
        report["localization"] = {"frames": ev.overall.n_frames,
                                  "localized": ev.overall.n_localized,
                                  "share": ev.overall.n_localized / ev.overall.n_frames,
                                  "rmse_m": ev.overall.rmse, "max_m": ev.overall.max}
    report["other"] = []
    for spec in [o for o in (args.other or ["twin-rooms", "tiny"]) if o != "none"]:
        name, path = other_map(args.work, spec)
        other = load_map(path)
        for order in ("robots first", "other first", "one robot + other"):
            if order == "robots first":
                group, names = maps + [other], sources + [name]
            elif order == "other first":
                group, names = [other] + maps, [name] + sources
            else:
                group, names = [maps[0], other], [sources[0], name]
            res = merge_maps(group, sources=names)
            k = names.index(name)
            if k == 0:      # the other building is the reference: any robot placed is a false merge
                false = sum(1 for p in res.placements[1:] if p.status != LEFT_OUT)
            else:
                false = int(res.placements[k].status != LEFT_OUT)
            report["other"].append({"other": name, "order": order, "false_merges": false,
                                    "lines": res.lines()})
    report["false_merges"] = sum(o["false_merges"] for o in report["other"])
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"merge of three maps: median {report['merge_s']:.2f} s over {args.repeats} runs "
          f"({', '.join(f'{t:.2f}' for t in times)}), CPU time {report['merge_cpu_s']:.2f} s")
    for p in result.placements:
        print(f"  {p.source}: {p.status} {p.reason}")
    for run, e in report["keyframes"].items():
        if e:
            print(f"  keyframes {run:7s}: {e['keyframes']:3d}, max {e['max_m']:.3f} m, "
                  f"RMSE {e['rmse_m']:.3f} m")
    if "localization" in report:
        loc = report["localization"]
        print(f"localization on the merged map: {loc['localized']} of {loc['frames']} "
              f"({100 * loc['share']:.1f} %), RMSE {loc['rmse_m']:.3f} m, max {loc['max_m']:.3f} m")
    for o in report["other"]:
        print(f"other building {o['other']} ({o['order']}): {o['false_merges']} false merge(s)")
        for line in o["lines"]:
            print(f"    {line}")
    print(f"false merges in all: {report['false_merges']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
