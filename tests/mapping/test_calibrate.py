"""Self-calibration of the tilt (issue 10, part 2): a simulated tilt is recovered within 0.5 deg
from the recorded (distorted, tilted) frames; too little motion is a one-line error."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kfcore.mapping.calibrate import CalibrationParams, calibrate_tilt, rigidity_residuals
from kfcore.camera import tilt_matrix
from kfcore.sim import load_scene, simulate


def _run(**camera):
    scene = load_scene("tiny")
    raw = dict(scene.raw)
    raw["camera"] = dict(raw["camera"], **camera)
    return simulate(load_scene(raw), "study")


def _tilt_vector(tilt_deg, azimuth_deg):
    """The optical axis in the body frame, projected on the floor: the tilt as a 2-D vector."""
    return tilt_matrix(tilt_deg, azimuth_deg)[:2, 2]


def _tilt_error_deg(found, tilt_deg, azimuth_deg) -> float:
    a = _tilt_vector(found.tilt_deg, found.tilt_azimuth_deg)
    b = _tilt_vector(tilt_deg, azimuth_deg)
    return math.degrees(float(np.hypot(*(a - b))))


def test_a_simulated_tilt_is_recovered_through_a_lens():
    """4 deg towards 30 deg behind a barrel lens (rendered with 2 x 2 rays per pixel)."""
    run = _run(tilt_deg=4.0, tilt_azimuth_deg=30.0, k1=-0.2, k2=0.03)
    given = dataclasses.replace(run.camera, tilt_deg=0.0, tilt_azimuth_deg=0.0)
    found = calibrate_tilt(run, given)
    assert _tilt_error_deg(found, 4.0, 30.0) < 0.5, found.summary()
    assert abs(found.tilt_deg - 4.0) < 0.5
    assert found.camera.k1 == -0.2 and found.camera.fx == given.fx
    assert found.rms_px < found.rms_level_px
    assert len(found.pairs) >= CalibrationParams().min_pairs
    assert all(p.motion_px >= CalibrationParams().min_motion_px for p in found.pairs)


def test_another_direction_and_no_tilt():
    """Tilt alone, 2 deg towards 200 deg; and a level camera, which gets (almost) none."""
    run = _run(tilt_deg=2.0, tilt_azimuth_deg=200.0)
    found = calibrate_tilt(run, dataclasses.replace(run.camera, tilt_deg=0.0,
                                                    tilt_azimuth_deg=0.0))
    assert _tilt_error_deg(found, 2.0, 200.0) < 0.5, found.summary()
    level = simulate(load_scene("tiny"), "study")
    found = calibrate_tilt(level, level.camera)
    assert found.tilt_deg < 0.5, found.summary()


def test_the_true_tilt_makes_synthetic_motions_rigid():
    """Oracle: exact points of a plane seen by a tilted camera before and after a rigid motion
    have zero rigidity residual at the true tilt, not at others."""
    rng = np.random.default_rng(3)
    tilt, azimuth = 3.0, -60.0
    r = tilt_matrix(tilt, azimuth)
    pairs = []
    for _ in range(6):
        level_a = rng.uniform(-1.0, 1.0, (50, 2))
        ang, t = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3, 2)
        rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
        level_b = level_a @ rot.T + t

        def seen(level):
            ray = np.column_stack([level, np.ones(len(level))]) @ r      # R^T @ ray
            return ray[:, :2] / ray[:, 2:]

        pairs.append((seen(level_a), seen(level_b)))
    true_w = np.array([-math.radians(tilt) * math.sin(math.radians(azimuth)),
                       math.radians(tilt) * math.cos(math.radians(azimuth))])
    assert np.abs(rigidity_residuals(pairs, true_w, 200.0)).max() < 1e-9
    assert np.abs(rigidity_residuals(pairs, np.zeros(2), 200.0)).max() > 0.1


def test_too_little_motion_is_one_line():
    run = _run(tilt_deg=4.0)
    still = [run.frame(0).image] * 12
    with pytest.raises(ValueError, match=r"^too little motion to calibrate the tilt: the video "
                                         r"has 0 frame pairs") as info:
        calibrate_tilt(still, run.camera)
    assert "\n" not in str(info.value)
