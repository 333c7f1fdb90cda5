"""The robust SE(2) pose-graph solve (kfcore.mapping.graph_solver): known answers and a brute-force check."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from kfcore.camera import compose, relative
from kfcore.mapping.graph_solver import link_jacobian, link_residuals, solve_pose_graph

SIGMA_M, SIGMA_H = 0.02, math.radians(0.5)


def _square_loop(n_side=5, side=4.0):
    """True poses around a square, driving forward and turning 90 degrees at the corners."""
    poses = [np.zeros(3)]
    step = side / n_side
    for corner in range(4):
        for j in range(n_side):
            turn = math.pi / 2 if j == n_side - 1 else 0.0
            poses.append(compose(poses[-1], [step, 0.0, turn]))
    return np.array(poses[:-1])


def _problem(truth, noise_seed=0, noise=0.01):
    rng = np.random.default_rng(noise_seed)
    k = len(truth)
    edges = [(i, i + 1) for i in range(k - 1)]
    meas = [relative(truth[i], truth[j]) + rng.normal(0, [noise, noise, noise / 5])
            for i, j in edges]
    return edges, meas


def _chain(start, edges, meas):
    poses = [np.asarray(start, float)]
    for (i, j), m in zip(edges, meas):
        poses.append(compose(poses[i], m))
    return np.array(poses)


def _weights(n):
    return np.tile([1 / SIGMA_M, 1 / SIGMA_H], (n, 1))


def test_a_true_closure_pulls_the_drifted_chain_back():
    truth = _square_loop()
    edges, meas = _problem(truth, noise=0.03)
    chained = _chain(truth[0], edges, meas)
    k = len(truth)
    closure = (k - 1, 0)
    edges2 = edges + [closure]
    meas2 = meas + [relative(truth[k - 1], truth[0])]
    sol = solve_pose_graph(chained, edges2, meas2, _weights(len(edges2)), gauges=[0],
                           switchable=[False] * len(edges) + [True])
    err_before = np.hypot(*(chained[:, :2] - truth[:, :2]).T)
    err_after = np.hypot(*(sol.poses[:, :2] - truth[:, :2]).T)
    assert err_after[-1] < 0.3 * err_before[-1]          # the loop's end comes back
    assert err_after.max() < err_before.max()
    assert sol.switched_off == []


def test_an_injected_wrong_closure_is_switched_off():
    """A closure that says the loop ends 3 m away (one period of a repeated pattern) is turned off."""
    truth = _square_loop()
    edges, meas = _problem(truth, noise=0.005)
    chained = _chain(truth[0], edges, meas)
    k = len(truth)
    good = [(k - 1, 0), (k - 2, 0), (k - 1, 1)]
    good_meas = [relative(truth[i], truth[j]) for i, j in good]
    wrong = (10, 0)
    wrong_meas = relative(truth[10], truth[0]) + np.array([3.0, 0.0, 0.0])
    all_edges = edges + good + [wrong]
    all_meas = meas + good_meas + [wrong_meas]
    switchable = [False] * len(edges) + [True] * (len(good) + 1)
    sol = solve_pose_graph(chained, all_edges, all_meas, _weights(len(all_edges)), gauges=[0],
                           switchable=switchable)
    assert [pos for pos, _ in sol.switched_off] == [len(all_edges) - 1]
    assert np.hypot(*(sol.poses[:, :2] - truth[:, :2]).T).max() < 0.05


def test_chain_covariance_grows_as_the_sum_of_the_links():
    """Straight chain along x: var(x_n) = n sigma_m^2 exactly (linear in x at heading 0)."""
    n = 12
    truth = np.array([[0.3 * i, 0.0, 0.0] for i in range(n + 1)])
    edges = [(i, i + 1) for i in range(n)]
    meas = [relative(truth[i], truth[i + 1]) for i in range(n)]
    sol = solve_pose_graph(truth, edges, meas, _weights(n), gauges=[0], switchable=[False] * n)
    var_x = sol.covariances[:, 0, 0]
    np.testing.assert_allclose(var_x, SIGMA_M ** 2 * np.arange(n + 1), rtol=1e-6, atol=1e-12)
    # heading error of earlier links adds lateral variance: sum over links of (lever arm)^2
    expect_y = [SIGMA_M ** 2 * i + SIGMA_H ** 2 * sum((0.3 * (i - m)) ** 2 for m in range(1, i))
                for i in range(n + 1)]
    np.testing.assert_allclose(sol.covariances[:, 1, 1], expect_y, rtol=1e-5, atol=1e-12)
    assert np.all(sol.covariances[0] == 0.0)


def test_an_unanchored_segment_is_held_by_its_own_gauge():
    truth = np.array([[0.3 * i, 0.0, 0.0] for i in range(6)])
    edges = [(0, 1), (1, 2), (3, 4), (4, 5)]       # 2 -> 3 is a break, nothing anchors 3
    meas = [relative(truth[i], truth[j]) for i, j in edges]
    start = truth.copy()
    start[3:] += [5.0, 5.0, 0.0]                    # its own frame
    sol = solve_pose_graph(start, edges, meas, _weights(4), gauges=[0, 3], switchable=[False] * 4)
    np.testing.assert_allclose(sol.poses[3], start[3], atol=1e-9)
    assert np.isfinite(sol.covariances).all()
    assert sol.covariances[5, 0, 0] == pytest.approx(2 * SIGMA_M ** 2, rel=1e-6)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), k=st.integers(2, 6))
def test_property_the_jacobian_matches_finite_differences(seed, k):
    rng = np.random.default_rng(seed)
    poses = rng.normal(0, 2, (k, 3))
    edges = np.array([(i, (i + 1 + int(rng.integers(0, k - 1))) % k) for i in range(k)])
    edges = edges[edges[:, 0] != edges[:, 1]]
    if not len(edges):
        return
    meas = rng.normal(0, 1, (len(edges), 3))
    w = np.tile([3.0, 7.0], (len(edges), 1))
    jac = link_jacobian(poses, edges, w, k).toarray()
    eps = 1e-6
    num = np.zeros_like(jac)
    for c in range(3 * k):
        d = np.zeros(3 * k)
        d[c] = eps
        rp = link_residuals((poses.reshape(-1) + d).reshape(-1, 3), edges, meas, w).reshape(-1)
        rm = link_residuals((poses.reshape(-1) - d).reshape(-1, 3), edges, meas, w).reshape(-1)
        diff = rp - rm
        diff[2::3] = (diff[2::3] + np.pi) % (2 * np.pi) - np.pi   # wrapped heading residual
        num[:, c] = diff / (2 * eps)
    np.testing.assert_allclose(jac, num, atol=1e-5)
