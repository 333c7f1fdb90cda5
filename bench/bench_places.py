"""Room recognition rate (issue #13, part 4) next to seed 002's 41.5 / 61.7 / 74.9 %.

Usage::

    .venv/bin/python bench/bench_places.py [--site NAME=MAP.zarr,STUDY_DIR,LOCALIZE_DIR ...]
        [--workers 2] [--every 1] [--cache DIR] [--json]

Each ``--site`` is a map, the simulator's study run it was built from (its
``frames.csv`` gives the true region of every keyframe) and a localize run of
the same building (its ``frames.csv`` gives the true region of every frame).
Default: the prepared runs of paper-site and kidnap-site (/tmp/demo/...),
twin-rooms (/tmp/meas/twin) and big-floor (/tmp/helperC/big), those present.

Per site the localize run is localized frame by frame, single-frame mode (the
default :class:`LocalizerParams`: no state from earlier frames), with
``--workers`` processes (``--every N``: every N-th frame only; ``--cache``
keeps the runs in ``DIR/<site>.npz`` for the next call). Then the room
recognition of :func:`kfcore.evaluation.places.room_recognition` for four
place graphs of the map:

- ``structure``: :func:`places_from_structure` with the default
  :class:`PlaceParams` (no labels at all);
- ``1 label/region``: :func:`places_from_labels` (spread within the places
  found from the structure, then along the graph) with one label per true
  region, on the keyframe nearest the mean true position of that region's
  keyframes (what a person labelling one keyframe well inside each room in
  the workbench gives); ``1 label, graph``: the same labels spread along the
  graph only (``spread="graph"``);
- ``every keyframe``: every keyframe labelled with its true region (the bound
  of any place graph: ``keyframe_rate``, less the frames not localized).

Columns: ``pl/reg`` = places of the graph / true regions the localize run
visits, ``rate`` = per-region recognition rate averaged over the regions
(seed 002's "average recognition rate"), ``frames`` = over all counted
frames, ``given`` = over the frames that reported a place, ``bound`` = the
best keyframe itself lies in the true region, ``chance`` = always the
largest region, ``share ok/bad`` = mean vote share of the reported place on
right and wrong answers, ``>=0.9 cov/rate`` = the share of frames whose vote
share is at least 0.9 and the recognition rate among them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time

import numpy as np
import pandas as pd

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from kfcore.evaluation.places import (keyframe_regions_from_frames,  # noqa: E402
                                      room_recognition)
from kfcore.io import load_map, open_input  # noqa: E402
from kfcore.mapping import Localizer, localize_frames  # noqa: E402
from kfcore.mapping.places import places_from_labels, places_from_structure  # noqa: E402

SEED_002 = {"appearance only [7]": 0.4152, "+ constraints, RGB histogram": 0.6173,
            "+ constraints, BRISK": 0.7494}
DEFAULT_SITES = {
    "paper-site": ("/tmp/demo/paper/map.zarr", "/tmp/demo/paper/study", "/tmp/demo/paper/localize"),
    "kidnap-site": ("/tmp/demo/kidnap/map.zarr", "/tmp/demo/kidnap/study",
                    "/tmp/demo/kidnap/localize"),
    "twin-rooms": ("/tmp/meas/twin/map.zarr", "/tmp/meas/twin/study", "/tmp/meas/twin/loc"),
    "big-floor": ("/tmp/helperC/big/map.zarr", "/tmp/helperC/big/study", "/tmp/helperC/big/loc"),
}


def _localize(name, kmap, loc_dir, workers, every, cache):
    path = None if cache is None else Path(cache) / f"{name}.npz"
    if path is not None and path.is_file():
        z = np.load(path, allow_pickle=False)
        if z["similarities"].shape[1] == len(kmap) and int(z["every"]) == every:
            return {k: z[k] for k in ("frame_index", "keyframe", "similarities", "status")}, 0.0
    source = open_input(loc_dir).frames
    frames = [(i, img) for i, img in source if i % every == 0]
    t = time.perf_counter()
    run = localize_frames(Localizer(kmap), frames, workers=workers)
    seconds = time.perf_counter() - t
    out = {"frame_index": run.frame_index, "keyframe": run.keyframe,
           "similarities": run.similarities, "status": np.asarray(run.status).astype(str)}
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, every=every, **out)
    return out, seconds


def one_label_per_region(regions: np.ndarray, xy: np.ndarray) -> dict:
    """One label per true region, on the region's keyframe nearest the mean true position of
    its keyframes (a person labels a keyframe taken well inside the room)."""
    labels = {}
    for r in sorted(set(regions) - {""}):
        members = np.flatnonzero(regions == r)
        centre = xy[members].mean(axis=0)
        labels[int(members[np.argmin(np.hypot(*(xy[members] - centre).T))])] = str(r)
    return labels


def measure_site(name, map_path, study_dir, loc_dir, *, workers, every, cache) -> dict:
    kmap = load_map(map_path)
    study = pd.read_csv(Path(study_dir) / "frames.csv")
    kf_regions = keyframe_regions_from_frames(kmap.frame_indices, study)
    kf_xy = study.set_index("index").loc[kmap.frame_indices, ["x", "y"]].to_numpy(float)
    run, seconds = _localize(name, kmap, loc_dir, workers, every, cache)
    truth = pd.read_csv(Path(loc_dir) / "frames.csv").set_index("index")
    true_region = truth.loc[run["frame_index"], "region"].astype(str).to_numpy()
    kidnapped = truth.loc[run["frame_index"], "kidnapped"].to_numpy() \
        if "kidnapped" in truth.columns else None
    labels = one_label_per_region(kf_regions, kf_xy)
    graphs = {
        "structure": places_from_structure(kmap),
        "1 label/region": places_from_labels(kmap, labels),
        "1 label, graph": places_from_labels(kmap, labels, spread="graph"),
        "every keyframe": places_from_labels(kmap, {i: str(r) for i, r in enumerate(kf_regions)}),
    }
    out = {"site": name, "keyframes": len(kmap), "frames": int(run["keyframe"].size),
           "localize_s": round(seconds, 1),
           "status": {s: int((run["status"] == s).sum()) for s in np.unique(run["status"])},
           "graphs": {}}
    for variant, graph in graphs.items():
        rec = room_recognition(graph, kf_regions, run["keyframe"], true_region,
                               similarities=run["similarities"], status=run["status"],
                               kidnapped=kidnapped)
        out["graphs"][variant] = rec.as_dict()
    return out


def _pct(x) -> str:
    return "   -" if x is None else f"{100 * x:5.1f}"


def table(results: list[dict]) -> str:
    lines = [f"{'site':<12}{'places':<16}{'pl/reg':>7}{'rate':>7}{'frames':>7}{'given':>7}"
             f"{'bound':>7}{'chance':>7}{'share ok/bad':>14}{'n':>6}{'>=0.9 cov/rate':>16}"]
    for res in results:
        for variant, r in res["graphs"].items():
            share = f"{_pct(r['mean_share_correct'])}/{_pct(r['mean_share_wrong']).strip()}"
            lines.append(f"{res['site']:<12}{variant:<16}{r['n_places']:>3}/{r['n_regions']:<3}"
                         f"{_pct(r['rate']):>7}{_pct(r['frame_rate']):>7}"
                         f"{_pct(r['rate_given_place']):>7}{_pct(r['keyframe_rate']):>7}"
                         f"{_pct(r['chance']):>7}{share:>14}{r['n_frames']:>6}"
                         f"{_pct(r['share_0.9']['coverage'])}/{_pct(r['share_0.9']['rate']).strip():>5}")
    lines.append("seed 002 (20 scenes, 379 request images): "
                 + ", ".join(f"{k} {100 * v:.1f} %" for k, v in SEED_002.items()))
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--site", action="append", default=[],
                    help="NAME=MAP.zarr,STUDY_DIR,LOCALIZE_DIR (repeatable)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--every", type=int, default=1, help="localize every N-th frame")
    ap.add_argument("--cache", default=None, help="folder to keep the localize runs in")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    sites = {}
    for spec in args.site:
        name, _, paths = spec.partition("=")
        parts = paths.split(",")
        if not name or len(parts) != 3:
            ap.error(f"--site must be NAME=MAP.zarr,STUDY_DIR,LOCALIZE_DIR, got {spec!r}")
        sites[name] = tuple(parts)
    if not sites:
        sites = {k: v for k, v in DEFAULT_SITES.items() if Path(v[0]).exists()}
    results = [measure_site(name, *paths, workers=args.workers, every=args.every, cache=args.cache)
               for name, paths in sites.items()]
    if args.json:
        print(json.dumps({"results": results, "seed_002": SEED_002}, indent=2))
    else:
        print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
