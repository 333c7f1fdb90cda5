"""Benchmark of the SAD subblock search (kfcore.matching.sad) and of the whole ``kfcore.match``.

Prints medians over repeated runs in one process (``--repeat N``, default 30;
the naive Python loop runs ``max(1, N // 10)`` times). ``--json`` prints ONE
JSON object instead (keys in ``bench/README.md``).

Workloads
---------
* SAD timing: ~300 blocks of 16 x 16 with a +-8 px search at 320 x 240 on one
  synthetic pair (``make_pair("brick", angle_deg=4, shift_px=(6, -4))``, A warped
  into B's frame with the true motion), blocks on a 14 px grid inside the
  overlap with their 32 x 32 search windows inside B. ``full``, ``fast`` and the
  cv2 peer (``cv2.matchTemplate(window, block, TM_SQDIFF)`` + ``cv2.minMaxLoc``
  per block, windows and blocks cut beforehand) do the SAME work: every
  candidate of every block is a legal position, so ``valid_b`` is not passed.
  The same search with the overlap mask as ``valid_b`` (what the engine does)
  is reported separately.
* Agreement: 5 textures x 4 motions (rotations 0-30 deg, shifts up to 50 px),
  blocks of 16 x 16 on a 16 px grid over the overlap, radius 8, ``valid_b`` =
  overlap mask: share of *textured* blocks (standard deviation of warped A over
  the block >= 4 gray levels, the engine's default ``texture_threshold``) where
  ``fast`` picks the ``full`` displacement. Each pair is timed on its textured
  blocks (what the engine searches) against the cv2 peer, and ``fast`` also on
  all its blocks.
* ``match``: ``kfcore.match`` on synthetic 320 x 240 and 640 x 480 pairs with
  the features computed once beforehand (``features_a`` / ``features_b``), and
  the part of it the trust checks of the fit take
  (``kfcore.matching.trust.check_fit_trust`` on that match's blocks: ceiling-point
  spread, per-block correlations of the matched blocks).

Everything runs single-threaded: ``cv2.setNumThreads(1)``; numpy's BLAS is
not used by these kernels (no matrix products), and the script pins it to one
thread anyway through the environment before numpy is imported.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from kfcore.matching.sad import search_blocks  # noqa: E402
from kfcore.sim.synthetic import make_pair  # noqa: E402

BLOCK = (16, 16)
RADIUS = 8
TEXTURE_STD = 4.0
AGREEMENT_TEXTURES = ("brick", "gravel", "camera", "grass", "coffee")
AGREEMENT_MOTIONS = ((0.0, (5.0, 3.0)), (5.0, (20.0, -10.0)), (15.0, (-30.0, 20.0)),
                     (30.0, (40.0, 30.0)))


def warped_pair(texture: str, angle_deg: float, shift_px, camera=None):
    """(warped A, B, overlap mask) as the engine sees them: A warped into B's frame."""
    pair = make_pair(texture, angle_deg=angle_deg, shift_px=shift_px, camera=camera)
    h, w = pair.frame_b.shape
    warped = cv2.warpAffine(pair.frame_a, pair.motion_px, (w, h), flags=cv2.INTER_LINEAR)
    cover = cv2.warpAffine(np.full_like(pair.frame_a, 255), pair.motion_px, (w, h),
                           flags=cv2.INTER_LINEAR)
    return warped, pair.frame_b, cover == 255


def grid_origins(mask: np.ndarray, *, step: int, margin: int = 0) -> np.ndarray:
    """Top-left corners on a ``step`` grid of blocks fully inside ``mask`` (and ``margin``)."""
    h, w = mask.shape
    m, n = BLOCK
    rows = np.arange(margin, h - m - margin + 1, step)
    cols = np.arange(margin, w - n - margin + 1, step)
    org = np.array([(r, c) for r in rows for c in cols], dtype=np.int64)
    inside = np.array([mask[r:r + m, c:c + n].all() for r, c in org])
    return org[inside]


def block_std(image: np.ndarray, origins: np.ndarray) -> np.ndarray:
    m, n = BLOCK
    return np.array([image[r:r + m, c:c + n].std() for r, c in origins])


def median_ms(fn, repeat: int) -> float:
    fn()                                             # warm-up (imports, caches)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def interleaved_ms(fns: dict, repeat: int) -> dict:
    """Median ms of each function, the functions run in turn in every round.

    Interleaving makes the ratios fair on a shared, noisy machine: every
    contender sees the same background load.
    """
    for fn in fns.values():
        fn()                                         # warm-up
    times = {name: [] for name in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: 1e3 * statistics.median(t) for name, t in times.items()}


