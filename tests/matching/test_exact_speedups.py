"""The per-call savings of the matching engine give the former results bit for bit.

Each test puts one faster form next to the plain form it replaces (cached
tables of B, a precomputed candidate mask, integer keys instead of sorts,
erosion / dilation instead of box counts and window assignment, a cached
eq. (22) threshold, the shortcuts of the ceiling-point and rigid-fit loops).
"""

from __future__ import annotations

import pickle

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.lib.stride_tricks import sliding_window_view

from kfcore import MatchParams, compute_features, match
from kfcore.camera import Camera
from kfcore.matching.features import _ratio_test, _ratio_test_int
from kfcore.matching.mismatch import block_thresholds, classify_blocks, mismatch_threshold
from kfcore.matching.overlap import extract_overlap
from kfcore.matching.rigid_fit import _kabsch, _result, fit_rigid_robust
from kfcore.matching.sad import BlockSearcher, search_blocks
from kfcore.matching.sad_fast import _pick_best
from kfcore.matching.sad_inputs import candidate_positions_ok, window_view
from kfcore.matching.sad_tables import ImageTables
from kfcore.matching.similarity import _centred, pearson
from kfcore.matching.subblocks import block_grid, rebuild_subblocks, searchable_blocks
from kfcore.sim.synthetic import make_pair

PAIRS = [("brick", 10.0, (30.0, -20.0)), ("gravel", -25.0, (50.0, -80.0)),
         ("camera", 17.5, (33.3, 21.7)), ("grass", 30.0, (-90.0, 60.0))]


def _box(img, h, w):
    v = sliding_window_view(img.astype(np.int64), (h, w))
    return v.sum(axis=(2, 3))


def _warped(tex, angle, shift):
    pair = make_pair(tex, angle_deg=angle, shift_px=shift)
    ov = extract_overlap(pair.frame_a, pair.frame_b, pair.motion_px)
    return pair, ov


# --------------------------------------------------------------------------- sad


@settings(max_examples=60, deadline=None)
@given(h=st.integers(3, 40), w=st.integers(3, 40), th=st.integers(1, 12), tw=st.integers(1, 12),
       seed=st.integers(0, 2**31 - 1))
def test_image_tables_hold_the_box_sums(h, w, th, tw, seed):
    th, tw = min(th, h), min(tw, w)
    img = np.random.default_rng(seed).integers(0, 256, (h, w)).astype(np.uint8)
    tables = ImageTables(img)
    pad = ((2, 5), (3, 1))
    padded = tables.padded_tile_map(th, tw, pad)
    plain = tables.tile_map(th, tw)          # the interior of the padded copy
    ref = _box(img, th, tw)
    np.testing.assert_array_equal(plain, ref)
    assert plain.dtype == (np.int16 if 255 * th * tw <= 32767 else np.int32)
    np.testing.assert_array_equal(padded, np.pad(ref, pad))
    np.testing.assert_array_equal(ImageTables(img).tile_map(th, tw), ref)   # plain first
    np.testing.assert_array_equal(tables.integral, cv2.integral(img, sdepth=cv2.CV_32S))


def test_image_tables_want_uint8():
    with pytest.raises(ValueError, match="uint8"):
        ImageTables(np.zeros((8, 8), np.float32))


def test_window_view_is_sliding_window_view():
    img = np.arange(7 * 9).reshape(7, 9)
    np.testing.assert_array_equal(window_view(img, (3, 4)), sliding_window_view(img, (3, 4)))
    out = np.zeros((5, 6))
    window_view(out, (2, 2), writeable=True)[[0, 3], [1, 4]] = 1.0
    assert out.sum() == 8.0


@pytest.mark.parametrize("tex, angle, shift", PAIRS)
def test_searches_with_cached_tables_and_positions_are_the_plain_search(tex, angle, shift):
    pair, ov = _warped(tex, angle, shift)
    origins, _ = block_grid(ov.warped_a.shape, (16, 16))
    origins = origins[ov.mask[origins[:, 0], origins[:, 1]]]
    b = pair.frame_b
    ref = search_blocks(ov.warped_a, b, origins, (16, 16), valid_b=ov.mask)
    ok = candidate_positions_ok(b.shape, (16, 16), ov.mask)
    tables = ImageTables(b)
    for _ in range(2):                        # the second search reads the kept tables
        got = BlockSearcher(ov.warped_a, b, (16, 16), valid_b=ov.mask, tables_b=tables,
                            positions_ok=ok).search(origins)
        for name in ("displacement", "sad", "valid", "n_candidates", "n_exact"):
            np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))


def test_searcher_rejects_foreign_tables_and_bad_positions():
    a = np.zeros((20, 20), np.uint8)
    with pytest.raises(ValueError, match="tables_b"):
        BlockSearcher(a, a.copy(), (4, 4), tables_b=ImageTables(a.copy()))
    with pytest.raises(ValueError, match="positions_ok"):
        BlockSearcher(a, a, (4, 4), positions_ok=np.ones((20, 20), bool))


