"""Loop closures and the pose graph: a corrupted link is undone; the parameters act."""

from __future__ import annotations

import numpy as np
import pytest

from kfcore.mapping.chain import chain_poses, links_from_extraction
from kfcore.mapping.keyframes import extract_keyframes
from kfcore.mapping.params import PoseGraphParams
from kfcore.mapping.pose_graph import refine_poses
from kfcore.matching.params import MatchParams


@pytest.fixture(scope="module")
def corrupted(tiny_map):
    """Keyframes (W = 8) whose second link's heading is 3 degrees off, chained."""
    run, frames, gt, _ = tiny_map
    ex = extract_keyframes(frames, run.camera, window=8)
    links = links_from_extraction(ex)
    assert len(links) >= 4
    bad = links[1]
    bad.relative_pose = bad.relative_pose + np.array([0.0, 0.0, np.radians(3.0)])
    chained = chain_poses(len(ex), links, ex.segments, origin=gt[0])
    return run, ex, links, chained, gt[ex.frame_indices]


def test_loop_closures_undo_a_corrupted_link(corrupted):
    """A link whose heading is 3 degrees off bends the chained map; the extra links
    between non-consecutive keyframes and the pose graph put it back."""
    run, ex, links, chained, true = corrupted
    err_chained = np.hypot(*(chained[:, :2] - true[:, :2]).T).max()
    assert err_chained > 0.08
    graph = refine_poses(ex.images, run.camera, MatchParams(), chained, links, ex.segments)
    assert graph.extra_links and all(l.dst > l.src + 1 for l in graph.extra_links)
    assert graph.cost_after < graph.cost_before
    err = np.hypot(*(graph.poses[:, :2] - true[:, :2]).T).max()
    assert err < 0.5 * err_chained and err < 0.05, (err_chained, err)


def _same(a, b):
    np.testing.assert_array_equal(a.poses, b.poses)
    assert [(l.src, l.dst) for l in a.extra_links] == [(l.src, l.dst) for l in b.extra_links]
    assert (a.n_candidates, a.n_rejected, a.cost_before, a.cost_after) == \
        (b.n_candidates, b.n_rejected, b.cost_before, b.cost_after)


def test_pose_graph_params_default_and_effect(corrupted):
    run, ex, links, chained, _ = corrupted
    args = (ex.images, run.camera, MatchParams(), chained, links, ex.segments)
    default = refine_poses(*args)
    _same(default, refine_poses(*args, pose_graph=PoseGraphParams()))
    # the automatic distance is half the footprint's smaller side: giving it is the same
    sx, sy = run.camera.pixels_per_metre
    auto = 0.5 * min(run.camera.width / sx, run.camera.height / sy)
    _same(default, refine_poses(*args, pose_graph=PoseGraphParams(max_distance_m=auto)))
    # gates nothing passes: every candidate rejected, the chained poses kept
    shut = refine_poses(*args, pose_graph=PoseGraphParams(gate_m=1e-9))
    assert shut.n_candidates == default.n_candidates > 0
    assert shut.n_rejected == shut.n_candidates and shut.extra_links == []
    np.testing.assert_array_equal(shut.poses, chained)
    assert shut.cost_after == shut.cost_before
    # fewer candidates per keyframe: fewer pairs compared
    one = refine_poses(*args, pose_graph=PoseGraphParams(max_candidates=1))
    assert 0 < one.n_candidates < default.n_candidates
    with pytest.raises(ValueError, match="pose_graph must be a PoseGraphParams"):
        refine_poses(*args, pose_graph={"gate_m": 1.0})
