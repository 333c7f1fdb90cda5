"""Similarity (eq. 23): Pearson against numpy, and the ordering the issue asks for."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from kfcore.matching.match import match
from kfcore.matching.similarity import pearson
from kfcore.sim.synthetic import CeilingCanvas, make_pair, render_ceiling_view


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.integers(3, 200), elements=st.floats(0, 255)), st.integers(0, 999))
def test_pearson_equals_numpy(x, seed):
    y = x * 0.5 + np.random.default_rng(seed).normal(0, 20, x.shape)
    if np.ptp(x) < 1e-3 or np.ptp(y) < 1e-3:
        return
    # float32 samples, float64 sums: agreement to ~1e-6
    assert pearson(x, y) == pytest.approx(np.corrcoef(x, y)[0, 1], abs=2e-6)


def test_pearson_degenerate():
    assert pearson(np.ones(10), np.arange(10)) == 0.0
    assert pearson([], []) == 0.0
    with pytest.raises(ValueError, match="differ in length"):
        pearson(np.ones(3), np.ones(4))


@pytest.mark.parametrize("tex", ["brick", "gravel", "astronaut", "coffee"])
def test_identical_gt_strong_gt_weak_gt_disjoint(tex):
    """Overlap 100 %, ~90 %, 50 %, ~37 % and none (the canvas' period, 16 m, exceeds the shift)."""
    canvas = CeilingCanvas.tiled(tex, metres=24, tile_metres=8, pixels_per_metre=80)
    s = {}
    for name, shift in (("identical", 0), ("strong", 30), ("half", 160), ("weak", 200),
                        ("disjoint", 430)):
        pair = make_pair(tex, angle_deg=5.0 if shift else 0.0, shift_px=(shift, 0.0),
                         canvas=canvas)
        s[name] = match(pair.frame_a, pair.frame_b, pair.camera).similarity
    assert s["identical"] > s["strong"] > s["half"] > s["weak"] > s["disjoint"], s
    # unrelated textures: nothing in common
    cam = make_pair(tex).camera
    a = render_ceiling_view(canvas, cam, (0, 0, 0))
    b = render_ceiling_view(CeilingCanvas.tiled("coins" if tex != "coins" else "moon"), cam,
                            (0.1, 0.2, 0.3))
    unrelated = match(a, b, cam)
    assert unrelated.similarity < 0.1 * s["half"], (unrelated.similarity, unrelated.reason)
