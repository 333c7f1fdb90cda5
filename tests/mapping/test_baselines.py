"""Baselines: keyframes every k frames, and feature-only (ORB RANSAC inliers) localization."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, strategies as st

from kfcore.mapping.baselines import FeatureOnlyLocalizer, every_k_indices, every_k_map


@given(st.integers(1, 2000), st.integers(1, 200))
def test_every_k_indices(n_frames, n_keyframes):
    if n_keyframes > n_frames:
        with pytest.raises(ValueError, match="cannot pick"):
            every_k_indices(n_frames, n_keyframes)
        return
    idx = every_k_indices(n_frames, n_keyframes)
    assert idx.size == n_keyframes and idx[0] == 0 and idx[-1] < n_frames
    assert (np.diff(idx) > 0).all()
    gaps = np.diff(idx)
    if gaps.size:
        assert gaps.max() - gaps.min() <= 1          # evenly spaced: k or k + 1


@pytest.fixture(scope="module")
def tiny():
    from kfcore import sim

    study = sim.simulate("tiny", run="study")
    other = sim.simulate("tiny", run="localize")
    frames = [study.render(i) for i in range(len(study))]
    gt = study.groundtruth[["x", "y", "heading"]].to_numpy(float)
    return study, other, frames, gt


def test_every_k_map_has_the_count_and_true_poses(tiny):
    study, _, frames, gt = tiny
    kmap = every_k_map(frames, study.camera, n_keyframes=6, origin=gt[0])
    assert len(kmap) == 6
    np.testing.assert_array_equal(kmap.frame_indices, every_k_indices(len(frames), 6))
    assert kmap.params["baseline"]["name"] == "every_k"
    assert kmap.windows == []
    err = np.hypot(*(kmap.poses[:, :2] - gt[kmap.frame_indices, :2]).T)
    assert err.max() < 0.1, err


def test_every_k_map_breaks_when_keyframes_do_not_overlap(tiny):
    study, _, frames, gt = tiny
    # a covered camera between two views: nothing links the keyframes
    flat = np.full_like(frames[0], 100)
    kmap = every_k_map([frames[0], flat], study.camera, n_keyframes=2, origin=gt[0])
    assert kmap.segments.tolist() == [0, 1] and kmap.links == []
    assert kmap.provenance["segment_anchors"][0]["anchored_to"] is None


def test_feature_only_localizes_a_frame(tiny):
    study, other, frames, gt = tiny
    kmap = every_k_map(frames, study.camera, n_keyframes=6, origin=gt[0])
    loc = FeatureOnlyLocalizer(kmap)
    truth = other.groundtruth[["x", "y", "heading"]].to_numpy(float)
    for i in (10, 40):
        r = loc.localize(other.render(i), frame_index=i)
        assert r.localized and r.similarity >= loc.min_similarity
        assert r.keyframe == int(np.argmax(r.similarities))
        assert np.hypot(*(r.pose[:2] - truth[i, :2])) < 0.1
    r = loc.localize(np.full((240, 320), 77, np.uint8))
    assert not r.localized and r.pose is None and "inliers" in r.reason


def test_bad_arguments(tiny):
    study, _, frames, gt = tiny
    with pytest.raises(ValueError, match="n_keyframes"):
        every_k_map(frames[:5], study.camera, n_keyframes=0)
    with pytest.raises(ValueError, match="n_frames"):
        every_k_map(iter(frames[:5]), study.camera, n_keyframes=2)
    kmap = every_k_map(frames[:10], study.camera, n_keyframes=2, origin=gt[0])
    with pytest.raises(ValueError, match="min_inliers"):
        FeatureOnlyLocalizer(kmap, min_inliers=1)
    with pytest.raises(ValueError, match="160 x 120"):
        FeatureOnlyLocalizer(kmap).localize(np.zeros((120, 160), np.uint8))
