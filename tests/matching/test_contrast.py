"""Dark and low-contrast frames (issue 10, part 3): the contrast floor, the blank test and the
adaptive detector threshold; well-lit frames keep their bytes."""

from __future__ import annotations

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from kfcore import MatchParams, compute_features, match, read_frame, sim
from kfcore.camera import relative
from kfcore.io.realdata import CEILING_FRAMES
from kfcore.matching.features import detect_adaptive, gray_spread, normalise_contrast
from kfcore.sim.nuisances import Nuisances, apply_photometric

OFF = MatchParams(contrast_floor=0.0, min_keypoints=0)     # the matching of before issue 10


@pytest.fixture(scope="module")
def tiny_pair():
    """Frames 0 and 8 of the tiny study run: well lit, dim (brightness 0.1) and washed out
    (contrast 0.1), with 1 gray level of noise, and their true relative pose."""
    runs = {"lit": sim.simulate("tiny"),
            "dim": sim.simulate("tiny", nuisances=Nuisances(brightness=0.1, noise_sigma=1.0)),
            "low": sim.simulate("tiny", nuisances=Nuisances(contrast=0.1, noise_sigma=1.0))}
    gt = runs["lit"].groundtruth[["x", "y", "heading"]].to_numpy(float)
    return {k: (r.render(0), r.render(8)) for k, r in runs.items()}, relative(gt[0], gt[8]), \
        runs["lit"].camera


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 255), st.integers(1, 40), st.integers(0, 2**31 - 1))
def test_gray_spread_is_the_inverted_cdf_percentiles(low, width, seed):
    rng = np.random.default_rng(seed)
    img = rng.integers(low, min(255, low + width) + 1, size=(23, 31)).astype(np.uint8)
    lo, hi = gray_spread(img)
    ref = np.percentile(img, [1, 99], method="inverted_cdf")
    assert (lo, hi) == (int(ref[0]), int(ref[1]))


@settings(max_examples=80, deadline=None)
@given(st.integers(12, 80), st.integers(0, 100), st.floats(10.0, 96.0))
def test_stretch_reaches_the_floor_and_is_continuous(spread, low, floor):
    """Below the floor the spread becomes the floor (up to rounding), anchored at the 1st
    percentile; at or above it the image is the same object; the gain tends to 1 at the floor."""
    ramp = np.linspace(low, low + spread, 200 * 30, dtype=np.float32).reshape(200, 30)
    img8 = np.rint(ramp).astype(np.uint8)
    work = img8.astype(np.float32)
    out, out8, c = normalise_contrast(work, img8, floor, 10.0)
    lo, hi = gray_spread(img8)
    assert (c.low, c.high, c.spread) == (lo, hi, hi - lo)
    if c.spread >= floor:
        assert out is work and out8 is img8 and c.gain == 1.0 and not c.applied
    else:
        assert c.gain == pytest.approx(floor / c.spread) and c.applied
        nlo, nhi = gray_spread(out8)
        assert abs(nlo - lo) <= 1 and abs((nhi - nlo) - floor) <= 2.0 + 0.02 * floor
        assert np.allclose(out[img8 == lo], lo)          # the anchor does not move
    # continuity: just below the floor the stretch is just over 1
    if c.spread > 1:
        _, _, just = normalise_contrast(work, img8, c.spread + 0.5, 0.0)
        assert 1.0 < just.gain <= (c.spread + 0.5) / c.spread + 1e-12


def test_blank_and_flat_frames_are_left_alone():
    rng = np.random.default_rng(0)
    black = np.clip(np.rint(rng.normal(0, 1.0, (120, 160))), 0, 255).astype(np.uint8)
    out, out8, c = normalise_contrast(black.astype(np.float32), black, 48.0, 10.0)
    assert c.blank and not c.applied and out8 is black
    flat = np.full((40, 40), 7, np.uint8)
    assert normalise_contrast(flat.astype(np.float32), flat, 48.0, 0.0)[2].gain == 1.0
    # a covered lens gives no keypoints to match (the break code skips such frames)
    f = compute_features(black)
    assert f.contrast.blank and len(f) < MatchParams().min_matches
    assert f.detector_threshold == MatchParams().fast_threshold       # not lowered


