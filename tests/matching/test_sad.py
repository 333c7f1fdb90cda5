"""The SAD subblock search (kfcore.matching.sad and its kernels): exact, fast path, bad input."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import kfcore.matching.sad_fast as sad_fast
from kfcore.matching.sad import BlockSearch, search_blocks
from kfcore.matching.sad_inputs import candidate_positions_ok
from kfcore.sim.synthetic import make_pair, texture


# --------------------------------------------------------------------------- reference

def brute_force(image_a, image_b, origins, block_shape, *, radius=8, valid_b=None):
    """Plain Python loops over the candidates, one numpy SAD each (the contract, literally)."""
    h, w = image_b.shape
    m, n = block_shape
    if image_a.dtype == np.uint8 and image_b.dtype == np.uint8:
        a, b = image_a.astype(np.int64), image_b.astype(np.int64)
    else:
        a, b = image_a.astype(np.float64), image_b.astype(np.float64)
    disp, sads, counts = [], [], []
    for r0, c0 in np.asarray(origins).reshape(-1, 2):
        blk = a[r0:r0 + m, c0:c0 + n]
        if radius is None:
            drows, dcols = range(-r0, h - m - r0 + 1), range(-c0, w - n - c0 + 1)
        else:
            drows, dcols = range(-radius, radius + 1), range(-radius, radius + 1)
        best, best_d, count = math.inf, (0, 0), 0
        for dr in drows:
            for dc in dcols:
                r, c = r0 + dr, c0 + dc
                if r < 0 or c < 0 or r + m > h or c + n > w:
                    continue
                if valid_b is not None and not valid_b[r:r + m, c:c + n].all():
                    continue
                count += 1
                sad = np.abs(blk - b[r:r + m, c:c + n]).sum()
                if sad < best:                      # strict: first in row-major order wins
                    best, best_d = sad, (dr, dc)
        disp.append(best_d)
        sads.append(float(best))
        counts.append(count)
    return (np.array(disp, np.int64).reshape(-1, 2), np.array(sads, np.float64),
            np.array(counts, np.int64))


@st.composite
def search_problems(draw, *, max_side=20, max_block=6):
    h = draw(st.integers(3, max_side))
    w = draw(st.integers(3, max_side))
    m = draw(st.integers(1, min(h, max_block)))
    n = draw(st.integers(1, min(w, max_block)))
    kind = draw(st.sampled_from(["uint8", "uint8-few", "float32", "float64", "dyadic"]))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    if kind == "uint8":
        a = rng.integers(0, 256, (h, w)).astype(np.uint8)
        b = rng.integers(0, 256, (h, w)).astype(np.uint8)
    elif kind == "uint8-few":            # few levels: many exact ties
        a = (rng.integers(0, 3, (h, w)) * 100).astype(np.uint8)
        b = (rng.integers(0, 3, (h, w)) * 100).astype(np.uint8)
    elif kind == "dyadic":               # floats whose sums are exact in any order
        a = rng.integers(-64, 64, (h, w)) / 8.0
        b = rng.integers(-64, 64, (h, w)) / 8.0
    else:
        a = rng.normal(0, 50, (h, w)).astype(kind)
        b = rng.normal(0, 50, (h, w)).astype(kind)
    if draw(st.booleans()):              # B partly a shifted copy of A: a real optimum
        dr, dc = draw(st.integers(-3, 3)), draw(st.integers(-3, 3))
        b = np.roll(a, (dr, dc), axis=(0, 1)).copy()
    k = draw(st.integers(0, 5))
    origins = np.stack([rng.integers(0, h - m + 1, k), rng.integers(0, w - n + 1, k)], 1)
    radius = draw(st.one_of(st.none(), st.integers(0, 5)))
    valid_b = None
    if draw(st.booleans()):
        valid_b = rng.random((h, w)) < draw(st.sampled_from([0.3, 0.8, 0.97]))
    return a, b, origins, (m, n), radius, valid_b


def _check_against_reference(result, a, b, origins, block, radius, valid_b):
    disp, sad, count = brute_force(a, b, origins, block, radius=radius, valid_b=valid_b)
    np.testing.assert_array_equal(result.n_candidates, count)
    np.testing.assert_array_equal(result.valid, count > 0)
    np.testing.assert_array_equal(result.displacement, disp)
    np.testing.assert_array_equal(result.sad, sad)       # exact, inf where no candidate


@settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(search_problems())
def test_full_equals_brute_force_exactly(problem):
    a, b, origins, block, radius, valid_b = problem
    result = search_blocks(a, b, origins, block, radius=radius, method="full", valid_b=valid_b)
    assert isinstance(result, BlockSearch) and result.method == "full"
    assert result.radius == radius
    assert result.displacement.dtype == np.int64 and result.sad.dtype == np.float64
    _check_against_reference(result, a, b, origins, block, radius, valid_b)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(search_problems(max_side=24, max_block=10), st.sampled_from([0, 6, 10**9]),
       st.sampled_from([2, 256]))
def test_fast_equals_brute_force_exactly(problem, fine_bound_min, blocks_per_chunk):
    """The fast path is successive elimination with exact bounds: it is exact as well.

    ``fine_bound_min`` forces the tighter (2x2-tile) bound level on (0) or off;
    ``blocks_per_chunk`` = 2 splits the blocks into several chunks.
    """
    a, b, origins, block, radius, valid_b = problem
    saved = sad_fast._FINE_BOUND_MIN, sad_fast._BLOCKS_PER_CHUNK
    sad_fast._FINE_BOUND_MIN, sad_fast._BLOCKS_PER_CHUNK = fine_bound_min, blocks_per_chunk
    try:
        result = search_blocks(a, b, origins, block, radius=radius, method="fast",
                               valid_b=valid_b)
    finally:
        sad_fast._FINE_BOUND_MIN, sad_fast._BLOCKS_PER_CHUNK = saved
    assert result.method == "fast"
    _check_against_reference(result, a, b, origins, block, radius, valid_b)
    assert (result.n_exact <= result.n_candidates).all()


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 12), st.integers(1, 12), st.integers(1, 5), st.integers(1, 5),
       st.floats(0.0, 1.0), st.integers(0, 2**32 - 1))
def test_candidate_positions_ok_is_all_of_the_window(h, w, m, n, density, seed):
    m, n = min(m, h), min(w, n)
    mask = np.random.default_rng(seed).random((h, w)) < density
    ok = candidate_positions_ok((h, w), (m, n), mask)
    expected = np.array([[mask[r:r + m, c:c + n].all() for c in range(w - n + 1)]
                         for r in range(h - m + 1)]).reshape(h - m + 1, w - n + 1)
    np.testing.assert_array_equal(ok, expected)
    assert candidate_positions_ok((h, w), (m, n)).all()


# --------------------------------------------------------------------------- known answers

def _texture_crop_pair(drow, dcol, shape=(96, 128)):
    """A crop of a real texture and the crop displaced so A's (r, c) is B's (r+drow, c+dcol)."""
    tex = texture("brick", size=400)
    h, w = shape
    y0, x0 = 150, 150
    a = tex[y0:y0 + h, x0:x0 + w]
    b = tex[y0 - drow:y0 - drow + h, x0 - dcol:x0 - dcol + w]
    return np.ascontiguousarray(a), np.ascontiguousarray(b)


@pytest.mark.parametrize("drow, dcol", [(3, -5), (-7, 2), (0, 0), (6, 6), (-11, 4), (2, 13)])
@pytest.mark.parametrize("method", ["full", "fast"])
def test_exhaustive_and_radius_agree_on_a_known_shift(drow, dcol, method):
    a, b = _texture_crop_pair(drow, dcol)
    h, w = a.shape
    origins = np.array([(r, c) for r in range(16, h - 32, 20) for c in range(16, w - 32, 20)])
    inside = ((origins[:, 0] + drow >= 0) & (origins[:, 0] + drow <= h - 16)
              & (origins[:, 1] + dcol >= 0) & (origins[:, 1] + dcol <= w - 16))
    origins = origins[inside]
    assert len(origins) >= 6
    radius = 8
    exhaustive = search_blocks(a, b, origins, (16, 16), radius=None, method=method)
    local = search_blocks(a, b, origins, (16, 16), radius=radius, method=method)
    # The exhaustive search always finds the true shift (SAD 0: a copy of the pixels).
    np.testing.assert_array_equal(exhaustive.displacement, np.tile([drow, dcol], (len(origins), 1)))
    np.testing.assert_array_equal(exhaustive.sad, 0.0)
    assert (exhaustive.n_candidates == (h - 15) * (w - 15)).all()
    if max(abs(drow), abs(dcol)) <= radius:
        np.testing.assert_array_equal(local.displacement, exhaustive.displacement)
        np.testing.assert_array_equal(local.sad, exhaustive.sad)
    else:                     # out of reach of the radius: the local search cannot find it
        assert (local.sad > 0).all()
        assert (np.abs(local.displacement) <= radius).all()


def test_exhaustive_finds_a_far_candidate_when_nothing_is_near():
    """valid_b only in a far corner: the radius search has no candidate, exhaustive has."""
    a, b = _texture_crop_pair(0, 0, shape=(64, 80))
    valid = np.zeros(b.shape, bool)
    valid[40:, 56:] = True
    origins = np.array([[0, 0], [2, 3]])
    for method in ("full", "fast"):
        local = search_blocks(a, b, origins, (8, 8), radius=4, method=method, valid_b=valid)
        assert not local.valid.any() and np.isinf(local.sad).all()
        np.testing.assert_array_equal(local.displacement, 0)
        np.testing.assert_array_equal(local.n_candidates, 0)
        far = search_blocks(a, b, origins, (8, 8), radius=None, method=method, valid_b=valid)
        assert far.valid.all()
        assert (far.matched_origins >= [40, 56]).all()
        _check_against_reference(far, a, b, origins, (8, 8), None, valid)


# --------------------------------------------------------------------------- fast vs full

TEXTURED_STD = 4.0   # the engine's default texture threshold (gray levels of block std)


def _engine_pair(texture_name, angle_deg, shift_px):
    """Warped A, B and the overlap mask, as the engine's subblock stage sees them."""
    pair = make_pair(texture_name, angle_deg=angle_deg, shift_px=shift_px)
    h, w = pair.frame_b.shape
    warped = cv2.warpAffine(pair.frame_a, pair.motion_px, (w, h), flags=cv2.INTER_LINEAR)
    cover = cv2.warpAffine(np.full_like(pair.frame_a, 255), pair.motion_px, (w, h),
                           flags=cv2.INTER_LINEAR)
    mask = cover == 255
    origins = np.array([(r, c) for r in range(0, h - 15, 16) for c in range(0, w - 15, 16)
                        if mask[r:r + 16, c:c + 16].all()])
    return warped, pair.frame_b, mask, origins


