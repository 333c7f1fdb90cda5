"""Trust checks of a fit (kfcore.matching.trust): ceiling-point spread and block support.

Known answers: a pair whose only matches are bunched in one corner, and a
repeated tile grid seen from two places that share no ceiling, pass every
other stage of the engine (S > 0 with the checks turned off) and get S = 0 with
the reason; good pairs keep their S to the bit.
"""

import math

import cv2
import numpy as np
import pytest

from kfcore import MatchParams, match
from kfcore.camera import Camera
from kfcore.matching import (align_match, block_correlations, ceiling_spread, check_fit_trust,
                             complete_match, prepare_match)
from kfcore.sim.synthetic import CeilingCanvas, make_pair, render_ceiling_view, texture

CHECKS_OFF = MatchParams(min_support=0.0, min_ceiling_spread=0.0)
CAM = Camera.from_fov(320, 240, fov_deg=100.0, ceiling_height=2.5)


# --------------------------------------------------------------------------- spread

def _grid(x0, x1, y0, y1, n=200):
    u, v = np.meshgrid(np.linspace(x0, x1, n), np.linspace(y0, y1, n))
    return np.column_stack([u.ravel(), v.ravel()])


def test_spread_is_one_for_points_covering_the_image_and_half_for_a_quarter_of_it():
    assert ceiling_spread(_grid(0, 639, 0, 479), (480, 640)) == pytest.approx(1.0, abs=0.01)
    assert ceiling_spread(_grid(0, 319, 0, 239), (480, 640)) == pytest.approx(0.5, abs=0.01)
    assert ceiling_spread(_grid(400, 463, 300, 347), (480, 640)) == pytest.approx(0.1, abs=0.01)


def test_spread_of_a_line_one_spot_or_two_points_is_zero():
    line = np.column_stack([np.linspace(0, 600, 50), np.linspace(10, 400, 50)])
    assert ceiling_spread(line, (480, 640)) == pytest.approx(0.0, abs=1e-6)
    assert ceiling_spread(np.full((9, 2), 100.0), (480, 640)) == 0.0
    assert ceiling_spread([[0.0, 0.0], [600.0, 400.0]], (480, 640)) == 0.0


def test_spread_does_not_change_when_the_points_turn_or_move():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 200, (40, 2))
    a = math.radians(37.0)
    turned = pts @ np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]]).T + [55, -9]
    assert ceiling_spread(turned, (240, 320)) == pytest.approx(ceiling_spread(pts, (240, 320)))


@pytest.mark.bad_input
@pytest.mark.parametrize("points, shape, message", [
    (np.zeros((5, 3)), (240, 320), "shape"),
    (np.array([[0.0, np.nan], [1.0, 2.0], [3.0, 4.0]]), (240, 320), "NaN"),
    (np.zeros((5, 2)), (0, 320), "image_shape"),
])
def test_spread_refuses_bad_input_in_one_line(points, shape, message):
    with pytest.raises(ValueError, match=message) as err:
        ceiling_spread(points, shape)
    assert "\n" not in str(err.value)


# --------------------------------------------------------------------------- bunched in a corner

def _smooth_noise(seed, amp=8.0):
    rng = np.random.default_rng(seed)
    noise = cv2.GaussianBlur(rng.normal(0, 1, (240, 320)).astype(np.float32), (0, 0), 2.0)
    return 128 + noise * (amp / noise.std())


def _corner_pair(shared_ceiling: bool):
    """A photo patch in A's top-left corner and, shifted by (4, 6) px, in B's; the rest of
    the frames is low-contrast texture (blocks, but no corners): unrelated texture, or
    (``shared_ceiling``) A's own, shifted with the patch."""
    patch = texture("camera", size=64)[:56, :56].astype(np.float32)
    a = _smooth_noise(10)
    a[8:64, 8:64] = patch
    if shared_ceiling:
        b = np.roll(a, (6, 4), axis=(0, 1))
    else:
        b = _smooth_noise(20)
        b[14:70, 12:68] = patch
    return (np.clip(a, 0, 255).astype(np.uint8), np.clip(b, 0, 255).astype(np.uint8))


