"""Undistortion and tilt rectification (issue 10, parts 1-2): the lens model against OpenCV, the
one-remap maps against the point formulas, a rendered tilted + distorted view made level, the
round trip of points, and the cameras that fold the image over."""

from __future__ import annotations

import dataclasses
import math

import cv2
from hypothesis import assume, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from kfcore.camera import Camera
from kfcore.matching.rectify import Rectifier, level_homography, rectifier_for
from kfcore.sim import load_scene
from kfcore.sim.render import Renderer, make_camera

LEVEL = Camera.from_fov(320, 240, fov_deg=100.0, ceiling_height=2.45)
REAL = dataclasses.replace(LEVEL, k1=-0.2, k2=0.03, p1=0.001, p2=-0.0015, tilt_deg=4.0,
                           tilt_azimuth_deg=30.0)


def _tilted_scene(**camera):
    scene = load_scene("tiny")
    raw = dict(scene.raw)
    raw["camera"] = dict(raw["camera"], **camera)
    return load_scene(raw)


def test_distortion_is_opencvs_model():
    xy = np.random.default_rng(1).uniform(-1.4, 1.4, (500, 2))
    ref, _ = cv2.projectPoints(np.column_stack([xy, np.ones(len(xy))]), np.zeros(3), np.zeros(3),
                               np.eye(3), REAL.distortion_coefficients)
    np.testing.assert_allclose(REAL.distort_normalized(xy), ref.reshape(-1, 2), atol=1e-12)
    np.testing.assert_allclose(REAL.undistort_normalized(REAL.distort_normalized(xy)), xy,
                               atol=1e-9)


def test_the_remap_maps_are_the_point_formula():
    """OpenCV's maps (initUndistortRectifyMap with the tilt as its rectification) against
    distort(R^T K^-1 x) computed point by point."""
    rect = Rectifier(REAL)
    rows, cols = np.mgrid[0:240:7, 0:320:9]
    level = np.column_stack([cols.ravel(), rows.ravel()]).astype(float)
    want = rect.unrectify_points(level)
    got = np.column_stack([rect.map_x[rows.ravel(), cols.ravel()],
                           rect.map_y[rows.ravel(), cols.ravel()]])
    np.testing.assert_allclose(got, want, atol=2e-3)
    # and the homography part alone is K R^T K^-1
    tilted = dataclasses.replace(LEVEL, tilt_deg=4.0, tilt_azimuth_deg=30.0)
    h = level_homography(tilted)
    p = np.column_stack([level, np.ones(len(level))]) @ h.T
    np.testing.assert_allclose(p[:, :2] / p[:, 2:], Rectifier(tilted).unrectify_points(level),
                               atol=1e-9)


def test_a_level_camera_passes_frames_unchanged():
    frame = np.random.default_rng(0).integers(0, 255, (240, 320), dtype=np.uint8)
    rect = rectifier_for(LEVEL)
    assert rect.is_identity and rect.apply(frame) is frame
    assert LEVEL.to_dict() == {k: getattr(LEVEL, k) for k in
                               ("fx", "fy", "cx", "cy", "width", "height", "ceiling_height")}


def test_a_rendered_tilted_distorted_view_is_made_the_level_view():
    """Known answer: the simulator renders the real camera's frame; rectified, it is the frame of
    the level, distortion-free camera at the same pose."""
    level_scene = load_scene("tiny")
    real_scene = _tilted_scene(tilt_deg=4.0, tilt_azimuth_deg=30.0, k1=-0.2, k2=0.03)
    cam = make_camera(real_scene)
    assert cam.tilt_deg == 4.0 and cam.k1 == -0.2 and cam.level() == make_camera(level_scene)
    # both box-filtered alike (a camera with a lens is rendered with 2 x 2 rays per pixel)
    level_r = Renderer(level_scene, make_camera(level_scene), supersample=2)
    real_r = Renderer(real_scene, cam)
    assert real_r.supersample == 2
    rect = rectifier_for(cam)
    inner = (slice(16, -16), slice(16, -16))
    for pose in [(1.2, 1.0, 0.3), (2.5, 1.8, -2.0), (5.0, 1.6, 1.2)]:
        want = level_r.render(pose).astype(float)
        raw = real_r.render(pose)
        got = rect.apply(raw).astype(float)
        before = np.abs(raw.astype(float) - want)[inner].mean()
        after = np.abs(got - want)[inner].mean()
        assert after < 0.2 * before and after < 8.0, (pose, before, after)
    # the renderer's projection is the camera's: a world point lands where the rectifier says
    pts = np.array([[1.5, 1.2, 2.6], [2.2, 0.7, 2.6], [0.9, 2.0, 2.6]])
    pose = (1.4, 1.3, 0.4)
    np.testing.assert_allclose(rect.rectify_points(real_r.project(pts, pose)),
                               level_r.project(pts, pose), atol=1e-6)


