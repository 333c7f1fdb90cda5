"""Chaining: SE(2) composition along the links with the global heading, segment starts."""

from __future__ import annotations

import numpy as np

from kfcore.camera import compose, relative
from kfcore.keyframe_map import MapLink
from kfcore.mapping.chain import chain_poses


def test_chain_poses_composes_with_the_global_heading():
    truth = np.array([[1.0, 2.0, 0.3], [2.0, 2.5, 1.2], [1.5, 3.5, 2.8], [0.5, 3.0, -2.0]])
    links = [MapLink(n, n + 1, relative(truth[n], truth[n + 1]), 20, 0.5, 100.0)
             for n in range(3)]
    poses = chain_poses(4, links, np.zeros(4, int), origin=truth[0])
    np.testing.assert_allclose(poses[:, :2], truth[:, :2], atol=1e-12)
    np.testing.assert_allclose(np.cos(poses[:, 2] - truth[:, 2]), 1.0, atol=1e-12)


def test_chain_poses_new_segment_takes_its_anchor_or_the_previous_pose():
    links = [MapLink(0, 1, np.array([1.0, 0, 0]), 10, 0.1, 5.0)]
    seg = np.array([0, 0, 1, 1])
    links.append(MapLink(2, 3, np.array([0.0, 1.0, 0]), 10, 0.1, 5.0))
    p = chain_poses(4, links, seg, origin=(0, 0, 0))
    np.testing.assert_allclose(p[2], p[1])                    # no anchor: previous pose
    np.testing.assert_allclose(p[3], compose(p[2], [0, 1, 0]))
    p = chain_poses(4, links, seg, origin=(0, 0, 0), anchors={2: np.array([5.0, 5.0, 0.0])})
    np.testing.assert_allclose(p[3], [5.0, 6.0, 0.0])