def test_a_fit_carried_by_points_bunched_in_one_corner_gets_zero_and_the_reason():
    a, b = _corner_pair(shared_ceiling=False)
    before = match(a, b, CAM, CHECKS_OFF)
    # every other stage passes: the patches are aligned right, a few blocks match
    assert before.similarity > 0 and before.reason is None
    # the content moves by (+4, +6) px: B's centre is seen at (-4, -6) px in A
    assert abs(before.dH_deg) < 1.0 and np.linalg.norm(before.dt_px - [-4.0, -6.0]) < 1.5
    res = match(a, b, CAM)
    assert res.similarity == 0.0
    assert res.reason.startswith("ceiling points bunched in one spot (spread 0.")
    assert "of the overlap's textured blocks" in res.reason
    t = res.trust
    assert t.bunched and t.spread < 0.2 and t.support < MatchParams().min_bunched_support
    assert res.n_correct == before.n_correct and res.correlation == before.correlation  # kept
    assert res.summary()["support"] == pytest.approx(t.support)


def test_bunched_points_are_kept_when_the_blocks_confirm_the_fit():
    a, b = _corner_pair(shared_ceiling=True)
    res = match(a, b, CAM)
    assert res.reason is None and res.similarity > 0 and res.trust.support > 0.9
    assert res.similarity == match(a, b, CAM, CHECKS_OFF).similarity


# --------------------------------------------------------------------------- repeated tile grid

def _tiled_ceiling(n=3000, tile=140, line=4, amp=10.0, blur=4.0, pixels_per_metre=200.0):
    """A tile grid (dark lines every 0.7 m) over smooth texture that differs everywhere."""
    rng = np.random.default_rng(0)
    noise = cv2.GaussianBlur(rng.normal(0, 1, (n, n)).astype(np.float32), (0, 0), blur)
    img = 180 + noise * (amp / noise.std())
    for k in range(0, n, tile):
        img[k:k + line, :] = 90
        img[:, k:k + line] = 90
    return CeilingCanvas(np.clip(img, 0, 255).astype(np.uint8), pixels_per_metre,
                         origin_col=n / 2, origin_row=n / 2)


GRID_CAM = Camera.from_fov(320, 240, fov_deg=50.0, ceiling_height=2.8)   # 2.6 m x 2.0 m view
#: two poses 3.6 m apart (the views share nothing) where the grid crossings fool the
#: ceiling-point search into a fit turned by ~27 deg against the grid
FOOLED = ((2.0236579184835035, -1.161696868964702, 0.04011211531509096),
          (-1.0418723254037188, 0.7332566814698875, 0.588047060029719))


@pytest.fixture(scope="module")
def tiled_ceiling():
    return _tiled_ceiling()


def test_a_repeated_grid_seen_from_two_places_sharing_nothing_gets_zero(tiled_ceiling):
    a, b = (render_ceiling_view(tiled_ceiling, GRID_CAM, p) for p in FOOLED)
    before = match(a, b, GRID_CAM, CHECKS_OFF)
    assert before.similarity > 0                   # blocks of repeated texture let it through
    true_turn = math.degrees(FOOLED[1][2] - FOOLED[0][2])
    assert abs((before.dH_deg - true_turn + 45) % 90 - 45) > 10   # not even turned like the grid
    res = match(a, b, GRID_CAM)
    assert res.similarity == 0.0 and res.reason.startswith("rotation supported by 0.")
    assert res.trust.n_supporting < 0.06 * res.trust.n_textured


def test_no_two_far_apart_views_of_the_grid_score(tiled_ceiling):
    rng = np.random.default_rng(11)
    for _ in range(6):
        pa = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi))
        pb = (pa[0] + rng.choice([-1, 1]) * rng.uniform(3.4, 4.5),
              pa[1] + rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi))
        res = match(render_ceiling_view(tiled_ceiling, GRID_CAM, pa),
                    render_ceiling_view(tiled_ceiling, GRID_CAM, pb), GRID_CAM)
        assert res.similarity == 0.0, (pa, pb, res.reason)


# --------------------------------------------------------------------------- good pairs untouched

