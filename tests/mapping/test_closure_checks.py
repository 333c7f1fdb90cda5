"""The checks a loop closure passes before it enters the pose graph (kfcore.mapping.pose_graph)."""

from __future__ import annotations

import math

import numpy as np

from kfcore.camera import compose, relative
from kfcore.mapping.params import PoseGraphParams
from kfcore.mapping.pose_graph import _confirmations, _global_error, _mahalanobis

SIGMA_M, SIGMA_H = 0.02, math.radians(0.5)


def _chain_cov(n_links):
    """Covariance of a keyframe n links down a straight chain (x variance only, roughly)."""
    return np.diag([n_links * SIGMA_M ** 2, n_links * SIGMA_M ** 2, n_links * SIGMA_H ** 2])


def test_the_error_of_a_closure_is_where_it_puts_the_keyframe_minus_the_chain():
    pose_i, pose_j = np.array([1.0, 2.0, 0.5]), np.array([3.0, 1.0, -0.2])
    rel = relative(pose_i, pose_j)
    np.testing.assert_allclose(_global_error(pose_i, pose_j, rel), 0.0, atol=1e-12)
    shifted = compose(pose_i, rel + np.array([0.0, 0.0, 0.0]))
    shifted[0] += 0.3
    np.testing.assert_allclose(_global_error(pose_i, shifted, rel), [-0.3, 0.0, 0.0],
                               atol=1e-12)


def test_a_closure_one_period_off_is_far_beyond_the_uncertainty_a_drift_correction_is_not():
    pose_i = np.zeros(3)
    cov_i, cov_j = _chain_cov(0), _chain_cov(40)          # 40 links: sigma about 0.13 m
    drift = np.array([0.2, -0.1, math.radians(1.0)])      # what 40 links may drift
    period = np.array([3.5, 0.0, 0.0])
    d2_drift = _mahalanobis(drift, cov_i, cov_j, pose_i, SIGMA_M, SIGMA_H)
    d2_period = _mahalanobis(period, cov_i, cov_j, pose_i, SIGMA_M, SIGMA_H)
    gate = PoseGraphParams().chi2_gate
    assert d2_drift < gate < d2_period
    # the same 0.2 m error after 2 links is far beyond what 2 links can drift
    assert _mahalanobis(drift, cov_i, _chain_cov(2), pose_i, SIGMA_M, SIGMA_H) > gate


def test_a_closure_needs_a_neighbouring_pair_asking_the_same_correction():
    params = PoseGraphParams()
    same = np.array([0.10, 0.02, 0.0])
    candidates = [(3, 40, same), (4, 41, same + 0.01), (20, 60, np.array([0.5, 0.0, 0.0])),
                  (5, 42, np.array([1.0, 0.0, 0.0]))]
    counts = _confirmations(candidates, params)
    assert counts.tolist() == [1, 1, 0, 0]
    # neighbours farther than confirm_keyframes do not count
    far = [(3, 40, same), (9, 41, same)]
    assert _confirmations(far, params).tolist() == [0, 0]


def test_loop_closure_error_is_the_chain_s_drift_over_the_distance_travelled():
    from kfcore.keyframe_map import MapLink
    from kfcore.mapping.pose_graph import loop_closure_errors

    # 21 keyframes 0.5 m apart: 10 m travelled; the chain ends 0.1 m off where a closure
    # from keyframe 0 puts keyframe 20
    chain = np.array([[0.5 * i, 0.0, 0.0] for i in range(21)])
    links = [MapLink(src=i, dst=i + 1, relative_pose=[0.5, 0.0, 0.0], n_points=20,
                     residual_px=0.2, similarity=50.0) for i in range(20)]
    closure = MapLink(src=0, dst=20, relative_pose=[10.1, 0.0, 0.0], n_points=20,
                      residual_px=0.2, similarity=50.0)
    short = MapLink(src=0, dst=4, relative_pose=[2.0, 0.0, 0.0], n_points=20, residual_px=0.2,
                    similarity=50.0)
    out = loop_closure_errors(chain, links, [closure, short])
    assert len(out) == 1                          # the 2 m closure spans less than 5 m
    assert out[0]["travel_m"] == 10.0 and abs(out[0]["error_m"] - 0.1) < 1e-12
    assert abs(out[0]["share"] - 0.01) < 1e-12