@settings(max_examples=150, deadline=None)
@given(tilt=st.floats(0.0, 10.0), azimuth=st.floats(-180.0, 180.0), k1=st.floats(-0.3, 0.1),
       k2=st.floats(0.0, 0.06), p1=st.floats(-0.003, 0.003), p2=st.floats(-0.003, 0.003),
       fov=st.floats(60.0, 110.0), u=st.floats(0.0, 319.0), v=st.floats(0.0, 239.0))
def test_rectify_then_unrectify_is_the_identity(tilt, azimuth, k1, k2, p1, p2, fov, u, v):
    try:
        cam = dataclasses.replace(Camera.from_fov(320, 240, fov_deg=fov, ceiling_height=2.5),
                                  k1=k1, k2=k2, p1=p1, p2=p2, tilt_deg=tilt,
                                  tilt_azimuth_deg=azimuth)
    except ValueError as exc:
        assert "folds the image over" in str(exc)
        assume(False)
    rect = Rectifier(cam)
    recorded = np.array([[u, v]])
    level = rect.rectify_points(recorded)
    assert np.all(np.isfinite(level))
    np.testing.assert_allclose(rect.unrectify_points(level), recorded, atol=1e-6)
    if rect.is_identity:
        return
    # a level pixel's recorded pixel is where OpenCV's map samples
    lu, lv = 160, 120
    np.testing.assert_allclose(rect.unrectify_points(np.array([[lu, lv]], float))[0],
                               [rect.map_x[lv, lu], rect.map_y[lv, lu]], atol=2e-3)


@pytest.mark.parametrize("changes, words", [
    (dict(k1=-0.2), "k1: the distortion (k1 -0.2) folds the image over"),
    (dict(k1=-0.2, k2=-0.1), "folds the image over"),
    (dict(k1=0.5, k2=-0.4), "folds the image over"),
    (dict(tilt_deg=11.0), "tilt_deg is 11 deg"),
    (dict(tilt_deg=-1.0), "tilt_deg is -1 deg"),
    (dict(k3=math.nan), "k3 must be a finite number"),
])
def test_a_camera_that_folds_the_image_is_refused(changes, words):
    with pytest.raises(ValueError, match="^Camera.") as info:
        dataclasses.replace(LEVEL, **changes)
    assert words in str(info.value) and "\n" not in str(info.value)


def test_k1_alone_is_a_lens_of_a_narrower_field():
    """k1 = -0.2 stops growing at r = 1.29: refused for 100 deg (corner r = 1.49), fine for 60."""
    narrow = dataclasses.replace(Camera.from_fov(320, 240, fov_deg=60.0, ceiling_height=2.45),
                                 k1=-0.2)
    assert Rectifier(narrow).valid_share == 1.0


def test_the_camera_file_carries_the_optics(tmp_path):
    path = REAL.write_yaml(tmp_path / "camera.yaml", comment="a test\ntwo lines")
    text = path.read_text()
    assert text.startswith("# a test\n# two lines\n") and "tilt_azimuth_deg: 30.0" in text
    assert Camera.from_yaml(path) == REAL
    assert Camera.from_dict(REAL.to_dict()) == REAL
    assert Camera.from_dict(LEVEL.to_dict()) == LEVEL          # an old store's seven fields
    (tmp_path / "bad.yaml").write_text(text.replace("k1: -0.2", "k1: -0.6"))
    with pytest.raises(ValueError, match=r"bad.yaml:\d+: k1: the distortion .* folds the image"):
        Camera.from_yaml(tmp_path / "bad.yaml")
    (tmp_path / "steep.yaml").write_text(text.replace("tilt_deg: 4.0", "tilt_deg: 12"))
    with pytest.raises(ValueError, match=r"steep.yaml:\d+: tilt_deg is 12 deg"):
        Camera.from_yaml(tmp_path / "steep.yaml")


@pytest.mark.parametrize("camera, words", [
    ({"k1": -0.2}, "camera.k1: the distortion (k1 -0.2) folds the image over"),
    ({"tilt_deg": 4, "k1": -0.2, "k2": -0.2}, "folds the image over"),
    ({"k2": "x"}, "camera.k2: expected a number"),
    ({"tilt_deg": 12}, "only a small tilt is modelled"),
])
def test_a_scene_camera_that_folds_the_image_is_refused(camera, words):
    from kfcore.sim import SceneError

    raw = dict(load_scene("tiny").raw)
    raw["camera"] = dict(raw["camera"], **camera)
    with pytest.raises(SceneError) as info:
        load_scene(raw)
    assert words in str(info.value) and "\n" not in str(info.value), str(info.value)
