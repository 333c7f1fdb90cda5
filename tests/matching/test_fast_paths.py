"""The speed-ups keep the results exact: staged match, the S bound, array knn matching."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kfcore import MatchParams, compute_features, match
from kfcore.matching.ceiling_points import _weights, find_ceiling_points, isotropic_offsets
from kfcore.matching.features import match_features
from kfcore.matching.match import PreparedMatch, complete_match, prepare_match
from kfcore.matching.overlap import extract_overlap
from kfcore.matching.subblocks import rebuild_subblocks, searchable_blocks
from kfcore.sim.synthetic import make_pair

PAIRS = [("brick", 10.0, (30.0, -20.0)), ("gravel", -25.0, (50.0, -80.0)),
         ("camera", 17.5, (33.3, 21.7)), ("brick", 0.0, (150.0, 110.0)),
         ("grass", 30.0, (-90.0, 60.0))]


def _reference_ratio_matches(fa, fb, ratio):
    """The former implementation: BFMatcher.knnMatch and DMatch objects."""
    norm = cv2.NORM_HAMMING if fa.feature_type == "orb" else cv2.NORM_L2
    knn = cv2.BFMatcher(norm).knnMatch(fa.descriptors, fb.descriptors, k=2)
    arr = np.array([(m[0].queryIdx, m[0].trainIdx, m[0].distance, m[1].distance)
                    for m in knn if len(m) == 2], dtype=np.float64).reshape(-1, 4)
    arr = arr[arr[:, 2] < ratio * arr[:, 3]]
    arr = arr[np.lexsort((arr[:, 2], arr[:, 1]))]
    first = np.ones(len(arr), dtype=bool)
    first[1:] = arr[1:, 1] != arr[:-1, 1]
    arr = arr[first]
    arr = arr[np.argsort(arr[:, 0], kind="stable")]
    return arr[:, :2].astype(np.int64), arr[:, 2]


@pytest.mark.parametrize("feature_type", ["orb", "sift"])
@pytest.mark.parametrize("tex, angle, shift", PAIRS[:3])
def test_array_knn_equals_bfmatcher_knnmatch(feature_type, tex, angle, shift):
    params = MatchParams(feature_type=feature_type)
    pair = make_pair(tex, angle_deg=angle, shift_px=shift)
    fa, fb = compute_features(pair.frame_a, params), compute_features(pair.frame_b, params)
    fm = match_features(fa, fb, params)
    pairs, dist = _reference_ratio_matches(fa, fb, params.ratio)
    assert len(fm) > 20
    np.testing.assert_array_equal(fm.pairs, pairs)
    np.testing.assert_array_equal(fm.distances, dist)


@pytest.mark.parametrize("tex, angle, shift", PAIRS)
def test_prepare_then_complete_is_match(tex, angle, shift):
    pair = make_pair(tex, angle_deg=angle, shift_px=shift)
    params = MatchParams()
    fa, fb = compute_features(pair.frame_a, params), compute_features(pair.frame_b, params)
    ref = match(None, None, pair.camera, params, features_a=fa, features_b=fb)
    prep = prepare_match(None, None, pair.camera, params, features_a=fa, features_b=fb)
    assert isinstance(prep, PreparedMatch) and prep.result.blocks is None
    res = complete_match(prep)
    assert res.similarity == ref.similarity and res.reason == ref.reason
    assert res.n_correct == ref.n_correct and res.correlation == ref.correlation
    if ref.blocks is not None:
        np.testing.assert_array_equal(res.blocks.displacement, ref.blocks.displacement)
        np.testing.assert_array_equal(res.blocks.status, ref.blocks.status)
        np.testing.assert_array_equal(res.rebuilt_a, ref.rebuilt_a)
    # the bound holds: S <= N_k <= blocks searched
    assert res.similarity <= res.n_correct <= prep.upper_bound
    if ref.blocks is not None:
        assert prep.upper_bound == float((ref.blocks.excluded_reason == "").sum()
                                         + (ref.blocks.excluded_reason == "no candidate").sum())
    # completing twice returns the same object unchanged
    assert complete_match(prep) is res


def test_disjoint_frames_have_a_zero_bound():
    a = make_pair("brick", angle_deg=0.0, shift_px=(0.0, 0.0)).frame_a
    b = make_pair("coffee", angle_deg=0.0, shift_px=(0.0, 0.0)).frame_a
    cam = make_pair("brick").camera
    prep = prepare_match(a, b, cam)
    assert prep.result.reason is not None and prep.upper_bound == 0.0
    assert complete_match(prep).similarity == 0.0


def test_searchable_blocks_match_the_rebuild():
    pair = make_pair("gravel", angle_deg=12.0, shift_px=(-40.0, 25.0))
    res = match(pair.frame_a, pair.frame_b, pair.camera)
    sb = searchable_blocks(res.overlap, block_shape=(16, 16), texture_threshold=4.0)
    np.testing.assert_array_equal(sb.inside, res.blocks.inside)
    np.testing.assert_array_equal(sb.texture, res.blocks.texture)
    assert sb.n_todo >= res.blocks.searched.sum() >= res.n_correct
    b8 = res.features_b.image_u8
    again, rebuilt, _ = rebuild_subblocks(res.overlap, b8, searchable=sb)
    np.testing.assert_array_equal(again.displacement, res.blocks.displacement)
    np.testing.assert_array_equal(rebuilt, res.rebuilt_a)
    other = extract_overlap(b8, b8, np.array([[1.0, 0, 0], [0, 1.0, 0]]))
    wrong = searchable_blocks(other, block_shape=(8, 8))
    with pytest.raises(ValueError, match="blocks"):
        rebuild_subblocks(res.overlap, b8, searchable=wrong)
    with pytest.raises(ValueError, match="PreparedMatch"):
        complete_match(res)


def _reference_ceiling(pa, pb, camera, tolerance_px=3.0, tolerance_rel=0.02, n_seeds=4):
    """The former consensus search: (M, M, 2) tensors, column updates of the greedy keys."""
    def dist(q):
        diff = q[:, None, :] - q[None, :, :]
        return np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))

    qa, qb = isotropic_offsets(pa, camera), isotropic_offsets(pb, camera)
    da = dist(qa)
    e = np.abs(da - dist(qb))
    consistent = e <= tolerance_px + tolerance_rel * da
    degree = consistent.sum(axis=1)
    weight = _weights(consistent, e)
    best, best_key, best_seed = None, None, -1
    for s in np.argsort(-degree, kind="stable")[:min(n_seeds, len(pa))]:
        if best is not None and degree[s] < best.sum():
            continue
        members = consistent[s].copy()
        key = weight[:, members].sum(axis=1)
        key[~members] = -np.inf
        while True:
            worst = int(np.argmax(key))
            if key[worst] < 1.0:
                break
            members[worst] = False
            key -= weight[:, worst]
            key[worst] = -np.inf
        k = (int(members.sum()), -float(e[np.ix_(members, members)].sum()))
        if best_key is None or k > best_key:
            best, best_key, best_seed = members, k, int(s)
    return best, e, best_seed


@settings(max_examples=40, deadline=None)
@given(m=st.integers(2, 300), share=st.floats(0.0, 0.6), seed=st.integers(0, 2**31 - 1),
       angle=st.floats(-3.1, 3.1))
def test_ceiling_points_equal_the_former_search(m, share, seed, angle):
    cam = make_pair("brick").camera
    rng = np.random.default_rng(seed)
    pa = rng.uniform(0, [320, 240], size=(m, 2))
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    pb = (pa - cam.principal_point) @ rot.T + cam.principal_point + rng.uniform(-40, 40, 2)
    pb += rng.normal(0, 0.8, (m, 2))
    wall = rng.random(m) < share
    pb[wall] = (pb[wall] - cam.principal_point) * 1.3 + cam.principal_point
    got = find_ceiling_points(pa, pb, cam)
    kept, e, best_seed = _reference_ceiling(pa, pb, cam)
    np.testing.assert_array_equal(got.kept, kept)
    np.testing.assert_array_equal(got.disagreement, e)
    assert got.seed == best_seed
