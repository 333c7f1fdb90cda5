"""The whole engine on known answers, S = 0 cases, caching and bad input."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kfcore import MatchParams, compute_features, match
from kfcore.camera import Camera
from kfcore.sim.synthetic import CeilingCanvas, make_pair

CASES = [("brick", 30.0, (106.0, 0.0)), ("brick", -30.0, (0.0, 80.0)),
         ("brick", 12.0, (-60.0, 40.0)), ("gravel", 30.0, (-106.0, 0.0)),
         ("gravel", -25.0, (50.0, -80.0)), ("gravel", 0.0, (106.0, 80.0)),
         ("camera", 30.0, (0.0, -80.0)), ("camera", -30.0, (-106.0, 0.0)),
         ("camera", 17.5, (33.3, 21.7))]


@pytest.mark.parametrize("tex, angle, shift", CASES)
def test_known_motion_recovered(tex, angle, shift):
    pair = make_pair(tex, angle_deg=angle, shift_px=shift)
    res = match(pair.frame_a, pair.frame_b, pair.camera)
    assert res.reason is None and res.similarity > 0
    assert abs(res.dH_deg - angle) < 0.5
    assert np.linalg.norm(res.dt_px - np.array(shift)) < 1.0
    assert np.allclose(res.dt_m, pair.relative_pose[:2], atol=1.0 / 53.0)
    # intermediates are all there and consistent
    assert res.ceiling.kept.shape == (res.n_matches,)
    assert res.fit.n_points == res.n_ceiling_points >= 6
    assert res.overlap.warped_a.shape == pair.frame_b.shape
    assert res.blocks.n_matched == res.n_correct
    assert res.similarity == pytest.approx(res.n_correct * res.correlation)
    assert res.rebuilt_a.shape == pair.frame_b.shape and res.rebuilt_mask.any()


_CANVASES = {}


@settings(max_examples=24, deadline=None, derandomize=True)
@given(st.sampled_from(["brick", "gravel", "camera"]), st.floats(-30, 30),
       st.floats(-106, 106), st.floats(-80, 80))
def test_any_motion_up_to_30_deg_and_a_third_of_the_frame(tex, angle, du, dv):
    """Property: every rotation up to 30 deg with every shift up to a third of the frame."""
    if tex not in _CANVASES:
        _CANVASES[tex] = CeilingCanvas.tiled(tex)
    pair = make_pair(tex, angle_deg=angle, shift_px=(du, dv), canvas=_CANVASES[tex])
    res = match(pair.frame_a, pair.frame_b, pair.camera)
    assert abs(res.dH_deg - angle) < 0.5 and np.linalg.norm(res.dt_px - [du, dv]) < 1.0


def test_exhaustive_and_full_agree_with_the_default_on_a_pair():
    pair = make_pair("gravel", angle_deg=8.0, shift_px=(24.0, -12.0))
    base = match(pair.frame_a, pair.frame_b, pair.camera)
    full = match(pair.frame_a, pair.frame_b, pair.camera, MatchParams(sad_method="full"))
    assert abs(full.n_correct - base.n_correct) <= 0.02 * base.n_correct
    ex = match(pair.frame_a, pair.frame_b, pair.camera,
               MatchParams(search_radius=None, working_width=None, block_shape=(32, 32)))
    assert ex.similarity > 0 and abs(ex.dH_deg - 8.0) < 0.5


def test_cached_features_give_the_same_result():
    pair = make_pair("brick", angle_deg=10.0, shift_px=(20.0, 10.0))
    params = MatchParams()
    fa, fb = compute_features(pair.frame_a, params), compute_features(pair.frame_b, params)
    direct = match(pair.frame_a, pair.frame_b, pair.camera, params)
    cached = match(None, None, pair.camera, params, features_a=fa, features_b=fb)
    assert cached.similarity == direct.similarity and cached.n_correct == direct.n_correct
    assert cached.features_a is fa


def test_max_matches_caps_the_ceiling_search():
    pair = make_pair("gravel", angle_deg=3.0, shift_px=(5.0, 5.0))
    res = match(pair.frame_a, pair.frame_b, pair.camera, MatchParams(max_matches=40))
    assert res.n_matches == 40 and res.ceiling.kept.shape == (40,)
    full = match(pair.frame_a, pair.frame_b, pair.camera)
    assert full.n_matches > 40
    assert res.match_distances.max() <= np.sort(full.match_distances)[39]
    assert abs(res.dH_deg - 3.0) < 0.5


def test_colour_and_float_frames_match_like_gray():
    pair = make_pair("gravel", angle_deg=5.0, shift_px=(10.0, 5.0))
    gray = match(pair.frame_a, pair.frame_b, pair.camera)
    colour = match(np.dstack([pair.frame_a] * 3), pair.frame_b / 255.0, pair.camera)
    assert colour.n_correct == pytest.approx(gray.n_correct, rel=0.05)
    assert abs(colour.dH_deg - gray.dH_deg) < 0.2


def test_large_frames_use_the_working_scale():
    big_cam = Camera.from_fov(1280, 960, ceiling_height=2.5)
    pair = make_pair("gravel", angle_deg=-12.0, shift_px=(120.0, 80.0), camera=big_cam)
    res = match(pair.frame_a, pair.frame_b, big_cam, MatchParams(working_width=320))
    assert res.working_camera.width == 320 and res.features_a.image.shape == (240, 320)
    assert abs(res.dH_deg + 12.0) < 0.5
    assert np.linalg.norm(res.dt_px - [120.0, 80.0]) < 4.0  # 1 working px = 4 frame px


def test_nothing_in_common_gives_zero_and_a_reason():
    pair = make_pair("brick")
    flat = np.full_like(pair.frame_a, 90)
    res = match(flat, pair.frame_b, pair.camera)
    assert res.similarity == 0 and res.reason.startswith("no features in frame A")
    noise_a = np.random.default_rng(0).integers(0, 256, pair.frame_a.shape, dtype=np.uint8)
    noise_b = np.random.default_rng(1).integers(0, 256, pair.frame_a.shape, dtype=np.uint8)
    res = match(noise_a, noise_b, pair.camera)
    assert res.similarity == 0 and res.reason is not None and res.fit is None
    other = make_pair("coffee", shift_px=(40.0, 0.0))
    res = match(make_pair("gravel").frame_a, other.frame_b, other.camera)
    assert res.similarity == 0 and res.reason
    assert math.isnan(res.dH_deg) and np.isnan(res.dt_px).all()
    assert res.summary()["similarity"] == 0.0


def test_bad_inputs_raise_documented_errors():
    pair = make_pair("brick")
    cam = pair.camera
    with pytest.raises(ValueError, match="frame B is 300 x 240 pixels but the camera is 320 x 240"):
        match(pair.frame_a, pair.frame_b[:, :300], cam)
    with pytest.raises(ValueError, match="frame A contains"):
        bad = pair.frame_a.astype(float)
        bad[0, 0] = np.nan
        match(bad, pair.frame_b, cam)
    with pytest.raises(ValueError, match="frame A must be 2-D"):
        match(np.zeros((2, 240, 320, 3)), pair.frame_b, cam)
    with pytest.raises(ValueError, match="camera must be a kfcore.Camera"):
        match(pair.frame_a, pair.frame_b, "cam.yaml")
    with pytest.raises(ValueError, match="params must be a kfcore.MatchParams"):
        match(pair.frame_a, pair.frame_b, cam, {"n_features": 10})
    orb = compute_features(pair.frame_a)
    with pytest.raises(ValueError, match="cached features of frame A were computed with"):
        match(None, pair.frame_b, cam, MatchParams(feature_type="sift"), features_a=orb)
    with pytest.raises(ValueError, match="frame B is None"):
        match(pair.frame_a, None, cam)


def test_params_validation_and_round_trip():
    p = MatchParams(search_radius=None, block_shape=[8, 12])
    assert p.block_shape == (8, 12)
    assert MatchParams.from_dict(p.to_dict()) == p
    assert p.replace(ratio=0.7).ratio == 0.7
    for bad, words in [(dict(feature_type="surf"), "feature_type"), (dict(ratio=0.0), "ratio"),
                       (dict(block_shape=(16,)), "block_shape"), (dict(search_radius=-1),
                                                                   "search_radius"),
                       (dict(n_features=2.5), "n_features"), (dict(sad_method="x"), "sad_method"),
                       (dict(min_overlap=2.0), "min_overlap"),
                       (dict(mismatch_dx_px=float("nan")), "mismatch_dx_px")]:
        with pytest.raises(ValueError, match=words):
            MatchParams(**bad)
    with pytest.raises(ValueError, match="unknown MatchParams field"):
        p.replace(radius=3)
    with pytest.raises(ValueError, match="unknown MatchParams field"):
        MatchParams.from_dict({"colour": 1})


@settings(max_examples=25, deadline=None, derandomize=True)
@given(st.integers(16, 90), st.integers(16, 90), st.integers(0, 10_000),
       st.sampled_from(["noise", "flat", "ramp", "shifted"]))
def test_never_raises_on_valid_frames(h, w, seed, kind):
    """Whatever valid frames come in, the result is S >= 0, with a reason when S == 0."""
    rng = np.random.default_rng(seed)
    cam = Camera.from_fov(w, h)
    if kind == "noise":
        a, b = (rng.integers(0, 256, (h, w), dtype=np.uint8) for _ in range(2))
    elif kind == "flat":
        a = b = np.full((h, w), int(rng.integers(0, 256)), np.uint8)
    elif kind == "ramp":
        a = np.tile(np.linspace(0, 255, w), (h, 1)).astype(np.uint8)
        b = a.T.copy() if h == w else a[::-1].copy()
    else:
        big = make_pair("gravel").frame_a
        a, b = big[:h, :w], big[3:3 + h, 5:5 + w]
    res = match(a, b, cam, MatchParams(block_shape=(8, 8), min_matches=4))
    assert res.similarity >= 0
    assert (res.similarity > 0) == (res.reason is None)