def naive_search(a: np.ndarray, b: np.ndarray, origins: np.ndarray, radius: int):
    """A naive Python loop: one numpy SAD per candidate (what the kernel replaces)."""
    m, n = BLOCK
    h, w = b.shape
    a16, b16 = a.astype(np.int32), b.astype(np.int32)
    out = []
    for r0, c0 in origins:
        blk = a16[r0:r0 + m, c0:c0 + n]
        best, best_d = None, (0, 0)
        for dr in range(-radius, radius + 1):
            for dc in range(-radius, radius + 1):
                r, c = r0 + dr, c0 + dc
                if 0 <= r <= h - m and 0 <= c <= w - n:
                    s = int(np.abs(blk - b16[r:r + m, c:c + n]).sum())
                    if best is None or s < best:
                        best, best_d = s, (dr, dc)
        out.append(best_d)
    return np.array(out)


def cv2_inputs(a, b, origins, radius):
    m, n = BLOCK
    wins = [np.ascontiguousarray(b[r - radius:r + m + radius, c - radius:c + n + radius])
            for r, c in origins]
    blks = [np.ascontiguousarray(a[r:r + m, c:c + n]) for r, c in origins]
    return wins, blks


def cv2_search(wins, blks):
    out = []
    for w, t in zip(wins, blks):
        res = cv2.matchTemplate(w, t, cv2.TM_SQDIFF)
        _, _, loc, _ = cv2.minMaxLoc(res)
        out.append(loc)
    return out