def test_candidate_positions_by_erosion_are_the_box_count():
    rng = np.random.default_rng(3)
    for m, n in ((1, 1), (3, 5), (16, 16)):
        mask = rng.random((40, 50)) < 0.97
        count = _box(mask, m, n)
        np.testing.assert_array_equal(candidate_positions_ok(mask.shape, (m, n), mask),
                                      count == m * n)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(0, 200), k=st.integers(1, 12),
       dtype=st.sampled_from([np.uint16, np.int32]))
def test_integer_pick_best_is_the_float_pick(seed, n, k, dtype):
    rng = np.random.default_rng(seed)
    kk = rng.integers(0, k, n)
    cc = rng.integers(0, 289, n)
    val = rng.integers(0, 6, n).astype(dtype)      # few values: many ties
    got = _pick_best(k, kk, cc, val)
    ref = _pick_best(k, kk, cc, val.astype(np.float64))
    np.testing.assert_array_equal(got[0], ref[0])
    np.testing.assert_array_equal(got[1], ref[1])


# --------------------------------------------------------------------------- features


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_a=st.integers(1, 60), n_b=st.integers(2, 30))
def test_integer_ratio_test_is_the_sorting_one(seed, n_a, n_b):
    rng = np.random.default_rng(seed)
    d = np.sort(rng.integers(0, 12, (n_a, 2)), axis=1).astype(np.int32)   # many ties
    idx = np.stack([rng.integers(0, n_b, n_a), rng.integers(0, n_b, n_a)], 1).astype(np.int32)
    got = _ratio_test_int(d, idx, 0.8, n_b)
    ref = _ratio_test(d, idx, 0.8)
    np.testing.assert_array_equal(got[0], ref[0])
    np.testing.assert_array_equal(got[1], ref[1])
    assert got[0].dtype == np.int64 and got[1].dtype == np.float64


@pytest.mark.parametrize("tex, angle, shift", PAIRS[:2])
def test_widened_hamming_rows_give_the_same_neighbours(tex, angle, shift):
    pair = make_pair(tex, angle_deg=angle, shift_px=shift)
    fa, fb = compute_features(pair.frame_a), compute_features(pair.frame_b)
    rows_a, rows_b = fa.hamming_rows, fb.hamming_rows
    assert rows_a.dtype == np.uint8 and rows_a.shape[0] == len(fa)
    np.testing.assert_array_equal(rows_a[:, :32], fa.descriptors)
    assert not rows_a[:, 32:].any()
    for width in (32, 64, 128):               # zero bytes never change a distance
        wa = np.zeros((len(fa), width), np.uint8)
        wb = np.zeros((len(fb), width), np.uint8)
        wa[:, :32], wb[:, :32] = fa.descriptors, fb.descriptors
        got = cv2.batchDistance(wa, wb, cv2.CV_32S, normType=cv2.NORM_HAMMING, K=2)
        ref = cv2.batchDistance(fa.descriptors, fb.descriptors, cv2.CV_32S,
                                normType=cv2.NORM_HAMMING, K=2)
        for g, r in zip(got, ref):
            np.testing.assert_array_equal(g, r)


def test_search_tables_are_kept_but_not_pickled():
    feats = compute_features(make_pair("brick").frame_b)
    tables = feats.search_tables
    assert feats.search_tables is tables and tables.image is feats.image_u8
    rows = feats.hamming_rows
    assert feats.hamming_rows is rows
    back = pickle.loads(pickle.dumps(feats))
    assert "search_tables" not in back.__dict__ and "hamming_rows" not in back.__dict__
    np.testing.assert_array_equal(back.hamming_rows, rows)
    np.testing.assert_array_equal(back.search_tables.image, feats.image_u8)


# --------------------------------------------------------------------------- overlap, blocks


@pytest.mark.parametrize("tex, angle, shift", PAIRS)
def test_overlap_and_searchable_blocks_are_the_plain_forms(tex, angle, shift):
    pair, ov = _warped(tex, angle, shift)
    assert ov.fraction == float(ov.mask.mean())
    assert not ov.warped_a[~ov.mask].any()
    sb = searchable_blocks(ov)
    origins, _ = block_grid(ov.mask.shape, (16, 16))
    outside = _box(~ov.mask, 16, 16)[origins[:, 0], origins[:, 1]]
    np.testing.assert_array_equal(sb.inside, outside == 0)
    np.testing.assert_array_equal(sb.positions_ok,
                                  candidate_positions_ok(ov.mask.shape, (16, 16), ov.mask))
    a8 = sb.warped_u8.astype(np.float64)
    s1, s2 = _box(a8, 16, 16), _box(a8 * a8, 16, 16)
    mean = s1[origins[:, 0], origins[:, 1]] / 256.0
    texture = np.sqrt(np.maximum(s2[origins[:, 0], origins[:, 1]] / 256.0 - mean * mean, 0.0))
    np.testing.assert_array_equal(sb.texture, texture)