@pytest.mark.parametrize("texture_name, angle_deg, shift_px", [
    ("brick", 10.0, (20.0, -10.0)),
    ("gravel", 20.0, (-30.0, 15.0)),
    ("camera", 30.0, (40.0, 30.0)),
    ("coffee", 5.0, (-10.0, -25.0)),
])
def test_fast_picks_the_full_displacement_on_textured_blocks(texture_name, angle_deg, shift_px):
    warped, b, mask, origins = _engine_pair(texture_name, angle_deg, shift_px)
    textured = np.array([warped[r:r + 16, c:c + 16].std() for r, c in origins]) >= TEXTURED_STD
    assert textured.sum() >= 100
    full = search_blocks(warped, b, origins, (16, 16), radius=8, method="full", valid_b=mask)
    fast = search_blocks(warped, b, origins, (16, 16), radius=8, method="fast", valid_b=mask)
    same = (full.displacement == fast.displacement).all(axis=1)
    assert same[textured].mean() >= 0.98
    # The set-up is the engine's: after the true warp, textured blocks barely move.
    assert (np.abs(full.displacement[textured]) <= 1).all(axis=1).mean() >= 0.9
    # ... and the fast path did far less exact work than the 289 candidates per block.
    assert fast.n_exact[textured].mean() < 0.1 * full.n_candidates[textured].mean()


