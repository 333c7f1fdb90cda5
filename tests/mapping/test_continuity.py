"""The continuity check of a keyframe window (kfcore.mapping.continuity): known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from kfcore.mapping.continuity import CHECK_VERIFIED, check_continuity
from kfcore.mapping.keyframe_selection import select_next_keyframe
from kfcore.mapping.params import LinkCheckParams


def _straight_path(n, step=0.08):
    """Relative poses of frames moving ``step`` m per frame along x from the keyframe."""
    return [np.array([step * (j + 1), 0.0, 0.0]) for j in range(n)]


def test_a_smooth_path_is_continuous_everywhere():
    poses = _straight_path(20)
    check = check_continuity(poses, np.full(20, 50.0))
    assert check.continuous.all() and check.first_break is None
    # measured from where the trusted path's velocity predicts each frame
    assert check.jump_m[0] == pytest.approx(0.08)
    np.testing.assert_allclose(check.jump_m[1:], 0.0, atol=1e-12)


def test_a_fit_shifted_by_one_period_is_caught():
    poses = _straight_path(20)
    poses[12] = poses[12] + np.array([3.2, 0.0, 0.0])        # lamps every 3.2 m
    check = check_continuity(poses, np.full(20, 50.0))
    assert check.continuous.tolist() == [j != 12 for j in range(20)]
    assert check.first_break == 12
    assert check.jump_m[12] == pytest.approx(3.2)
    assert "jump of 3.20 m" in check.why_not(12)


def test_a_fit_turned_by_180_degrees_is_caught():
    poses = _straight_path(10)
    poses[4] = np.array([-poses[4][0], 0.0, math.pi])       # the corridor seen turned around
    check = check_continuity(poses, np.full(10, 50.0))
    assert not check.continuous[4] and check.continuous[[0, 1, 2, 3, 5]].all()
    assert check.jump_deg[4] == pytest.approx(180.0)


def test_a_flipped_tail_stays_rejected():
    """Once the fits flip for good, none of them is trusted (the last trusted pose stays)."""
    poses = _straight_path(12)
    for j in range(6, 12):
        poses[j] = np.array([-poses[j][0], 0.0, math.pi])
    check = check_continuity(poses, np.full(12, 50.0))
    assert check.continuous.tolist() == [True] * 6 + [False] * 6
    # the keyframe rule then chooses among the first six only
    sel = select_next_keyframe(np.where(check.continuous, 50.0, 0.0), ratio=0.5)
    assert sel.offset == 5


def test_the_first_fit_must_start_near_the_keyframe():
    poses = _straight_path(5)
    poses[0] = np.array([2.5, 0.0, 0.0])      # a far fit right after the keyframe
    check = check_continuity(poses, np.full(5, 50.0))
    assert not check.continuous[0] and check.continuous[1:].all()


def test_frames_without_a_fit_widen_the_budget():
    """After g frames with no fit the path may have moved g + 1 steps."""
    poses = _straight_path(10, step=0.3)
    for j in (3, 4, 5):
        poses[j] = None
    sims = np.full(10, 50.0)
    sims[[3, 4, 5]] = 0.0
    check = check_continuity(poses, sims, params=LinkCheckParams(max_step_m=0.35,
                                                                 max_jump_m=2.0))
    assert check.continuous[[0, 1, 2, 6, 7, 8, 9]].all()
    assert not check.has_fit[[3, 4, 5]].any()
    # an S = 0 frame with a pose counts as no fit
    sims2 = np.full(10, 50.0)
    sims2[1] = 0.0
    assert not check_continuity(_straight_path(10), sims2).has_fit[1]


def test_a_long_gap_never_lets_a_period_or_a_half_turn_through():
    """However many frames lack a fit, the budget stays below a period and a half turn."""
    poses = _straight_path(30, step=0.05)
    sims = np.full(30, 50.0)
    for j in range(2, 20):
        poses[j] = None
        sims[j] = 0.0
    poses[20] = poses[20] + np.array([3.0, 0.0, 0.0])
    poses[21] = np.array([-poses[21][0], 0.0, math.pi])
    check = check_continuity(poses, sims)
    assert not check.continuous[20] and not check.continuous[21]
    assert check.continuous[22:].all()


def test_the_check_can_be_turned_off():
    poses = _straight_path(6)
    poses[3] = poses[3] + np.array([5.0, 0.0, 0.0])
    check = check_continuity(poses, np.full(6, 50.0), params=LinkCheckParams(enabled=False))
    assert check.continuous.all()


@pytest.mark.bad_input
def test_mismatched_lengths_and_params_are_refused():
    with pytest.raises(ValueError, match="3 relative poses but 2 similarities"):
        check_continuity(_straight_path(3), [1.0, 2.0])
    with pytest.raises(ValueError, match="LinkCheckParams"):
        check_continuity(_straight_path(3), [1.0, 2.0, 3.0], params={"max_step_m": 1})


@pytest.mark.bad_input
@pytest.mark.parametrize("field, value", [("max_step_m", 0.0), ("max_step_deg", 200.0),
                                          ("max_step_m", float("nan"))])
def test_bad_link_check_params_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        LinkCheckParams(**{field: value})


@settings(max_examples=60, deadline=None)
@given(velocity=st.tuples(st.floats(-0.14, 0.14), st.floats(-0.14, 0.14),
                         st.floats(-0.14, 0.14)),
       wobble=st.lists(st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05),
                                 st.floats(-0.05, 0.05)), min_size=1, max_size=30),
       jump_at=st.integers(0, 29), jump=st.floats(1.5, 10.0))
def test_property_one_big_jump_is_the_only_rejection(velocity, wobble, jump_at, jump):
    """A path at a steady velocity (small wobbles) is continuous; one fit moved >= 1.5 m is not.

    The steps are small enough that two of them fit the budget of one frame without a
    trusted fit (0.45 m x 1.25, 20 deg x 1.25): when the jumped fit is the first, the
    next is predicted from the keyframe itself, with no velocity yet (hypothesis found
    that case with steps of 12.5 deg: two of them are 25.1 deg, over the 25 deg budget).
    """
    rel = np.zeros(3)
    poses = []
    for dv in wobble:
        rel = rel + np.asarray(velocity) + np.asarray(dv)
        poses.append(rel.copy())
    params = LinkCheckParams(max_step_m=0.45, max_step_deg=20.0)
    check = check_continuity(poses, np.ones(len(poses)), params=params)
    assert check.continuous.all()
    j = jump_at % len(poses)
    bad = [p.copy() for p in poses]
    bad[j] = bad[j] + np.array([jump, 0.0, 0.0])
    check = check_continuity(bad, np.ones(len(bad)), params=params)
    assert check.continuous.tolist() == [i != j for i in range(len(bad))]


def test_period_shifted_fits_that_move_with_the_robot_never_come_back_in():
    """The repeated-lamps case: after the first shifted fit, the shifted track moves on with the
    robot and comes within a metre of the last trusted pose; the prediction keeps it out."""
    period = 3.5
    poses = _straight_path(50)                      # 0.08 m per frame
    for j in range(20, 50):
        poses[j] = poses[j] - np.array([period, 0.0, 0.0])
    check = check_continuity(poses, np.full(50, 80.0))
    assert check.continuous.tolist() == [True] * 20 + [False] * 30


def test_window_check_words():
    from kfcore.mapping.keyframes import _window_check

    poses = _straight_path(8)
    poses[2] = poses[2] + np.array([3.0, 0.0, 0.0])
    check = check_continuity(poses, np.full(8, 40.0))
    sel = select_next_keyframe(np.where(check.continuous, 40.0, 0.0), ratio=0.5)
    text = _window_check(check, sel)
    assert text.startswith(CHECK_VERIFIED) and "1 discontinuous fit(s) left out" in text
    none = check_continuity([None] * 3, np.zeros(3))
    assert _window_check(none, select_next_keyframe(np.zeros(3))).startswith("not verified")