def test_well_lit_frames_keep_their_bytes(tiny_pair):
    frames, _, _ = tiny_pair
    for img in frames["lit"]:
        new, old = compute_features(img), compute_features(img, OFF)
        assert new.contrast.gain == 1.0 and new.detector_threshold == 12.0
        np.testing.assert_array_equal(new.image_u8, old.image_u8)
        np.testing.assert_array_equal(new.keypoints, old.keypoints)
        np.testing.assert_array_equal(new.descriptors, old.descriptors)


def test_real_photographs_are_untouched(real_pairs_dir):
    """The six real frames are above the floor and give more than min_keypoints at once: every
    figure of tests/matching/test_real_pairs.py is computed on the same bytes as before."""
    for n in CEILING_FRAMES:
        frame = read_frame(real_pairs_dir / f"{n}.png")
        new, old = compute_features(frame), compute_features(frame, OFF)
        assert not new.contrast.applied and new.contrast.spread >= 90
        assert len(new) >= MatchParams().min_keypoints
        np.testing.assert_array_equal(new.descriptors, old.descriptors)


@pytest.mark.parametrize("kind", ["dim", "low"])
def test_dim_and_washed_out_pairs_now_link(tiny_pair, kind):
    """Before: too few features / matches, S = 0. Now: S > 0 and the true relative pose."""
    frames, truth, camera = tiny_pair
    a, b = frames[kind]
    before = match(a, b, camera, OFF)
    after = match(a, b, camera)
    assert before.similarity == 0.0 and before.reason
    fa = after.features_a
    assert fa.contrast.applied and fa.contrast.spread < 30
    assert after.reason is None and after.similarity > 10
    err = np.asarray(after.relative_pose) - truth
    assert math.hypot(err[0], err[1]) < 0.03 and abs(math.degrees(err[2])) < 1.0


def test_adaptive_threshold_lowers_only_when_short():
    rng = np.random.default_rng(3)
    img = np.clip(rng.normal(128, 3, (240, 320)), 0, 255).astype(np.uint8)
    p = MatchParams(min_keypoints=200)
    kps, _, t = detect_adaptive(img, p)
    kps0, _, t0 = detect_adaptive(img, p.replace(min_keypoints=0))
    assert t0 == 12.0 and t < 12.0 and len(kps) > len(kps0)
    assert detect_adaptive(img, p, lower=False)[2] == 12.0
    s = MatchParams(feature_type="sift", min_keypoints=400)
    kps_s, _, ts = detect_adaptive(img, s)
    assert ts < 0.04 and len(kps_s) >= len(detect_adaptive(img, s.replace(min_keypoints=0))[0])


def test_new_parameters_are_validated_and_round_trip():
    p = MatchParams(contrast_floor=30.0, blank_spread=5.0, min_keypoints=50)
    assert MatchParams.from_dict(p.to_dict()) == p
    assert p.feature_key != MatchParams().feature_key
    for field, bad in (("contrast_floor", -1.0), ("contrast_floor", 300.0),
                       ("blank_spread", float("nan")), ("min_keypoints", 1.5),
                       ("min_keypoints", -1), ("contrast_floor", "x")):
        with pytest.raises(ValueError, match=f"MatchParams.{field}"):
            MatchParams(**{field: bad})
    # cached features of other contrast settings are refused, not silently mixed
    img = np.zeros((64, 64), np.uint8)
    img[16:48, 16:48] = 200
    fa = compute_features(img, p)
    with pytest.raises(ValueError, match="feature"):
        match(None, None, sim.simulate("tiny").camera.scaled(64, 64), MatchParams(),
              features_a=fa, features_b=fa)


