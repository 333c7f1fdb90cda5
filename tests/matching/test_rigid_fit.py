"""Rigid fit (eq. 5) in metric offsets: known answers and the relative pose."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kfcore.camera import Camera, wrap_angle
from kfcore.matching.rigid_fit import fit_rigid, fit_rigid_robust
from kfcore.sim.synthetic import make_pair

CAM = Camera(fx=310.0, fy=290.0, cx=158.0, cy=121.0, width=320, height=240, ceiling_height=2.7)


@settings(max_examples=60, deadline=None)
@given(st.floats(-math.pi + 1e-3, math.pi - 1e-3), st.floats(-2, 2), st.floats(-2, 2),
       st.integers(2, 50), st.integers(0, 10_000))
def test_noiseless_motion_recovered_exactly(alpha, tx, ty, n, seed):
    rng = np.random.default_rng(seed)
    pa = np.column_stack([rng.uniform(0, 320, n), rng.uniform(0, 240, n)])
    if np.ptp(pa, axis=0).max() < 1.0:
        return
    m = CAM.motion_matrix_pixels(alpha, [tx, ty])
    pb = pa @ m[:, :2].T + m[:, 2]
    fit = fit_rigid(pa, pb, CAM)
    assert abs(float(wrap_angle(fit.alpha - alpha))) < 1e-7
    assert np.allclose(fit.tau_m, [tx, ty], atol=1e-7)
    assert np.allclose(fit.matrix_px, m, atol=1e-6)
    assert fit.residual_px < 1e-6 and fit.n_points == n
    assert fit.dH == pytest.approx(float(wrap_angle(-alpha)), abs=1e-7) or abs(
        abs(fit.dH) - math.pi) < 1e-6


def test_relative_pose_matches_the_synthetic_poses():
    pair = make_pair("brick", angle_deg=-22.0, shift_px=(35.0, 18.0))
    rng = np.random.default_rng(1)
    pa = np.column_stack([rng.uniform(0, 320, 30), rng.uniform(0, 240, 30)])
    pb = pa @ pair.motion_px[:, :2].T + pair.motion_px[:, 2]
    fit = fit_rigid(pa, pb, pair.camera)
    assert np.allclose(fit.relative_pose, pair.relative_pose, atol=1e-9)
    assert fit.dH_deg == pytest.approx(-22.0)


def test_least_squares_beats_perturbations_with_noise():
    rng = np.random.default_rng(3)
    pa = np.column_stack([rng.uniform(0, 320, 40), rng.uniform(0, 240, 40)])
    m = CAM.motion_matrix_pixels(0.3, [0.2, -0.1])
    pb = pa @ m[:, :2].T + m[:, 2] + rng.normal(0, 1.0, (40, 2))
    fit = fit_rigid(pa, pb, CAM)
    qa, qb = CAM.pixels_to_metres(pa), CAM.pixels_to_metres(pb)

    def cost(alpha, tau):
        c, s = math.cos(alpha), math.sin(alpha)
        pred = qa @ np.array([[c, -s], [s, c]]).T + tau
        return float(np.sum((pred - qb) ** 2))

    best = cost(fit.alpha, fit.tau_m)
    for d in ([1e-3, 0, 0], [-1e-3, 0, 0], [0, 1e-4, 0], [0, 0, -1e-4]):
        assert cost(fit.alpha + d[0], fit.tau_m + np.array(d[1:])) > best
    assert 0.5 < fit.residual_px < 2.5


def test_robust_fit_drops_outliers():
    rng = np.random.default_rng(4)
    pa = np.column_stack([rng.uniform(0, 320, 40), rng.uniform(0, 240, 40)])
    m = CAM.motion_matrix_pixels(-0.2, [0.1, 0.3])
    pb = pa @ m[:, :2].T + m[:, 2]
    pb[:4] += 15.0
    fit = fit_rigid_robust(pa, pb, CAM, tolerance_px=3.0)
    assert not fit.inliers[:4].any() and fit.inliers[4:].all()
    assert fit.alpha == pytest.approx(-0.2, abs=1e-9) and fit.residual_px < 1e-6


def test_bad_inputs():
    with pytest.raises(ValueError, match="at least 2"):
        fit_rigid(np.zeros((1, 2)), np.zeros((1, 2)), CAM)
    with pytest.raises(ValueError, match=r"shape \(n, 2\)"):
        fit_rigid(np.zeros((4, 2)), np.zeros((3, 2)), CAM)
    with pytest.raises(ValueError, match="NaN"):
        fit_rigid(np.full((4, 2), np.nan), np.zeros((4, 2)), CAM)