# --------------------------------------------------------------------------- API, bad input

def test_no_blocks_gives_empty_result():
    img = np.zeros((10, 12), np.uint8)
    for origins in (np.zeros((0, 2), np.int64), [], np.zeros((0, 2))):
        for method in ("full", "fast"):
            res = search_blocks(img, img, origins, (3, 3), method=method)
            assert len(res) == 0
            assert res.displacement.shape == (0, 2) and res.displacement.dtype == np.int64
            assert res.sad.shape == (0,) and res.sad.dtype == np.float64
            assert res.valid.shape == (0,) and res.n_candidates.shape == (0,)
            assert res.method == method and res.radius == 8


def test_result_keeps_its_inputs():
    a, b = _texture_crop_pair(2, -1, shape=(40, 40))
    org = np.array([[10, 10], [20, 5]], dtype=np.int32)
    res = search_blocks(a, b, org, (8, 8), radius=3, method="fast")
    assert res.origins.dtype == np.int64
    np.testing.assert_array_equal(res.origins, org)
    assert res.block_shape == (8, 8)
    np.testing.assert_array_equal(res.matched_origins, org + [2, -1])


_IMG = np.zeros((20, 24), np.uint8)
_ORG = np.array([[2, 3]])


@pytest.mark.parametrize("kwargs, message", [
    (dict(image_a=np.zeros((20, 24, 3), np.uint8)), "image_a must be a 2-D"),
    (dict(image_b=np.zeros(20, np.uint8)), "image_b must be a 2-D"),
    (dict(image_a=np.zeros((0, 24), np.uint8)), "image_a is empty"),
    (dict(image_b=np.zeros((20, 25), np.uint8)), "shape"),
    (dict(image_a=np.zeros((20, 24), np.int32)), "dtype int32"),
    (dict(image_b=np.zeros((20, 24), bool)), "dtype bool"),
    (dict(image_a=np.full((20, 24), np.nan)), "NaN"),
    (dict(image_b=np.full((20, 24), np.inf, np.float32)), "infinite"),
    (dict(origins=np.array([[2, 3, 4]])), r"origins must have shape \(K, 2\)"),
    (dict(origins=np.array([[2.5, 3.0]])), "origins must be integers"),
    (dict(origins=np.array([[-1, 3]])), "origins out of range"),
    (dict(origins=np.array([[2, 3], [15, 3]])), r"block 1 at \(row, col\)=\(15, 3\)"),
    (dict(block_shape=(30, 4)), "larger than the images"),
    (dict(block_shape=(0, 4)), "block_shape must be positive"),
    (dict(block_shape=(4,)), "block_shape must be a pair"),
    (dict(block_shape=(4.5, 4)), "block_shape must be two integers"),
    (dict(radius=-1), "radius must be >= 0"),
    (dict(radius=2.5), "radius must be a non-negative integer"),
    (dict(radius=True), "radius must be a non-negative integer"),
    (dict(method="turbo"), "method must be one of"),
    (dict(valid_b=np.ones((20, 24), np.uint8)), "valid_b must be a bool mask"),
    (dict(valid_b=np.ones((20, 23), bool)), "valid_b has shape"),
])
def test_bad_input_names_the_problem(kwargs, message):
    args = dict(image_a=_IMG, image_b=_IMG, origins=_ORG, block_shape=(6, 6))
    opts = {k: kwargs.pop(k) for k in ("radius", "method", "valid_b") if k in kwargs}
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        search_blocks(args["image_a"], args["image_b"], args["origins"], args["block_shape"],
                      **opts)


def test_mixed_dtypes_compare_in_float():
    a, b = _texture_crop_pair(1, 1, shape=(32, 32))
    res = search_blocks(a, b.astype(np.float32), [[8, 8]], (8, 8), radius=2, method="fast")
    ref = search_blocks(a.astype(np.float64), b.astype(np.float64), [[8, 8]], (8, 8),
                        radius=2, method="full")
    np.testing.assert_array_equal(res.displacement, ref.displacement)
    np.testing.assert_array_equal(res.sad, ref.sad)