def test_dim_and_blackout_nuisances():
    img = np.full((20, 30), 200, np.uint8)
    img[:, :10] = 40
    dim = apply_photometric(img, Nuisances(brightness=0.1), index=0, timestamp=0.0, seed=0)
    assert set(np.unique(dim)) == {4, 20}
    low = apply_photometric(img, Nuisances(contrast=0.25), index=0, timestamp=0.0, seed=0)
    assert set(np.unique(low)) == {106, 146}             # 128 + 0.25 * (40 - 128), ...
    nz = Nuisances(blackout_start_s=2.0, blackout_s=1.0, noise_sigma=0.0)
    assert apply_photometric(img, nz, index=0, timestamp=2.5, seed=0).max() == 0
    assert np.array_equal(apply_photometric(img, nz, index=0, timestamp=3.0, seed=0), img)
    assert not nz.blacked_out(1.99) and nz.blacked_out(2.0)
    for bad in ({"brightness": 0.0}, {"contrast": 5.0}, {"blackout_s": -1.0},
                {"brightness": True}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            Nuisances(**bad)
    # the presets render dim / washed-out frames
    for preset in ("dim-corridor", "low-contrast"):
        frame = sim.simulate(preset).render(0)
        lo, hi = gray_spread(frame)
        assert 10 <= hi - lo < 48, (preset, lo, hi)


@pytest.mark.parametrize("gain", [0.7, 0.5, 0.3])
def test_an_exposure_step_between_two_frames_keeps_s(tiny_pair, gain):
    """B darker than A by ``gain``: before, the SAD minimum moved and S fell (0.7: 142 -> 38,
    0.5: S = 0); with A's blocks at B's exposure S stays within 2 % of the equal-exposure S."""
    frames, truth, camera = tiny_pair
    a, b = frames["lit"]
    dark = np.clip(np.rint(b.astype(np.float64) * gain), 0, 255).astype(np.uint8)
    same = match(a, b, camera)
    before = match(a, dark, camera, MatchParams(exposure_tolerance=None))
    after = match(a, dark, camera)
    assert same.blocks.exposure is None                 # equal exposures: searched as before
    assert before.similarity < 0.3 * same.similarity
    g, _ = after.blocks.exposure
    assert g == pytest.approx(gain, abs=0.03)
    assert after.similarity >= 0.98 * same.similarity
    err = np.asarray(after.relative_pose) - truth
    assert math.hypot(err[0], err[1]) < 0.03


def test_exposure_match_against_a_known_gain():
    from kfcore.matching.subblocks import exposure_match
    rng = np.random.default_rng(1)
    a = rng.integers(20, 200, (60, 80)).astype(np.uint8)
    b = np.clip(np.rint(0.6 * a.astype(float)), 0, 255).astype(np.uint8)    # an exposure step
    mask = np.zeros(a.shape, bool)
    mask[10:50, 10:70] = True
    g, o = exposure_match(a, b, mask)
    assert g == pytest.approx(0.6, abs=0.02) and o == pytest.approx(0, abs=2.0)
    # a gain of the spread that the medians do not share is a change of content, not exposure
    shifted = np.clip(np.rint(0.6 * a.astype(float) + 40), 0, 255).astype(np.uint8)
    assert exposure_match(a, shifted, mask) is None
    assert exposure_match(a, b, np.zeros(a.shape, bool)) is None
    assert exposure_match(np.full(a.shape, 9, np.uint8), b, mask) is None
    assert exposure_match(a, b, mask, tolerance=0.5) is None          # within the tolerance
    unrelated = rng.integers(0, 120, a.shape).astype(np.uint8)       # another picture
    assert exposure_match(a, unrelated, mask) is None


def test_the_wrong_real_fit_gets_no_exposure_match(real_pairs_dir):
    """pg2/pg5 (a wrong fit on the tile grid, the spreads differ by 1.9x): its overlaps do not
    correlate, so its blocks are searched as before (support 0.5 %, not more)."""
    from kfcore.io.realdata import ceiling_pairs_camera
    fa, fb = (compute_features(read_frame(real_pairs_dir / f"{n}.png")) for n in ("pg2", "pg5"))
    res = match(None, None, ceiling_pairs_camera(), MatchParams(), features_a=fa, features_b=fb)
    assert res.similarity == 0.0 and res.blocks.exposure is None and res.trust.support < 0.01
