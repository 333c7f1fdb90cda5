"""Map assembly: build_map against simulated ground truth, cancellation, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from kfcore.camera import Camera, compose
from kfcore.keyframe_map import KeyframeMap
from kfcore.mapping.build import build_map
from kfcore.mapping.keyframes import Cancelled


def test_build_map_poses_match_ground_truth(tiny_map):
    run, frames, gt, kmap = tiny_map
    assert isinstance(kmap, KeyframeMap) and len(kmap) >= 3
    kmap.validate()
    true = gt[kmap.frame_indices]
    err = np.hypot(*(kmap.poses[:, :2] - true[:, :2]).T)
    assert err.max() < 0.05, err
    dh = np.abs((kmap.poses[:, 2] - true[:, 2] + np.pi) % (2 * np.pi) - np.pi)
    assert np.degrees(dh).max() < 1.0
    # links: the chain of consecutive keyframes, verified, with their quality; the loop
    # closures (found by appearance too) verified or kept with why not; every used link
    # consistent with the poses of the pose graph
    chain = [l for l in kmap.links if l.kind == "chain"]
    assert [(l.src, l.dst) for l in chain] == [(n, n + 1) for n in range(len(kmap) - 1)]
    assert all(l.verified and l.note.startswith("verified") for l in chain)
    assert {l.kind for l in kmap.links} <= {"chain", "closure"}
    for l in kmap.links:
        assert l.n_points >= 6 and l.similarity > 0 and 0 <= l.residual_px < 3
        assert l.verified or l.note
    for l in kmap.used_links:
        np.testing.assert_allclose(compose(kmap.poses[l.src], l.relative_pose)[:2],
                                   kmap.poses[l.dst][:2], atol=0.01)
    assert kmap.params["keyframes"] == {"window": 15, "ratio": 0.5}
    assert kmap.params["match"]["feature_type"] == "orb"
    prov = kmap.provenance
    assert prov["command"] == "test" and prov["software"] == "kfmap" and prov["created"]
    assert prov["origin"] == pytest.approx(gt[0].tolist())


def test_build_map_cancel(tiny_map):
    run, frames, *_ = tiny_map

    class Flag:
        def is_set(self):
            return True

    with pytest.raises(Cancelled):
        build_map(frames[:20], run.camera, window=5, cancel=Flag())


def test_build_map_rejects_frames_of_another_camera(tiny_map):
    run, frames, *_ = tiny_map
    small = Camera.from_fov(160, 120, ceiling_height=2.0)
    with pytest.raises(ValueError, match="320 x 240 pixels but the camera is 160 x 120"):
        build_map(frames[:5], small, window=3)
    with pytest.raises(ValueError, match="origin"):
        build_map(frames[:5], run.camera, window=3, origin=(0, 0))
