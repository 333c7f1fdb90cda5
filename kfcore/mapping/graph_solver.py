"""The SE(2) least-squares solve of a keyframe pose graph, its robust switch-off and its marginals.

Every link ``src -> dst`` with relative pose ``m`` gives three residuals,
weighted by the link's standard deviations::

    r_xy = (R(-h_src) (p_dst - p_src) - m_xy) / sigma_m
    r_h  = wrap(h_dst - h_src - m_h) / sigma_h

The first keyframe of every segment that nothing anchors to the rest is held
by a stiff prior (its pose is the gauge of that segment); keyframe 0 is one of
them. :func:`solve_pose_graph` minimises the residuals (Huber loss), then
switches off, one at a time, the *switchable* link (a loop closure or an
anchor, never a chain link) whose normalised residual is the largest above
``chi2_gate``, and solves again, until every switchable link left agrees
with the others: a wrong closure cannot pull the map, it is turned off and
recorded (the robust methods of the field: switchable constraints, GNC).

The covariance of every pose is the inverse of the Gauss-Newton information
``J^T J`` at the solution (the marginals of the linearised problem), in m^2 and
rad^2, relative to the gauge of its segment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import csr_matrix, vstack

from kfcore.camera import wrap_angle

__all__ = ["GraphSolution", "solve_pose_graph", "link_residuals", "link_jacobian",
           "marginal_covariances", "PRIOR_SIGMA"]

#: Standard deviation of the prior that holds a segment's gauge keyframe (m and rad).
PRIOR_SIGMA = 1e-6


@dataclass
class GraphSolution:
    """What :func:`solve_pose_graph` found.

    Attributes
    ----------
    poses : (K, 3)
    covariances : (K, 3, 3)
        Marginal covariance of each pose (zero for the gauge keyframes).
    switched_off : list of (int, float)
        Links turned off by the robust solve, in order: ``(link position,
        normalised squared residual when it was turned off)``.
    cost_before, cost_after : float
        Sum of squared weighted residuals of the links in use, before and after.
    normalised_residuals : (L,)
        Squared weighted residual of each link at the solution (3 degrees of freedom).
    """

    poses: np.ndarray
    covariances: np.ndarray
    switched_off: list
    cost_before: float
    cost_after: float
    normalised_residuals: np.ndarray


def link_residuals(poses, edges, meas, weights) -> np.ndarray:
    """Weighted residuals ``(L, 3)`` of links ``edges (L, 2)`` with measurements ``meas (L, 3)``.

    ``weights (L, 2)``: ``1 / sigma_m`` and ``1 / sigma_h`` of each link.
    """
    pi, pj = poses[edges[:, 0]], poses[edges[:, 1]]
    c, s = np.cos(pi[:, 2]), np.sin(pi[:, 2])
    dx, dy = pj[:, 0] - pi[:, 0], pj[:, 1] - pi[:, 1]
    rx = (c * dx + s * dy - meas[:, 0]) * weights[:, 0]
    ry = (-s * dx + c * dy - meas[:, 1]) * weights[:, 0]
    rh = wrap_angle(pj[:, 2] - pi[:, 2] - meas[:, 2]) * weights[:, 1]
    return np.column_stack([rx, ry, rh])


def link_jacobian(poses, edges, weights, n_poses: int) -> csr_matrix:
    """Sparse Jacobian ``(3 L, 3 K)`` of :func:`link_residuals` (rows link-major: x, y, h)."""
    pi, pj = poses[edges[:, 0]], poses[edges[:, 1]]
    c, s = np.cos(pi[:, 2]), np.sin(pi[:, 2])
    dx, dy = pj[:, 0] - pi[:, 0], pj[:, 1] - pi[:, 1]
    wm, wh = weights[:, 0], weights[:, 1]
    rows, cols, vals = [], [], []
    n = len(edges)
    base = 3 * np.arange(n)

    def put(r, node_col, v):
        rows.append(base + r)
        cols.append(node_col)
        vals.append(v)

    i3, j3 = 3 * edges[:, 0], 3 * edges[:, 1]
    # r_x = c dx + s dy
    put(0, i3, -c * wm); put(0, i3 + 1, -s * wm); put(0, i3 + 2, (-s * dx + c * dy) * wm)
    put(0, j3, c * wm); put(0, j3 + 1, s * wm)
    # r_y = -s dx + c dy
    put(1, i3, s * wm); put(1, i3 + 1, -c * wm); put(1, i3 + 2, (-c * dx - s * dy) * wm)
    put(1, j3, -s * wm); put(1, j3 + 1, c * wm)
    # r_h = h_j - h_i
    put(2, i3 + 2, -wh); put(2, j3 + 2, wh)
    return csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(3 * n, 3 * n_poses))


def _residual_vector(flat, edges, meas, weights, gauges, gauge_poses):
    poses = flat.reshape(-1, 3)
    r = link_residuals(poses, edges, meas, weights).reshape(-1)
    prior = (poses[gauges] - gauge_poses)
    prior[:, 2] = wrap_angle(prior[:, 2])
    return np.concatenate([r, prior.reshape(-1) / PRIOR_SIGMA])


def _jacobian(flat, edges, meas, weights, gauges, gauge_poses):
    poses = flat.reshape(-1, 3)
    k = len(poses)
    jl = link_jacobian(poses, edges, weights, k)
    g = len(gauges)
    rows = np.arange(3 * g)
    cols = (3 * np.asarray(gauges)[:, None] + np.arange(3)[None, :]).reshape(-1)
    jp = csr_matrix((np.full(3 * g, 1.0 / PRIOR_SIGMA), (rows, cols)), shape=(3 * g, 3 * k))
    return vstack([jl, jp]).tocsr()


def marginal_covariances(poses, edges, weights, gauges) -> np.ndarray:
    """``(K, 3, 3)`` marginal covariances: the diagonal blocks of ``(J^T J)^-1``."""
    k = len(poses)
    flat = np.asarray(poses, np.float64).reshape(-1)
    jac = _jacobian(flat, edges, np.zeros((len(edges), 3)), weights, gauges, poses[gauges])
    info = (jac.T @ jac).toarray()
    try:
        inv = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        inv = np.linalg.pinv(info)
    cov = np.stack([inv[3 * i:3 * i + 3, 3 * i:3 * i + 3] for i in range(k)])
    cov = 0.5 * (cov + cov.transpose(0, 2, 1))
    cov[gauges] = 0.0
    return cov


def solve_pose_graph(poses, edges, meas, weights, *, gauges, switchable,
                     chi2_gate: float = 16.27, max_switch_offs: int | None = None,
                     max_nfev: int = 200) -> GraphSolution:
    """Solve, switch wrong switchable links off, and compute the marginals (module docstring).

    Parameters
    ----------
    poses : (K, 3)
        Initial poses (the chained ones).
    edges : (L, 2) int
    meas : (L, 3)
    weights : (L, 2)
        ``1 / sigma_m``, ``1 / sigma_h`` of each link.
    gauges : sequence of int
        Keyframes held at their initial pose (the first of each unanchored segment).
    switchable : (L,) bool
        Links the robust solve may turn off (closures, anchors).
    chi2_gate : float
        A switchable link whose squared weighted residual (3 degrees of
        freedom) stays above this is turned off (16.27: 99.9 %).
    max_switch_offs : int, optional
        At most this many switch-offs (default: every switchable link).
    """
    poses = np.asarray(poses, np.float64).copy()
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    meas = np.asarray(meas, np.float64).reshape(-1, 3)
    weights = np.asarray(weights, np.float64).reshape(-1, 2)
    switchable = np.asarray(switchable, bool).reshape(-1)
    gauges = np.asarray(sorted(set(int(g) for g in gauges)), np.int64)
    gauge_poses = poses[gauges].copy()
    active = np.ones(len(edges), bool)
    switched: list = []

    def cost(p, mask):
        r = link_residuals(p, edges[mask], meas[mask], weights[mask])
        return float((r ** 2).sum())

    cost_before = cost(poses, active) if len(edges) else 0.0
    limit = int(switchable.sum()) if max_switch_offs is None else int(max_switch_offs)
    current = poses
    while True:
        if active.any():
            args = (edges[active], meas[active], weights[active], gauges, gauge_poses)
            sol = least_squares(_residual_vector, current.reshape(-1), jac=_jacobian, args=args,
                                loss="huber", f_scale=3.0, x_scale="jac", max_nfev=max_nfev)
            current = sol.x.reshape(-1, 3)
        norm = (link_residuals(current, edges, meas, weights) ** 2).sum(axis=1)
        candidates = np.flatnonzero(active & switchable & (norm > chi2_gate))
        if candidates.size == 0 or len(switched) >= limit:
            break
        worst = int(candidates[np.argmax(norm[candidates])])
        active[worst] = False
        switched.append((worst, float(norm[worst])))
    current = current.copy()
    current[:, 2] = wrap_angle(current[:, 2])
    cov = marginal_covariances(current, edges[active], weights[active], gauges)
    return GraphSolution(poses=current, covariances=cov, switched_off=switched,
                         cost_before=cost_before, cost_after=cost(current, active),
                         normalised_residuals=norm)
