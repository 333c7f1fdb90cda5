"""Overlap extraction: warped A and the mask of pixels both frames see."""

import cv2
import numpy as np
import pytest

from kfcore.matching.overlap import coverage_mask, extract_overlap

RNG = np.random.default_rng(0)
IMG = RNG.uniform(0, 255, (60, 80)).astype(np.float32)


def test_identity_covers_everything_and_copies_a():
    ov = extract_overlap(IMG, IMG, np.hstack([np.eye(2), np.zeros((2, 1))]))
    assert ov.mask.all() and ov.region_a.all() and ov.fraction == 1.0
    assert np.allclose(ov.warped_a, IMG)
    assert ov.region_b is ov.mask


def test_integer_shift_gives_the_exact_region():
    m = np.array([[1.0, 0, 10], [0, 1.0, -5]])  # A's (u, v) lands at (u + 10, v - 5) in B
    ov = extract_overlap(IMG, IMG, m)
    expect = np.zeros_like(ov.mask)
    expect[0:55, 10:80] = True
    assert np.array_equal(ov.mask, expect)
    assert np.allclose(ov.warped_a[0:55, 10:80], IMG[5:60, 0:70])
    assert (ov.warped_a[~ov.mask] == 0).all()
    expect_a = np.zeros_like(ov.region_a)
    expect_a[5:60, 0:70] = True
    assert np.array_equal(ov.region_a, expect_a)
    assert ov.fraction == pytest.approx(55 * 70 / (60 * 80))


def test_rotation_mask_agrees_with_warping_a_ones_image():
    angle = np.radians(25)
    m = cv2.getRotationMatrix2D((40.0, 30.0), 25, 1.0)
    m[:, 2] += [6.0, -3.0]
    ov = extract_overlap(IMG, IMG, m)
    ones = cv2.warpAffine(np.ones_like(IMG), m, (80, 60), flags=cv2.INTER_NEAREST)
    # the two agree except on a one-pixel rim
    disagree = ov.mask != (ones > 0.5)
    assert disagree.mean() < 0.03
    assert ov.mask.sum() > 0.5 * IMG.size
    assert abs(angle) > 0  # the map is a real rotation
    # region in A and mask in B have about the same area (a rigid map)
    assert abs(int(ov.region_a.sum()) - int(ov.mask.sum())) < 0.03 * IMG.size


def test_disjoint_views_have_empty_overlap():
    ov = extract_overlap(IMG, IMG, np.array([[1.0, 0, 200], [0, 1.0, 0]]))
    assert not ov.mask.any() and ov.fraction == 0.0


def test_bad_matrix():
    with pytest.raises(ValueError, match="2x3"):
        extract_overlap(IMG, IMG, np.eye(3))
    with pytest.raises(ValueError, match="not invertible"):
        extract_overlap(IMG, IMG, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="2-D"):
        extract_overlap(IMG[..., None], IMG, np.hstack([np.eye(2), np.zeros((2, 1))]))


def test_coverage_mask_border():
    m = np.hstack([np.eye(2), np.zeros((2, 1))])
    inner = coverage_mask(m, (10, 12), (10, 12), border=1.0)
    assert inner.sum() == 8 * 10 and not inner[0].any() and not inner[:, -1].any()
