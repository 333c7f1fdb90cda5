"""Frame validation and conversion (kfcore.matching.images)."""

import cv2
import numpy as np
import pytest

from kfcore.camera import Camera
from kfcore.matching.images import (check_frame_matches_camera, check_same_size, read_frame,
                           to_gray_float, working_image, working_size)

RNG = np.random.default_rng(0)
GRAY8 = RNG.integers(0, 256, (40, 60), dtype=np.uint8)


def test_uint8_gray_values_kept():
    g = to_gray_float(GRAY8)
    assert g.dtype == np.float32 and g.shape == (40, 60)
    assert np.array_equal(g, GRAY8.astype(np.float32))


def test_float_unit_range_is_rescaled_and_0_255_kept():
    assert np.allclose(to_gray_float(GRAY8 / 255.0), GRAY8, atol=1e-3)
    assert np.allclose(to_gray_float(GRAY8.astype(np.float64)), GRAY8)


def test_uint16_rescaled():
    assert np.allclose(to_gray_float(GRAY8.astype(np.uint16) * 257), GRAY8, atol=1e-3)


def test_colour_uses_luma_and_alpha_is_ignored():
    rgb = np.stack([GRAY8, np.zeros_like(GRAY8), np.zeros_like(GRAY8)], axis=-1)
    assert np.allclose(to_gray_float(rgb), 0.299 * GRAY8, atol=1e-3)
    rgba = np.concatenate([rgb, np.full_like(GRAY8, 7)[..., None]], axis=-1)
    assert np.allclose(to_gray_float(rgba), to_gray_float(rgb))
    same = np.stack([GRAY8] * 3, axis=-1)
    assert np.allclose(to_gray_float(same), GRAY8, atol=1e-3)
    assert np.array_equal(to_gray_float(GRAY8[..., None]), to_gray_float(GRAY8))


@pytest.mark.parametrize("frame, words", [
    (np.zeros((2, 40, 60, 3)), "got 4 dimension"),
    (np.zeros((4, 40, 60)), "60 channels"),
    (np.zeros(100), "2-D"),
    (np.zeros((40, 60, 2)), "2 channels"),
    (np.zeros((0, 60)), "empty"),
    (np.zeros((8, 60)), "smaller than the minimum"),
    (np.zeros((40, 60), dtype=bool), "boolean"),
    (np.zeros((40, 60), dtype=complex), "complex"),
    (np.array([["a"] * 20] * 20), "unsupported dtype"),
    (np.full((40, 60), np.nan), "NaN"),
    (np.full((40, 60), np.inf), "infinite"),
    (-np.ones((40, 60)), "negative"),
    (np.full((40, 60), 300.0), "up to 300"),
    (np.full((40, 60), 300, dtype=np.int32), "values in [300, 300]"),
    (None, "None"),
])
def test_bad_frames_are_named(frame, words):
    with pytest.raises(ValueError, match="frame X") as info:
        to_gray_float(frame, name="frame X")
    assert words in str(info.value)


def test_size_checks():
    with pytest.raises(ValueError, match="frame A is 60 x 40 pixels but frame B is 61 x 40"):
        check_same_size(np.zeros((40, 60)), np.zeros((40, 61)))
    cam = Camera.from_fov(320, 240)
    with pytest.raises(ValueError, match="60 x 40 pixels but the camera is 320 x 240"):
        check_frame_matches_camera(np.zeros((40, 60)), cam)


def test_working_scale():
    assert working_size(1288, 964, 640) == (640, 479)
    assert working_size(320, 240, 640) == (320, 240)
    assert working_size(1288, 964, None) == (1288, 964)
    big = np.tile(np.arange(1288, dtype=np.float32), (964, 1))
    small = working_image(big, 640)
    assert small.shape == (479, 640)
    assert abs(float(small.mean()) - float(big.mean())) < 1.0
    g = to_gray_float(GRAY8)
    assert working_image(g, 640) is g


def test_read_frame(tmp_path):
    path = tmp_path / "f.png"
    cv2.imwrite(str(path), GRAY8)
    assert np.array_equal(read_frame(path), GRAY8)
    colour = tmp_path / "c.png"
    cv2.imwrite(str(colour), np.stack([GRAY8] * 3, axis=-1))
    assert read_frame(colour).shape == (40, 60)
    with pytest.raises(FileNotFoundError, match="image not found"):
        read_frame(tmp_path / "missing.png")
    junk = tmp_path / "junk.png"
    junk.write_text("not an image")
    with pytest.raises(ValueError, match="cannot read"):
        read_frame(junk)
    with pytest.raises(ValueError, match="is a folder"):
        read_frame(tmp_path)
