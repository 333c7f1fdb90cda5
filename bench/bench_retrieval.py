"""Retrieval benchmark: the shortlist votes' index (``LocalizerParams.retrieval``) on two maps.

Usage::

    .venv/bin/python bench/bench_retrieval.py [--site paper=MAP.zarr,FRAMES_DIR]
        [--site big=MAP.zarr,FRAMES_DIR] [--methods brute,flat,ivf,hnsw] [--workers 2]
        [--repeats 3] [--localize-frames 300] [--recall-every 6] [--json]

Each ``--site NAME=MAP,FRAMES`` is a map and a folder of localization frames
of the same building (default: paper-site's demo map and localize run under
/tmp/demo/paper, and big-floor's, 4.4x as many keyframes, under /tmp/helperA;
make them with ``kf demo`` / ``kf simulate big-floor`` + ``kf build``). Per
site, with the localizer's defaults otherwise (shortlist 8, max_searches 3):

- ``index_build_s``: building the vote index of each method (in
  ``Localizer.__init__``, features excluded);
- ``recall``: of the frames the *full comparison* localizes (every keyframe
  matched in full, ``shortlist=None``, on every ``--recall-every``-th frame),
  the share whose shortlist of each method holds a keyframe with the full
  winner's ``S`` (:func:`kfcore.mapping.shortlist_recall`'s definition), and
  ``same_choice``: the share where the method's localizer picks a keyframe
  with the full winner's ``S``;
- ``vote_ms``: median per frame of ``Localizer.votes`` (one process; the
  features are computed beforehand), and ``localize_ms``: median per frame of
  the whole ``Localizer.localize`` (features included) on the first
  ``--localize-frames`` frames;
- ``fps``: frames/s of :func:`kfcore.mapping.localize_frames` with
  ``--workers`` processes on the same frames (frames read beforehand), median
  over ``--repeats`` rounds; within a round every method runs in turn, so they
  see the same background load. ``"brute"`` is today's localizer (the
  cv2.batchDistance search), the reference of the ratios
  ``fps_vs_brute``; ``big_vs_paper_fps`` is a method's fps on the second
  site over its fps on the first.

Targets of issue #13: >= 100 frames/s on paper-site with 2 workers, and on a
map 4x bigger at least 0.8x that speed.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kfcore.io import load_map  # noqa: E402
from kfcore.io.frame_source import open_frames  # noqa: E402
from kfcore.mapping import Localizer, localize_frames, single_threaded_opencv  # noqa: E402
from kfcore.mapping.retrieval import RETRIEVAL_METHODS, VoteIndex  # noqa: E402
from kfcore.matching.features import compute_features  # noqa: E402

DEFAULT_SITES = ["paper=/tmp/demo/paper/map.zarr,/tmp/demo/paper/localize/frames",
                 "big=/tmp/helperA/bf_map.zarr,/tmp/helperA/bf_loc/frames"]


def _site(text: str):
    name, _, paths = text.partition("=")
    map_path, _, frames = paths.partition(",")
    if not (name and map_path and frames):
        raise argparse.ArgumentTypeError(f"--site must be NAME=MAP.zarr,FRAMES_DIR, got {text!r}")
    return name, Path(map_path), Path(frames)


def _median_ms(values) -> float:
    return 1e3 * statistics.median(values)


def bench_site(name, map_path, frames_dir, methods, args) -> dict:
    kmap = load_map(map_path)
    frames = [(i, img) for i, img in open_frames(frames_dir)]
    timed = frames[:args.localize_frames]
    recall_frames = frames[::args.recall_every]
    locs, build_s = {}, {}
    for m in methods:
        locs[m] = Localizer(kmap, retrieval=m)
        # the index alone (the features of the keyframes are the same for every method)
        t = time.perf_counter()
        VoteIndex(locs[m]._index_desc, locs[m]._index_owner, len(kmap), method=m)
        build_s[m] = time.perf_counter() - t
    ref = locs[methods[0]]
    out = {"map": str(map_path), "frames": str(frames_dir), "keyframes": len(kmap),
           "indexed_descriptors": int(len(ref._index_desc)), "shortlist": ref.shortlist,
           "localize_frames": len(timed), "recall_frames": len(recall_frames),
           "index_build_s": build_s, "index_kind": {m: locs[m]._vote_index.index_kind
                                                    for m in methods},
           "ivf_lists": locs["ivf"]._vote_index.n_lists if "ivf" in locs else None}

    # the full comparison (every keyframe in full) on the recall frames
    full = Localizer(kmap, shortlist=None)
    t = time.perf_counter()
    full_run = localize_frames(full, recall_frames, workers=args.workers)
    out["full_comparison_s"] = time.perf_counter() - t
    localized = np.flatnonzero(full_run.localized)
    out["full_localized"] = int(localized.size)
    recall, same, rank_max = {}, {}, {}
    for m in methods:
        kept = picked = 0
        ranks = []
        with single_threaded_opencv():
            for j in localized:
                idx, img = recall_frames[j]
                best = float(full_run.similarity[j])
                feats = compute_features(locs[m].check_frame(img), locs[m].params)
                votes = locs[m].votes(feats)
                order = np.argsort(-votes, kind="stable")
                rank = int(np.flatnonzero(full_run.similarities[j][order] >= best)[0])
                ranks.append(rank)
                kept += rank < ref.shortlist
                res = locs[m].localize(img, frame_index=idx, features=feats)
                picked += res.keyframe is not None and res.similarity >= best
        recall[m] = kept / max(1, localized.size)
        same[m] = picked / max(1, localized.size)
        rank_max[m] = max(ranks) if ranks else None
    out.update(recall=recall, same_choice=same, rank_of_best_max=rank_max)

    # per-frame times in one process: votes, and the whole localization
    vote_t = {m: [] for m in methods}
    loc_t = {m: [] for m in methods}
    with single_threaded_opencv():
        for i, img in timed:
            feats = compute_features(ref.check_frame(img), ref.params)
            for m in methods:
                t = time.perf_counter()
                locs[m].votes(feats)
                vote_t[m].append(time.perf_counter() - t)
            for m in methods:
                t = time.perf_counter()
                locs[m].localize(img, frame_index=i)
                loc_t[m].append(time.perf_counter() - t)
    out["vote_ms"] = {m: _median_ms(v) for m, v in vote_t.items()}
    out["localize_ms"] = {m: _median_ms(v) for m, v in loc_t.items()}

    # frames/s with the workers, the methods in turn within each round
    fps = {m: [] for m in methods}
    keyframes = {}
    for _ in range(args.repeats):
        for m in methods:
            t = time.perf_counter()
            run = localize_frames(locs[m], timed, workers=args.workers)
            fps[m].append(len(timed) / (time.perf_counter() - t))
            keyframes[m] = run.keyframe
    out["fps"] = {m: statistics.median(v) for m, v in fps.items()}
    out["fps_all"] = fps
    if "brute" in methods:
        out["fps_vs_brute"] = {m: out["fps"][m] / out["fps"]["brute"] for m in methods}
        out["same_keyframe_as_brute"] = {m: float(np.mean(keyframes[m] == keyframes["brute"]))
                                         for m in methods}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--site", type=_site, action="append", default=None,
                    help="NAME=MAP.zarr,FRAMES_DIR (repeatable; default: paper and big)")
    ap.add_argument("--methods", default=",".join(RETRIEVAL_METHODS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--localize-frames", dest="localize_frames", type=int, default=300)
    ap.add_argument("--recall-every", dest="recall_every", type=int, default=6)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    sites = args.site or [_site(s) for s in DEFAULT_SITES]
    methods = [m for m in args.methods.split(",") if m]
    bad = [m for m in methods if m not in RETRIEVAL_METHODS]
    if bad:
        ap.error(f"--methods: unknown {', '.join(bad)} "
                 f"(choose from {', '.join(RETRIEVAL_METHODS)})")
    out = {"workers": args.workers, "repeats": args.repeats, "methods": methods, "sites": {}}
    for name, map_path, frames_dir in sites:
        out["sites"][name] = bench_site(name, map_path, frames_dir, methods, args)
        print(f"[{name} done]", file=sys.stderr, flush=True)
    names = list(out["sites"])
    if len(names) >= 2:
        a, b = out["sites"][names[0]], out["sites"][names[1]]
        out["big_vs_paper_fps"] = {m: b["fps"][m] / a["fps"][m] for m in methods}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    for name, s in out["sites"].items():
        print(f"\n{name}: {s['keyframes']} keyframes, {s['indexed_descriptors']} indexed "
              f"descriptors, shortlist {s['shortlist']}; recall on {s['full_localized']} of "
              f"{s['recall_frames']} frames, times on {s['localize_frames']} frames, "
              f"{args.workers} workers, median of {args.repeats}")
        print(f"{'method':7s} {'index s':>8s} {'recall':>7s} {'same':>6s} {'vote ms':>8s} "
              f"{'frame ms':>9s} {'fps':>7s} {'vs brute':>9s}")
        for m in methods:
            print(f"{m:7s} {s['index_build_s'][m]:8.3f} {s['recall'][m]:7.3f} "
                  f"{s['same_choice'][m]:6.3f} {s['vote_ms'][m]:8.2f} {s['localize_ms'][m]:9.2f} "
                  f"{s['fps'][m]:7.1f} {s.get('fps_vs_brute', {}).get(m, float('nan')):9.2f}")
    if "big_vs_paper_fps" in out:
        print("\nfps on the second site / the first: "
              + ", ".join(f"{m} {r:.2f}" for m, r in out["big_vs_paper_fps"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