@pytest.mark.parametrize("tex, angle, shift", PAIRS)
def test_rebuilt_mask_is_the_union_of_the_placed_blocks(tex, angle, shift):
    pair, ov = _warped(tex, angle, shift)
    blocks, rebuilt, mask = rebuild_subblocks(ov, pair.frame_b)
    placed = np.flatnonzero(blocks.searched)
    assert placed.size > 10
    target = blocks.origins[placed] + blocks.displacement[placed]
    ref = np.zeros_like(mask)
    sliding_window_view(ref, (16, 16), writeable=True)[target[:, 0], target[:, 1]] = True
    np.testing.assert_array_equal(mask, ref)


def test_cached_thresholds_are_the_eq22_thresholds():
    cam = Camera.from_fov(320, 240)
    origins, _ = block_grid((240, 320), (16, 16))
    centres = np.column_stack([origins[:, 1] + 7.5, origins[:, 0] + 7.5])
    ref = mismatch_threshold(centres - cam.principal_point, dh_deg=1.0, dx_px=2.0, dy_px=2.0)
    got = block_thresholds(origins, (16, 16), cam, dh_deg=1.0, dx_px=2.0, dy_px=2.0)
    np.testing.assert_array_equal(got, ref)
    assert not got.flags.writeable
    pair, ov = _warped(*PAIRS[0])
    blocks = classify_blocks(rebuild_subblocks(ov, pair.frame_b)[0], cam)
    assert blocks.threshold.flags.writeable
    np.testing.assert_array_equal(blocks.threshold, ref)


# --------------------------------------------------------------------------- fit, similarity


def _former_robust_fit(pa, pb, camera, tolerance_px=3.0, iterations=2, min_points=2):
    qa, qb = camera.pixels_to_metres(pa), camera.pixels_to_metres(pb)
    inliers = np.ones(len(pa), dtype=bool)
    alpha, tau = _kabsch(qa, qb)
    for _ in range(iterations):
        fit = _result(pa, pb, camera, alpha, tau, inliers)
        new = fit.residuals_px <= tolerance_px
        if new.sum() < max(2, min_points) or np.array_equal(new, inliers):
            break
        inliers = new
        alpha, tau = _kabsch(qa[inliers], qb[inliers])
    return _result(pa, pb, camera, alpha, tau, inliers)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(2, 80), share=st.floats(0.0, 0.5),
       iterations=st.integers(0, 3))
def test_robust_fit_is_the_former_loop(seed, m, share, iterations):
    cam = Camera.from_fov(320, 240)
    rng = np.random.default_rng(seed)
    pa = rng.uniform(0, [320, 240], (m, 2))
    pb = pa + rng.uniform(-20, 20, 2) + rng.normal(0, 1.0, (m, 2))
    out = rng.random(m) < share
    pb[out] += rng.uniform(-30, 30, (int(out.sum()), 2))
    got = fit_rigid_robust(pa, pb, cam, iterations=iterations)
    ref = _former_robust_fit(pa, pb, cam, iterations=iterations)
    assert got.alpha == ref.alpha and got.n_points == ref.n_points
    assert got.residual_px == ref.residual_px or (np.isnan(got.residual_px)
                                                 and np.isnan(ref.residual_px))
    for name in ("tau_m", "matrix_px", "residuals_px", "inliers"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))


@pytest.mark.parametrize("n", [2, 3, 1000, 65536, 250_000])
def test_centred_uint8_samples_are_the_former_ones(n):
    rng = np.random.default_rng(n)
    for hi in (1, 2, 256):
        x = rng.integers(0, hi, n).astype(np.uint8)
        ref = x.astype(np.float32) - np.float32(x.mean(dtype=np.float64))
        got = _centred(x)
        assert got.dtype == np.float32
        np.testing.assert_array_equal(got, ref)
    y = rng.integers(0, 256, n).astype(np.uint8)
    assert pearson(x, y) == pearson(x.astype(np.float32), y.astype(np.float32))


def test_bench_pair_result_is_unchanged():
    """The 320 x 240 pair of bench/bench_match.py, with cached features, matched twice."""
    cam = Camera.from_fov(320, 240, fov_deg=100.0, ceiling_height=2.5)
    pair = make_pair("brick", angle_deg=10.0, shift_px=(20.0, -10.0), camera=cam)
    params = MatchParams()
    fa, fb = compute_features(pair.frame_a, params), compute_features(pair.frame_b, params)
    first = match(pair.frame_a, pair.frame_b, cam, params, features_a=fa, features_b=fb)
    again = match(pair.frame_a, pair.frame_b, cam, params, features_a=fa, features_b=fb)
    assert first.similarity == again.similarity > 100
    np.testing.assert_array_equal(first.blocks.displacement, again.blocks.displacement)
    np.testing.assert_array_equal(first.rebuilt_a, again.rebuilt_a)
