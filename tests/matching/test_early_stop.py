"""Localization's shortcuts stay exact: block searches in parts, the geometric bound before
the overlap, and the subblock search abandoned once ``S`` cannot reach a given value."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kfcore import MatchParams, compute_features, match
from kfcore.matching.match import align_match, complete_match, prepare_match, prepare_overlap
from kfcore.matching.overlap import blocks_possibly_inside, extract_overlap
from kfcore.matching.sad import BlockSearcher, search_blocks
from kfcore.matching.subblocks import block_grid, rebuild_subblocks, searchable_blocks
from kfcore.sim.synthetic import make_pair

PAIRS = [("brick", 10.0, (30.0, -20.0)), ("gravel", -25.0, (50.0, -80.0)),
         ("camera", 17.5, (33.3, 21.7)), ("brick", 0.0, (150.0, 110.0)),
         ("grass", 30.0, (-90.0, 60.0))]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), method=st.sampled_from(["fast", "full"]),
       radius=st.sampled_from([0, 2, 5, None]), n_parts=st.integers(1, 5),
       masked=st.booleans())
def test_searching_in_parts_equals_one_search(seed, method, radius, n_parts, masked):
    rng = np.random.default_rng(seed)
    h, w, block = 40, 48, (6, 8)
    a = rng.integers(0, 256, (h, w)).astype(np.uint8)
    b = np.roll(a, (int(rng.integers(-3, 4)), int(rng.integers(-3, 4))), axis=(0, 1))
    b = np.clip(b.astype(int) + rng.integers(-20, 21, b.shape), 0, 255).astype(np.uint8)
    valid = rng.random((h, w)) > 0.1 if masked else None
    k = int(rng.integers(1, 30))
    org = np.column_stack([rng.integers(0, h - block[0] + 1, k),
                           rng.integers(0, w - block[1] + 1, k)])
    whole = search_blocks(a, b, org, block, radius=radius, method=method, valid_b=valid)
    searcher = BlockSearcher(a, b, block, radius=radius, method=method, valid_b=valid)
    parts = np.array_split(rng.permutation(k), n_parts)
    disp = np.zeros((k, 2), np.int64)
    sad = np.zeros(k)
    for part in parts:
        found = searcher.search(org[part])
        disp[part], sad[part] = found.displacement, found.sad
    np.testing.assert_array_equal(disp, whole.displacement)
    np.testing.assert_array_equal(sad, whole.sad)


def _overlap_of(tex, angle, shift):
    pair = make_pair(tex, angle_deg=angle, shift_px=shift)
    return pair, extract_overlap(pair.frame_a, pair.frame_b, pair.motion_px)


@pytest.mark.parametrize("tex, angle, shift", PAIRS)
def test_rebuild_with_a_stop_that_never_fires_is_the_plain_rebuild(tex, angle, shift):
    pair, ov = _overlap_of(tex, angle, shift)
    plain = rebuild_subblocks(ov, pair.frame_b)
    asked = []

    def never(done, disp, valid):
        asked.append(done.size)
        assert disp.shape == (done.size, 2) and valid.shape == (done.size,)
        return False

    staged = rebuild_subblocks(ov, pair.frame_b, stop=never, stop_after=(3, 40, 41, 10**6))
    for x, y in zip(plain[0].__dict__.values(), staged[0].__dict__.values()):
        if isinstance(x, np.ndarray):
            np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(plain[1], staged[1])
    np.testing.assert_array_equal(plain[2], staged[2])
    n_todo = searchable_blocks(ov).n_todo
    assert asked == [c for c in (3, 40, 41) if c < n_todo]


def test_rebuild_stops_when_asked():
    pair, ov = _overlap_of("brick", 10.0, (30.0, -20.0))
    assert rebuild_subblocks(ov, pair.frame_b, stop=lambda *a: True, stop_after=(5,)) is None
    with pytest.raises(ValueError, match="stop must be callable"):
        rebuild_subblocks(ov, pair.frame_b, stop=3)
    with pytest.raises(ValueError, match="stop_after"):
        rebuild_subblocks(ov, pair.frame_b, stop=lambda *a: False, stop_after=("x",))


@settings(max_examples=60, deadline=None)
@given(angle=st.floats(-180, 180), du=st.floats(-300, 300), dv=st.floats(-250, 250))
def test_geometric_bound_covers_every_block_inside_the_overlap(angle, du, dv):
    c, s = np.cos(np.radians(angle)), np.sin(np.radians(angle))
    matrix = np.array([[c, -s, du], [s, c, dv]])
    shape = (240, 320)
    img = np.random.default_rng(0).integers(0, 256, shape).astype(np.uint8)
    ov = extract_overlap(img, img, matrix)
    inside = searchable_blocks(ov).inside
    origins, _ = block_grid(shape, (16, 16))
    maybe = blocks_possibly_inside(matrix, shape, origins, (16, 16))
    assert not (inside & ~maybe).any()


@pytest.mark.parametrize("du, dv", [(0, 0), (37, -20), (-100, 64), (5, 200)])
def test_geometric_bound_is_exact_for_whole_pixel_shifts(du, dv):
    matrix = np.array([[1.0, 0.0, du], [0.0, 1.0, dv]])
    shape = (240, 320)
    img = np.random.default_rng(0).integers(0, 256, shape).astype(np.uint8)
    inside = searchable_blocks(extract_overlap(img, img, matrix)).inside
    origins, _ = block_grid(shape, (16, 16))
    np.testing.assert_array_equal(blocks_possibly_inside(matrix, shape, origins, (16, 16)),
                                  inside)


@pytest.mark.parametrize("tex, angle, shift", PAIRS)
def test_bounds_hold_in_order(tex, angle, shift):
    params = MatchParams()
    pair = make_pair(tex, angle_deg=angle, shift_px=shift)
    fa, fb = compute_features(pair.frame_a, params), compute_features(pair.frame_b, params)
    s = match(None, None, pair.camera, params, features_a=fa, features_b=fb).similarity
    prep = align_match(None, None, pair.camera, params, features_a=fa, features_b=fb)
    geometric = prep.upper_bound
    prepare_overlap(prep)
    assert s <= prep.upper_bound <= geometric


@pytest.mark.parametrize("tex, angle, shift", PAIRS)
def test_must_reach_gives_the_full_result_or_proves_s_is_below(tex, angle, shift):
    params = MatchParams()
    pair = make_pair(tex, angle_deg=angle, shift_px=shift)
    fa, fb = compute_features(pair.frame_a, params), compute_features(pair.frame_b, params)
    full = match(None, None, pair.camera, params, features_a=fa, features_b=fb)
    s = full.similarity
    assert s > 0
    n_todo = prepare_match(None, None, pair.camera, params, features_a=fa,
                           features_b=fb).upper_bound
    abandoned = 0
    for target in (0.5 * s, s, s * (1 + 1e-12), 0.5 * (s + n_todo), n_todo, n_todo + 1):
        prep = prepare_match(None, None, pair.camera, params, features_a=fa, features_b=fb)
        res = complete_match(prep, must_reach=target)
        if res is None:
            abandoned += 1
            assert s < target
            assert s <= prep.upper_bound < target
        else:
            assert res.similarity == s and res.n_correct == full.n_correct
            np.testing.assert_array_equal(res.blocks.displacement, full.blocks.displacement)
    # the targets above what the blocks could give are given up on before the end
    assert abandoned >= 1


def test_must_reach_gives_up_on_a_wrong_alignment_early():
    """A pair whose overlap is scrambled: most blocks mismatch, the search stops early."""
    params = MatchParams()
    pair = make_pair("brick", angle_deg=5.0, shift_px=(10.0, 5.0))
    fa, fb = compute_features(pair.frame_a, params), compute_features(pair.frame_b, params)
    prep = prepare_match(None, None, pair.camera, params, features_a=fa, features_b=fb)
    n_todo = prep.upper_bound
    # B replaced by noise with the same features: the overlap is there, the blocks do not match
    noise = np.random.default_rng(1).integers(0, 256, fb.image_u8.shape).astype(np.uint8)
    prep.result.features_b = dataclasses.replace(fb, image_u8=noise)
    res = complete_match(prep, must_reach=0.5 * n_todo)
    assert res is None
    assert prep.upper_bound < 0.5 * n_todo