@pytest.mark.parametrize("tex, angle, shift", [("brick", 30.0, (106.0, 0.0)),
                                               ("gravel", -25.0, (50.0, -80.0)),
                                               ("camera", 17.5, (33.3, 21.7)),
                                               ("coffee", 3.0, (-8.0, 5.0))])
def test_good_pairs_keep_their_similarity_exactly(tex, angle, shift):
    pair = make_pair(tex, angle_deg=angle, shift_px=shift)
    res = match(pair.frame_a, pair.frame_b, pair.camera)
    off = match(pair.frame_a, pair.frame_b, pair.camera, CHECKS_OFF)
    assert res.reason is None and res.similarity == off.similarity > 0
    assert res.trust.support > 0.5 and not res.trust.bunched


def test_the_localizer_path_gives_the_same_verdict():
    a, b = _corner_pair(shared_ceiling=False)
    direct = match(a, b, CAM)
    staged = complete_match(prepare_match(a, b, CAM))
    assert staged.reason == direct.reason and staged.similarity == 0.0
    # abandoned early or completed, an S that the checks set to 0 never beats a positive one
    prep = align_match(a, b, CAM)
    assert complete_match(prep, must_reach=1.0) in (None, prep.result)
    assert prep.result.similarity == 0.0


# --------------------------------------------------------------------------- the rule itself

def test_check_fit_trust_rules_and_reasons():
    pair = make_pair("gravel", angle_deg=8.0, shift_px=(24.0, -12.0))
    res = match(pair.frame_a, pair.frame_b, pair.camera)
    pts = res.points_b[res.ceiling.kept]
    wa, b8 = res.overlap.warped_a, res.features_b.image_u8
    args = dict(support_correlation=0.8)
    ok = check_fit_trust(pts, res.blocks, wa, b8, min_support=0.0, min_ceiling_spread=0.0,
                         min_bunched_support=0.0, **args)
    assert ok.trusted and ok.reason is None
    assert ok.n_supporting <= ok.n_matched == res.n_correct <= ok.n_textured
    assert ok.support == pytest.approx(ok.n_supporting / ok.n_textured)
    weak = check_fit_trust(pts, res.blocks, wa, b8, min_support=0.5, min_ceiling_spread=0.0,
                           min_bunched_support=0.0, support_correlation=1.0)
    assert weak.reason.startswith("rotation supported by ") and weak.reason.endswith(
        "fewer than 50 %") and not weak.bunched and weak.n_supporting < ok.n_supporting
    need = ok.support + 1e-9
    bunched = check_fit_trust(pts, res.blocks, wa, b8, min_support=0.0, min_ceiling_spread=1.5,
                              min_bunched_support=need, **args)
    assert bunched.bunched and bunched.reason.startswith("ceiling points bunched in one spot")
    # bunched but confirmed (support not below the bar): kept
    assert check_fit_trust(pts, res.blocks, wa, b8, min_support=0.0, min_ceiling_spread=1.5,
                           min_bunched_support=ok.support, **args).trusted
    corr = block_correlations(res.blocks, wa, b8)
    assert corr.shape == (res.n_correct,) and np.all(np.abs(corr) <= 1 + 1e-12)
    assert int((corr >= 0.8).sum()) == ok.n_supporting


def test_new_parameters_round_trip_and_old_records_take_the_defaults():
    p = MatchParams(min_support=0.1, support_correlation=0.7, min_ceiling_spread=0.3,
                    min_bunched_support=0.2)
    assert MatchParams.from_dict(p.to_dict()) == p
    old = {k: v for k, v in MatchParams().to_dict().items()
           if k not in ("min_support", "support_correlation", "min_ceiling_spread",
                        "min_bunched_support")}
    assert MatchParams.from_dict(old) == MatchParams()


@pytest.mark.bad_input
@pytest.mark.parametrize("field, value", [("min_support", -0.1), ("min_support", 1.5),
                                          ("support_correlation", 2.0),
                                          ("min_ceiling_spread", float("nan")),
                                          ("min_bunched_support", "high")])
def test_bad_trust_parameters_are_refused_in_one_line(field, value):
    with pytest.raises(ValueError, match=f"MatchParams.{field}") as err:
        MatchParams(**{field: value})
    assert "\n" not in str(err.value)