def sad_timings(repeat: int) -> dict:
    a, b, mask = warped_pair("brick", 4.0, (6.0, -4.0))
    org = grid_origins(mask, step=14, margin=RADIUS)
    wins, blks = cv2_inputs(a, b, org, RADIUS)
    full = search_blocks(a, b, org, BLOCK, radius=RADIUS, method="full")
    fast = search_blocks(a, b, org, BLOCK, radius=RADIUS, method="fast")
    # cv2 picks by squared differences: report how often its choice is the SAD optimum
    locs = np.array(cv2_search(wins, blks))[:, ::-1] - RADIUS
    out = {"sad_blocks": int(len(org)), "sad_image": list(a.shape[::-1])}
    out.update(interleaved_ms({
        "sad_full_ms": lambda: search_blocks(a, b, org, BLOCK, radius=RADIUS, method="full"),
        "sad_fast_ms": lambda: search_blocks(a, b, org, BLOCK, radius=RADIUS, method="fast"),
        "sad_cv2_ms": lambda: cv2_search(wins, blks),
        "sad_fast_masked_ms": lambda: search_blocks(a, b, org, BLOCK, radius=RADIUS,
                                                    method="fast", valid_b=mask),
        "sad_full_masked_ms": lambda: search_blocks(a, b, org, BLOCK, radius=RADIUS,
                                                    method="full", valid_b=mask),
    }, repeat))
    naive_repeat = max(1, repeat // 10)
    out["sad_naive_ms"] = median_ms(lambda: naive_search(a, b, org, RADIUS), naive_repeat)
    out["naive_repeat"] = naive_repeat
    out["fast_equals_full_on_timing_blocks"] = bool(
        (full.displacement == fast.displacement).all() and (full.sad == fast.sad).all())
    out["cv2_ssd_choice_equals_sad_choice"] = float((locs == full.displacement).all(1).mean())
    out["fast_exact_sads_per_block"] = float(fast.n_exact.mean())
    out["ratio_fast_vs_cv2"] = out["sad_fast_ms"] / out["sad_cv2_ms"]
    out["ratio_full_vs_cv2"] = out["sad_full_ms"] / out["sad_cv2_ms"]
    out["ratio_naive_vs_fast"] = out["sad_naive_ms"] / out["sad_fast_ms"]
    return out


def exhaustive_timings(repeat: int) -> dict:
    """Exhaustive search (radius None) on 20 blocks: full vs fast (both exact)."""
    a, b, mask = warped_pair("brick", 4.0, (6.0, -4.0))
    org = grid_origins(mask, step=48, margin=RADIUS)[:20]
    rep = max(1, repeat // 10)
    full = search_blocks(a, b, org, BLOCK, radius=None, method="full")
    fast = search_blocks(a, b, org, BLOCK, radius=None, method="fast")
    return {
        "exhaustive_blocks": int(len(org)),
        "sad_full_exhaustive_ms": median_ms(
            lambda: search_blocks(a, b, org, BLOCK, radius=None, method="full"), rep),
        "sad_fast_exhaustive_ms": median_ms(
            lambda: search_blocks(a, b, org, BLOCK, radius=None, method="fast"), rep),
        "exhaustive_repeat": rep,
        "exhaustive_fast_equals_full": bool(
            (full.displacement == fast.displacement).all() and (full.sad == fast.sad).all()),
    }


def agreement(repeat: int) -> dict:
    agree = total = 0
    fast_ms, full_ms, per_pair, cv2_ms, ratios = [], [], [], [], []
    for texture in AGREEMENT_TEXTURES:
        for angle, shift in AGREEMENT_MOTIONS:
            a, b, mask = warped_pair(texture, angle, shift)
            org = grid_origins(mask, step=16)
            textured = block_std(a, org) >= TEXTURE_STD
            full = search_blocks(a, b, org, BLOCK, radius=RADIUS, method="full", valid_b=mask)
            fast = search_blocks(a, b, org, BLOCK, radius=RADIUS, method="fast", valid_b=mask)
            same = (full.displacement == fast.displacement).all(axis=1)
            agree += int(same[textured].sum())
            total += int(textured.sum())
            # Timed on the textured blocks: the engine searches only those. The cv2 peer
            # gets windows cut from B padded by R, so it does the same 289 positions.
            tex = org[textured]
            wins, blks = cv2_inputs(a, np.pad(b, RADIUS, mode="edge"), tex + RADIUS, RADIUS)
            blks = [np.ascontiguousarray(a[r:r + BLOCK[0], c:c + BLOCK[1]]) for r, c in tex]
            fns = {
                "fast": lambda: search_blocks(a, b, tex, BLOCK, radius=RADIUS, method="fast",
                                              valid_b=mask),
                "full": lambda: search_blocks(a, b, tex, BLOCK, radius=RADIUS, method="full",
                                              valid_b=mask),
                "cv2": lambda: cv2_search(wins, blks),
                "fast_all": lambda: search_blocks(a, b, org, BLOCK, radius=RADIUS,
                                                  method="fast", valid_b=mask),
            }
            t = interleaved_ms(fns, max(5, repeat // 3))
            t_fast, t_full = t["fast"], t["full"]
            cv2_ms.append(t["cv2"])
            ratios.append(t_fast / t["cv2"])
            fast_ms.append(t_fast)
            full_ms.append(t_full)
            per_pair.append({"texture": texture, "angle_deg": angle, "shift_px": list(shift),
                             "blocks": int(len(org)), "textured": int(textured.sum()),
                             "agree": float(same[textured].mean()) if textured.any() else None,
                             "fast_ms": t_fast, "full_ms": t_full, "cv2_ms": t["cv2"],
                             "fast_all_blocks_ms": t["fast_all"],
                             "fast_exact_sads_per_block": float(fast.n_exact.mean())})
    return {"fast_agreement": agree / total if total else None,
            "agreement_blocks": total, "agreement_pairs": len(per_pair),
            "agreement_fast_ms_median": statistics.median(fast_ms),
            "agreement_full_ms_median": statistics.median(full_ms),
            "agreement_cv2_ms_median": statistics.median(cv2_ms) if cv2_ms else None,
            "agreement_ratio_fast_vs_cv2_median": statistics.median(ratios) if ratios else None,
            "agreement_ratio_fast_vs_cv2_max": max(ratios) if ratios else None,
            "agreement_by_pair": per_pair}


REAL_PAIRS = (Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real"
              / "ceiling_pairs")


def real_timings(repeat: int) -> dict:
    """The SAD search on the blocks the engine searches in the real pairs (when present).

    Each real pair goes through ``kfcore.match`` once to get the engine's own
    warped A, B, blocks and overlap mask; then fast, full and the cv2 peer
    are timed on exactly that search.
    """
    if not (REAL_PAIRS / "pg1.png").is_file():
        return {"real_note": f"real images not found at {REAL_PAIRS}"}
    try:
        import kfcore
        from kfcore.io.realdata import ceiling_pairs_camera
        from kfcore.matching.sad import BlockSearcher
    except (ImportError, AttributeError) as exc:
        return {"real_note": f"kfcore.match is not available yet ({exc})"}
    calls = []
    original = BlockSearcher.search

    def spy(self, origins):            # the engine's search: its images, blocks and mask
        calls.append(((self.image_a, self.image_b, np.asarray(origins), self.block),
                      {"radius": self.radius, "valid_b": self._mask}))
        return original(self, origins)

    searches = []
    BlockSearcher.search = spy
    try:
        camera = ceiling_pairs_camera()
        for a_name, b_name in (("pg1", "pg2"), ("pg3", "pg4"), ("pg5", "pg6")):
            fa = cv2.imread(str(REAL_PAIRS / f"{a_name}.png"), cv2.IMREAD_GRAYSCALE)
            fb = cv2.imread(str(REAL_PAIRS / f"{b_name}.png"), cv2.IMREAD_GRAYSCALE)
            calls.clear()
            kfcore.match(fa, fb, camera)
            if calls:                         # no call: the pair was not aligned
                searches.append((f"{a_name}/{b_name}", calls[-1]))
    finally:
        BlockSearcher.search = original
    out = []
    for name, ((a, b, org, block), kwargs) in searches:
        radius, mask = kwargs.get("radius", 8), kwargs.get("valid_b")
        if radius is None:
            continue
        full = search_blocks(a, b, org, block, radius=radius, method="full", valid_b=mask)
        fast = search_blocks(a, b, org, block, radius=radius, method="fast", valid_b=mask)
        wins, blks = cv2_inputs(a, np.pad(b, radius, mode="edge"), org + radius, radius)
        blks = [np.ascontiguousarray(a[r:r + block[0], c:c + block[1]]) for r, c in org]
        t = interleaved_ms({
            "fast": lambda: search_blocks(a, b, org, block, radius=radius, method="fast",
                                          valid_b=mask),
            "full": lambda: search_blocks(a, b, org, block, radius=radius, method="full",
                                          valid_b=mask),
            "cv2": lambda: cv2_search(wins, blks),
        }, max(3, repeat // 5))
        out.append({"pair": name, "image": list(a.shape[::-1]), "blocks": int(len(org)),
                    "fast_ms": t["fast"], "full_ms": t["full"], "cv2_ms": t["cv2"],
                    "ratio_fast_vs_cv2": t["fast"] / t["cv2"],
                    "agree": float((fast.displacement == full.displacement).all(1).mean()),
                    "fast_exact_sads_per_block": float(fast.n_exact.mean())})
    return {"real_by_pair": out}


def match_timings(repeat: int) -> dict:
    try:
        import kfcore
        from kfcore.matching.features import compute_features
        from kfcore.matching.params import MatchParams
        from kfcore.matching.trust import check_fit_trust
        match = kfcore.match
    except (ImportError, AttributeError) as exc:
        msg = f"kfcore.match is not available yet ({exc}); match timings are null"
        print(msg, file=sys.stderr)
        return {"match_320_ms": None, "match_640_ms": None, "match_note": msg}
    from kfcore.camera import Camera

    out = {}
    params = MatchParams()
    for key, (w, h) in (("match_320_ms", (320, 240)), ("match_640_ms", (640, 480))):
        cam = Camera.from_fov(w, h, fov_deg=100.0, ceiling_height=2.5)
        scale = w / 320.0
        pair = make_pair("brick", angle_deg=10.0, shift_px=(20.0 * scale, -10.0 * scale),
                         camera=cam)
        fa = compute_features(pair.frame_a, params)
        fb = compute_features(pair.frame_b, params)
        res = match(pair.frame_a, pair.frame_b, cam, params, features_a=fa, features_b=fb)
        out[key] = median_ms(lambda: match(pair.frame_a, pair.frame_b, cam, params,
                                           features_a=fa, features_b=fb), repeat)
        out[key.replace("_ms", "_similarity")] = float(res.similarity)
        out[key.replace("match_", "trust_check_")] = median_ms(lambda: check_fit_trust(
            res.points_b[res.ceiling.kept], res.blocks, res.overlap.warped_a,
            res.features_b.image_u8, min_support=params.min_support,
            support_correlation=params.support_correlation,
            min_ceiling_spread=params.min_ceiling_spread,
            min_bunched_support=params.min_bunched_support), repeat)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=30,
                        help="timed runs per figure (median reported; default 30)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--skip-match", action="store_true",
                        help="do not time kfcore.match (SAD figures only)")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    cv2.setNumThreads(1)

    result = {"repeat": args.repeat, "cv2_threads": cv2.getNumThreads(),
              "numpy": np.__version__, "opencv": cv2.__version__}
    result.update(sad_timings(args.repeat))
    result.update(exhaustive_timings(args.repeat))
    result.update(agreement(args.repeat))
    if not args.skip_match:
        result.update(real_timings(args.repeat))
    if args.skip_match:
        result.update({"match_320_ms": None, "match_640_ms": None,
                       "match_note": "skipped (--skip-match)"})
    else:
        result.update(match_timings(args.repeat))

    if args.json:
        print(json.dumps(result))
        return 0
    r = result
    print(f"SAD search, {r['sad_blocks']} blocks of {BLOCK[0]}x{BLOCK[1]}, +-{RADIUS} px, "
          f"{r['sad_image'][0]}x{r['sad_image'][1]} (medians of {r['repeat']} runs, one thread)")
    print(f"  cv2.matchTemplate TM_SQDIFF  {r['sad_cv2_ms']:8.2f} ms")
    print(f"  fast                         {r['sad_fast_ms']:8.2f} ms   "
          f"{r['ratio_fast_vs_cv2']:.2f}x cv2  ({r['fast_exact_sads_per_block']:.1f} exact "
          f"SADs per block of 289)")
    print(f"  full                         {r['sad_full_ms']:8.2f} ms   "
          f"{r['ratio_full_vs_cv2']:.2f}x cv2")
    print(f"  naive Python loop            {r['sad_naive_ms']:8.2f} ms   "
          f"(median of {r['naive_repeat']})")
    print(f"  with the overlap mask: fast {r['sad_fast_masked_ms']:.2f} ms, "
          f"full {r['sad_full_masked_ms']:.2f} ms")
    print(f"  fast == full on these blocks: {r['fast_equals_full_on_timing_blocks']}; "
          f"cv2's SSD choice == SAD choice on {100 * r['cv2_ssd_choice_equals_sad_choice']:.1f} %")
    print(f"Exhaustive (radius None), {r['exhaustive_blocks']} blocks: full "
          f"{r['sad_full_exhaustive_ms']:.1f} ms, fast {r['sad_fast_exhaustive_ms']:.1f} ms, "
          f"same answer: {r['exhaustive_fast_equals_full']}")
    print(f"Agreement fast vs full: {100 * r['fast_agreement']:.2f} % of "
          f"{r['agreement_blocks']} textured blocks over {r['agreement_pairs']} pairs "
          f"(median per pair: fast {r['agreement_fast_ms_median']:.2f} ms, "
          f"full {r['agreement_full_ms_median']:.2f} ms, cv2 {r['agreement_cv2_ms_median']:.2f} ms;"
          f" fast/cv2 median {r['agreement_ratio_fast_vs_cv2_median']:.2f}x, "
          f"worst {r['agreement_ratio_fast_vs_cv2_max']:.2f}x)")
    for p in r["agreement_by_pair"]:
        agree = "n/a" if p["agree"] is None else f"{100 * p['agree']:.1f} %"
        print(f"    {p['texture']:7s} {p['angle_deg']:4.0f} deg {str(p['shift_px']):14s} "
              f"{p['textured']:4d}/{p['blocks']:4d} textured  agree {agree:7s} "
              f"fast {p['fast_ms']:6.2f} ms  full {p['full_ms']:6.2f} ms  "
              f"cv2 {p['cv2_ms']:5.2f} ms  fast(all) {p['fast_all_blocks_ms']:5.2f} ms  "
              f"{p['fast_exact_sads_per_block']:5.1f} exact/block")
    if r.get("real_by_pair"):
        print("Real pairs (../shared), the engine's own blocks (all searched by the engine):")
        for p in r["real_by_pair"]:
            print(f"    {p['pair']:8s} {p['image'][0]}x{p['image'][1]} {p['blocks']:5d} blocks  "
                  f"fast {p['fast_ms']:6.2f} ms  full {p['full_ms']:6.2f} ms  "
                  f"cv2 {p['cv2_ms']:6.2f} ms  fast/cv2 {p['ratio_fast_vs_cv2']:.2f}x  "
                  f"agree {100 * p['agree']:.1f} %  "
                  f"{p['fast_exact_sads_per_block']:.1f} exact/block")
    elif r.get("real_note"):
        print("Real pairs: " + r["real_note"])
    for key in ("match_320_ms", "match_640_ms"):
        v = r[key]
        trust = r.get(key.replace("match_", "trust_check_"))
        print(f"{key}: " + ("null (" + r.get("match_note", "") + ")" if v is None
                            else f"{v:.2f} ms (similarity "
                                 f"{r[key.replace('_ms', '_similarity')]:.1f}; trust checks "
                                 f"{trust:.3f} ms of it)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
