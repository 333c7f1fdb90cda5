"""Features and descriptor matching (kfcore.matching.features)."""

import numpy as np
import pytest

from kfcore.matching.features import compute_features, match_features
from kfcore.matching.params import MatchParams
from kfcore.sim.synthetic import make_pair


@pytest.fixture(scope="module")
def pair():
    return make_pair("gravel", angle_deg=15.0, shift_px=(30.0, -20.0))


def _true_b(pair, pts_a):
    m = pair.motion_px
    return pts_a @ m[:, :2].T + m[:, 2]


@pytest.mark.parametrize("kind", ["orb", "sift"])
@pytest.mark.parametrize("matcher", ["ratio", "cross_check"])
def test_matches_follow_the_true_motion(pair, kind, matcher):
    params = MatchParams(feature_type=kind, matcher=matcher)
    fa, fb = compute_features(pair.frame_a, params), compute_features(pair.frame_b, params)
    assert 50 <= len(fa) <= params.n_features + 1
    assert fa.keypoints.shape == (len(fa), 2) and fa.descriptors.shape[0] == len(fa)
    assert fa.descriptors.dtype == (np.uint8 if kind == "orb" else np.float32)
    h, w = pair.frame_a.shape
    assert (fa.keypoints >= 0).all() and (fa.keypoints[:, 0] < w).all() and (
        fa.keypoints[:, 1] < h).all()
    fm = match_features(fa, fb, params)
    assert len(fm) >= 20
    assert fm.pairs.shape == (len(fm), 2) and fm.distances.shape == (len(fm),)
    pairs, dist = fm
    assert pairs is fm.pairs and dist is fm.distances
    # every B keypoint used once
    assert len(np.unique(fm.pairs[:, 1])) == len(fm)
    err = np.linalg.norm(_true_b(pair, fa.keypoints[fm.pairs[:, 0]]) - fb.keypoints[fm.pairs[:, 1]],
                         axis=1)
    assert np.mean(err < 3.0) > 0.6


def test_features_keep_the_working_image_and_scale():
    frame = np.kron(make_pair("brick").frame_a, np.ones((4, 4), dtype=np.uint8))  # 1280 x 960
    f = compute_features(frame, MatchParams(working_width=640))
    assert f.image.shape == (480, 640) and f.image.dtype == np.float32
    assert f.scale == pytest.approx(0.5) and f.frame_shape == (960, 1280)
    assert f.feature_key == MatchParams(working_width=640).feature_key


def test_flat_frame_has_no_features_and_no_matches():
    flat = np.full((240, 320), 128, dtype=np.uint8)
    f = compute_features(flat)
    assert len(f) == 0 and f.keypoints.shape == (0, 2)
    g = compute_features(make_pair("brick").frame_a)
    assert len(match_features(f, g)) == 0 and len(match_features(g, f)) == 0


def test_mixed_feature_types_rejected(pair):
    fo = compute_features(pair.frame_a, MatchParams(feature_type="orb"))
    fs = compute_features(pair.frame_a, MatchParams(feature_type="sift"))
    with pytest.raises(ValueError, match="cannot match orb features of A with sift"):
        match_features(fo, fs)


def test_bad_frame_raises_named_error():
    with pytest.raises(ValueError, match="frame Q contains 1 NaN"):
        frame = np.zeros((40, 40))
        frame[3, 3] = np.nan
        compute_features(frame, name="frame Q")
