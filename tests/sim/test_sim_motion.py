"""Simulated poses and images agree: an independent fit recovers the true motion.

Two frames that see only ceiling (a 16 m x 12 m hall, the camera in its middle)
are matched with OpenCV SIFT; ``cv2.estimateAffinePartial2D`` (RANSAC) gives the
pixel motion, which is compared with the motion the ground-truth poses imply
(:mod:`kfcore.camera`): rotation within 0.5 deg and translation within 1 px,
where metres become pixels with ``s = f / (dx * T_z)``.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from kfcore.camera import motion_from_relative_pose, relative
from kfcore.sim import Nuisances, Renderer, load_scene, make_camera
from kfcore.sim.render import HIT_CEILING
from sim_scenes import hall_data


@pytest.fixture(scope="module")
def hall():
    scene = load_scene(hall_data())
    return Renderer(scene, make_camera(scene))


def _sift_motion(a, b):
    sift = cv2.SIFT_create()
    ka, da = sift.detectAndCompute(a, None)
    kb, db = sift.detectAndCompute(b, None)
    matches = cv2.BFMatcher(cv2.NORM_L2).knnMatch(da, db, k=2)
    good = [m for m, n in matches if m.distance < 0.75 * n.distance]
    pa = np.float32([ka[m.queryIdx].pt for m in good])
    pb = np.float32([kb[m.trainIdx].pt for m in good])
    m, inliers = cv2.estimateAffinePartial2D(pa, pb, method=cv2.RANSAC, ransacReprojThreshold=1.0)
    return m, int(inliers.sum()), len(good)


@pytest.mark.parametrize("pose_a, pose_b", [
    ((7.6, 5.8, 0.2), (7.9, 5.9, 0.2 + math.radians(8))),
    ((8.3, 6.1, -1.0), (8.1, 6.4, -1.0 - math.radians(12))),
    ((8.0, 6.0, 2.5), (8.25, 5.95, 2.5 + math.radians(3))),
])
def test_sift_recovers_the_true_relative_motion(hall, pose_a, pose_b):
    cam = hall.camera
    # both frames really see only ceiling
    grid = np.stack(np.meshgrid(np.arange(0, 320, 8), np.arange(0, 240, 8)), -1).reshape(-1, 2)
    for pose in (pose_a, pose_b):
        assert np.all(hall.cast(pose, grid).kind == HIT_CEILING)
    a, b = hall.render(pose_a), hall.render(pose_b)
    m, n_in, n_good = _sift_motion(a, b)
    assert m is not None and n_in >= 30, (n_in, n_good)
    alpha, tau = motion_from_relative_pose(relative(pose_a, pose_b))
    # rotation
    est_alpha = math.atan2(m[1, 0], m[0, 0])
    assert abs(math.degrees(est_alpha - alpha)) < 0.5
    # translation: where the principal point goes, minus where it started, is S @ tau
    c = cam.principal_point
    moved = m[:, :2] @ c + m[:, 2] - c
    sx, sy = cam.pixels_per_metre
    assert np.all(np.abs(moved - np.array([sx * tau[0], sy * tau[1]])) < 1.0), (moved, tau)
    # and back in metres (f / (dx T_z) pixels per metre)
    assert np.allclose(moved / np.array([sx, sy]), tau, atol=1.0 / sx)
    # the full true pixel motion predicts B from A as well as the fit
    true = cam.motion_matrix_pixels(alpha, tau)
    pts = np.array([[40, 30], [280, 30], [160, 120], [40, 210], [280, 210]], float)
    fit = pts @ m[:, :2].T + m[:, 2]
    tru = pts @ true[:, :2].T + true[:, 2]
    assert np.max(np.abs(fit - tru)) < 1.5


def test_noisy_frames_still_match(hall):
    """With the presets' nuisances the same fit still recovers the motion (within 1 px)."""
    from kfcore.sim.nuisances import apply_photometric

    nz = Nuisances(noise_sigma=1.5, exposure_drift=0.04, motion_blur_s=0.02)
    pose_a, pose_b = (7.6, 5.8, 0.2), (7.9, 5.9, 0.2 + math.radians(8))
    a = apply_photometric(hall.render(pose_a), nz, index=0, timestamp=0.0, seed=3, blur_px=(0.6, 0))
    b = apply_photometric(hall.render(pose_b), nz, index=1, timestamp=0.33, seed=3, blur_px=(0.6, 0))
    m, n_in, _ = _sift_motion(a, b)
    alpha, tau = motion_from_relative_pose(relative(pose_a, pose_b))
    assert abs(math.degrees(math.atan2(m[1, 0], m[0, 0]) - alpha)) < 0.5
    c = hall.camera.principal_point
    moved = m[:, :2] @ c + m[:, 2] - c
    sx, sy = hall.camera.pixels_per_metre
    assert np.all(np.abs(moved - np.array([sx * tau[0], sy * tau[1]])) < 1.0)


@pytest.mark.parametrize("preset", ["paper-site", "kidnap-site"])
def test_preset_frames_are_rich_enough_for_orb(preset):
    """Frames 1 s apart on the presets (walls in view, the presets' nuisances on) match with
    ORB + RANSAC, and the fit agrees with the ground truth within 0.5 deg and 1 px."""
    from kfcore import sim

    run = sim.simulate(preset, "study")
    orb = cv2.ORB_create(1000)
    bf = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    for i in np.linspace(5, len(run) - 4, 5).astype(int):
        a, b = run.render(int(i)), run.render(int(i) + 3)
        ka, da = orb.detectAndCompute(a, None)
        kb, db = orb.detectAndCompute(b, None)
        assert len(ka) > 300 and len(kb) > 300
        m = bf.match(da, db)
        pa = np.float32([ka[x.queryIdx].pt for x in m])
        pb = np.float32([kb[x.trainIdx].pt for x in m])
        fit, inliers = cv2.estimateAffinePartial2D(pa, pb, method=cv2.RANSAC, ransacReprojThreshold=2)
        assert int(inliers.sum()) > 100
        alpha, tau = motion_from_relative_pose(relative(run.pose(int(i)), run.pose(int(i) + 3)))
        assert abs(math.degrees(math.atan2(fit[1, 0], fit[0, 0]) - alpha)) < 0.5
        c = run.camera.principal_point
        moved = fit[:, :2] @ c + fit[:, 2] - c
        sx, sy = run.camera.pixels_per_metre
        assert np.all(np.abs(moved - [sx * tau[0], sy * tau[1]]) < 1.0)
