"""Mismatched subblocks (eq. 21-22): the position-dependent threshold and N_k."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from kfcore.camera import Camera, rotation
from kfcore.matching.mismatch import classify_blocks, mismatch_threshold
from kfcore.matching.overlap import extract_overlap
from kfcore.matching.subblocks import rebuild_subblocks
from kfcore.sim.synthetic import texture


@settings(max_examples=80, deadline=None)
@given(st.floats(-300, 300), st.floats(-300, 300), st.floats(0, 10), st.floats(0, 5),
       st.floats(0, 5))
def test_threshold_is_the_largest_displacement_of_rotations_up_to_dh_plus_shift(x, y, dh, dx, dy):
    thr = mismatch_threshold([[x, y]], dh_deg=dh, dx_px=dx, dy_px=dy)[0]
    # brute force: displacement of (x, y) under rotations by +-dH_T (the extremes of |.|)
    best = np.zeros(2)
    for t in np.radians(np.linspace(-dh, dh, 201)):
        d = np.abs(rotation(t) @ [x, y] - [x, y])
        best = np.maximum(best, d)
    assert thr[1] >= best[0] + dx - 1e-9 and thr[0] >= best[1] + dy - 1e-9
    assert thr[1] <= best[0] + dx + 1e-6 * (1 + abs(x) + abs(y)) + 1e-3 * abs(y) * dh
    assert thr[0] >= dy and thr[1] >= dx


def test_threshold_grows_towards_the_border():
    thr = mismatch_threshold([[0, 0], [100, 0], [100, 100]], dh_deg=2, dx_px=1, dy_px=1)
    assert np.allclose(thr[0], [1, 1])
    assert thr[1, 0] > thr[0, 0] and thr[2, 1] > thr[1, 1]


def test_classification_statuses():
    img = texture("gravel", size=240)[:240, :320].astype(np.float32)
    cam = Camera.from_fov(320, 240)
    b = np.roll(img, (0, 4), axis=(0, 1))  # every block moved 4 columns
    ov = extract_overlap(img, b, np.hstack([np.eye(2), np.zeros((2, 1))]))
    blocks, _, _ = rebuild_subblocks(ov, b, search_radius=8)
    loose = classify_blocks(blocks, cam, dh_deg=0.0, dx_px=5.0, dy_px=1.0)
    tight = classify_blocks(blocks, cam, dh_deg=0.0, dx_px=3.0, dy_px=1.0)
    moved = blocks.searched & (blocks.displacement[:, 1] == 4) & (blocks.displacement[:, 0] == 0)
    assert moved.sum() > 200
    assert loose.matched[moved].all() and tight.mismatched[moved].all()
    assert (loose.status[~blocks.searched] == "excluded").all()
    assert np.isfinite(loose.threshold).all()
    # a rotation allowance of 3 deg lets the 4-px moves through far enough from the centre
    rot = classify_blocks(blocks, cam, dh_deg=3.0, dx_px=0.0, dy_px=0.0)
    far = np.abs(blocks.centres[:, 1] - cam.cy) > 4.0 / math.sin(math.radians(3.0)) + 1
    assert rot.matched[moved & far].all() and not rot.matched[moved & ~far].any()
