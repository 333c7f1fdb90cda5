"""Wheel odometry in map building (kfcore.mapping.wheel_odometry): known answers and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kfcore.camera import compose, relative
from kfcore.io import write_tum
from kfcore.keyframe_map import MapLink
from kfcore.mapping.wheel_odometry import (OdometryParams, OdometryPoses,
                                           check_link_with_odometry, place_scales,
                                           read_odometry, verify_chain_with_odometry)


def _odometry(n=40, step=0.1):
    poses = np.array([[step * i, 0.0, 0.0] for i in range(n)])
    return OdometryPoses(poses=poses, timestamps=np.arange(n) / 3.0, path="odo.tum")


def test_a_link_that_matches_the_wheels_agrees_and_measures_the_scale():
    odo = _odometry()
    # the ceiling is 25 % higher than the camera file says: the link is 0.8 of the wheels
    check = check_link_with_odometry([0.8 * 1.5, 0.0, 0.0], 0, 15, odo)
    assert check.agrees and check.scale_ratio == pytest.approx(1.25)
    assert check.wheel_distance_m == pytest.approx(1.5)


def test_a_link_one_period_off_or_turned_around_is_rejected():
    odo = _odometry()
    period = check_link_with_odometry([1.5 + 3.5, 0.0, 0.0], 0, 15, odo)
    assert not period.agrees and "times the wheels' length" in period.why
    flipped = check_link_with_odometry([-1.5, 0.0, math.pi], 0, 15, odo)
    assert not flipped.agrees and "turns 180.0 deg" in flipped.why
    backwards = check_link_with_odometry([-1.5, 0.0, 0.0], 0, 15, odo)
    assert not backwards.agrees and "direction" in backwards.why


def test_short_links_are_checked_for_their_turn_only():
    odo = _odometry()
    short = check_link_with_odometry([0.05, 0.1, 0.0], 0, 1, odo)
    assert short.agrees and short.scale_ratio is None


def test_a_rejected_chain_link_breaks_the_map_there():
    odo = _odometry()
    fi = np.array([0, 10, 20, 30])
    links = [MapLink(src=k, dst=k + 1, relative_pose=[1.0, 0.0, 0.0], n_points=30,
                     residual_px=0.3, similarity=50.0) for k in range(3)]
    links[1] = MapLink(src=1, dst=2, relative_pose=[4.5, 0.0, 0.0], n_points=30,
                       residual_px=0.3, similarity=50.0)
    from kfcore.keyframe_map import SimilarityWindow
    windows = [SimilarityWindow(keyframe=k, frame_indices=[fi[k] + 1], similarity=[50.0],
                                s_max=50.0, chosen_frame=fi[k] + 1, reason="window end",
                                check="verified") for k in range(4)]
    out, seg, wins, n = verify_chain_with_odometry(links, fi, np.zeros(4, np.int32), windows,
                                                   odo)
    assert n == 1 and [l.verified for l in out] == [True, False, True]
    assert "rejected by the wheel odometry" in out[1].note
    assert seg.tolist() == [0, 0, 1, 1]
    assert wins[1].check == out[1].note and wins[0].check == "verified"


def test_place_scales_are_the_median_ratio_of_each_place():
    odo = _odometry(n=80)
    fi = np.array([0, 10, 20, 30, 40, 50, 60])
    place = np.array([0, 0, 0, 0, 1, 1, 1])
    true_scale = np.array([1.0, 1.0, 1.0, 1.0, 1.3, 1.3, 1.3])
    links = []
    for k in range(6):
        s = true_scale[k] if place[k] == place[k + 1] else 1.0
        links.append(MapLink(src=k, dst=k + 1, relative_pose=[1.0 / s, 0.0, 0.0], n_points=30,
                             residual_px=0.3, similarity=50.0))
    scale, per_place = place_scales(place, links, fi, odo)
    np.testing.assert_allclose(scale, true_scale, rtol=1e-9)
    assert per_place["1"]["links"] == 2


def test_read_odometry_round_trip(tmp_path):
    poses = np.array([compose([0, 0, 0], [0.1 * i, 0.0, 0.01 * i]) for i in range(5)])
    path = tmp_path / "odometry.tum"
    write_tum(path, np.arange(5) / 3.0, poses)
    odo = read_odometry(path, n_frames=5, frame_timestamps=np.arange(5) / 3.0)
    np.testing.assert_allclose(odo.poses, poses, atol=1e-6)
    np.testing.assert_allclose(odo.motion(0, 4), relative(poses[0], poses[4]), atol=1e-6)


@pytest.mark.bad_input
def test_an_odometry_file_of_the_wrong_length_is_refused(tmp_path):
    path = tmp_path / "odometry.tum"
    write_tum(path, np.arange(4) / 3.0, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="has 4 poses for 5 frames"):
        read_odometry(path, n_frames=5)


@pytest.mark.bad_input
def test_odometry_timestamps_that_do_not_match_the_frames_are_refused(tmp_path):
    path = tmp_path / "odometry.tum"
    write_tum(path, np.arange(5) / 3.0, np.zeros((5, 3)))
    with pytest.raises(ValueError, match="pose 0 has timestamp 0.000000 s but frame 0 was "
                                         "taken at 10.000000 s"):
        read_odometry(path, n_frames=5, frame_timestamps=np.arange(5) / 3.0 + 10.0)


@pytest.mark.bad_input
def test_an_odometry_file_with_nan_is_refused(tmp_path):
    path = tmp_path / "odometry.tum"
    path.write_text("0 0 0 0 0 0 0 1\n0.33 nan 0 0 0 0 0 1\n")
    with pytest.raises(ValueError, match="non-finite value"):
        read_odometry(path, n_frames=2)


@pytest.mark.bad_input
@pytest.mark.parametrize("field, value", [("scale_low", 0.0), ("scale_high", 0.5),
                                          ("heading_tolerance_deg", -1.0)])
def test_bad_odometry_params_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        OdometryParams(**{field: value})


def test_the_localizer_scales_a_match_by_the_keyframe_s_metric_scale():
    """A map built with odometry records a scale per keyframe; the localizer applies it."""
    from dataclasses import replace as _replace

    from kfcore.keyframe_map import synthetic_keyframe_map
    from kfcore.mapping import Localizer

    kmap = synthetic_keyframe_map(4, seed=2)
    plain = Localizer(kmap, shortlist=None)
    assert plain.keyframe_scale is None
    np.testing.assert_allclose(plain.place_of(1, [1.0, 0.0, 0.0]),
                               compose(kmap.poses[1], [1.0, 0.0, 0.0]))
    prov = {**kmap.provenance, "odometry": {"keyframe_scale": [1.0, 1.25, 1.0, 1.0]}}
    scaled_map = _replace(kmap, provenance=prov)
    loc = Localizer(scaled_map, shortlist=None)
    np.testing.assert_allclose(loc.place_of(1, [1.0, 0.4, 0.2]),
                               compose(kmap.poses[1], [1.25, 0.5, 0.2]))


@pytest.mark.bad_input
def test_a_bad_keyframe_scale_in_a_map_is_refused():
    from dataclasses import replace as _replace

    from kfcore.keyframe_map import synthetic_keyframe_map
    from kfcore.mapping import Localizer

    kmap = synthetic_keyframe_map(4, seed=2)
    bad = _replace(kmap, provenance={**kmap.provenance, "odometry": {"keyframe_scale": [1.0, -1]}})
    with pytest.raises(ValueError, match="keyframe_scale must be 4 positive numbers"):
        Localizer(bad, shortlist=None)
