"""Loop closures and a least-squares SE(2) pose graph over the keyframes of a map.

Chaining consecutive links (eq. 24, :mod:`kfcore.mapping.chain`) accumulates
every link's error; a robot that sweeps a room or comes back along a corridor
sees again what earlier keyframes saw. :func:`refine_poses` matches each
keyframe with nearby earlier keyframes, accepts the matches that agree with
the chained poses as extra links (loop closures) and fits all poses to all
links; :class:`kfcore.mapping.params.PoseGraphParams` holds its tunables.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import multiprocessing as mp
import signal

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from kfcore.camera import Camera, relative, wrap_angle
from kfcore.keyframe_map import MapLink
from kfcore.mapping.params import PoseGraphParams
from kfcore.matching.features import compute_features
from kfcore.matching.match import match

__all__ = ["PoseGraphResult", "refine_poses"]


@dataclass
class PoseGraphResult:
    """What :func:`refine_poses` did.

    Attributes
    ----------
    poses : numpy.ndarray, (K, 3)
        Refined global poses.
    extra_links : list of MapLink
        Accepted links between non-consecutive keyframes (loop closures).
    n_candidates : int
        Keyframe pairs compared.
    n_rejected : int
        Matches rejected (too dissimilar, too few points, or inconsistent with
        the chained poses beyond the gates).
    cost_before, cost_after : float
        Weighted squared residual of all links before and after.
    """

    poses: np.ndarray
    extra_links: list
    n_candidates: int
    n_rejected: int
    cost_before: float
    cost_after: float


def _residuals(flat, fixed0, edges, meas, w_xy, w_h):
    poses = np.vstack([fixed0, flat.reshape(-1, 3)])
    pi, pj = poses[edges[:, 0]], poses[edges[:, 1]]
    c, s = np.cos(pi[:, 2]), np.sin(pi[:, 2])
    dx, dy = pj[:, 0] - pi[:, 0], pj[:, 1] - pi[:, 1]
    rx = c * dx + s * dy - meas[:, 0]
    ry = -s * dx + c * dy - meas[:, 1]
    rh = (pj[:, 2] - pi[:, 2] - meas[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return np.concatenate([rx * w_xy, ry * w_xy, rh * w_h])


# what the forked pair matchers read (set by _match_pairs around the pool)
_PAIR_STATE = None


def _match_one(pair):
    images, feats, camera, params = _PAIR_STATE
    i, j = pair
    res = match(images[i], images[j], camera, params, features_a=feats[i], features_b=feats[j])
    if res.relative_pose is None or res.fit is None:
        return None
    return (float(res.similarity), int(res.fit.n_points), float(res.fit.residual_px),
            np.asarray(res.relative_pose, dtype=np.float64))


def _pool_init_pairs():  # pragma: no cover - child process
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)


def _match_pairs(images, feats, camera, params, pairs, *, workers: int = 1):
    """``match`` summaries of keyframe pairs, serially or on forked processes."""
    global _PAIR_STATE

    _PAIR_STATE = (images, feats, camera, params)
    try:
        if workers <= 1 or len(pairs) < 8:
            return [_match_one(p) for p in pairs]
        with mp.get_context("fork").Pool(workers, initializer=_pool_init_pairs) as pool:
            return pool.map(_match_one, pairs, chunksize=8)
    finally:
        _PAIR_STATE = None


def refine_poses(images, camera: Camera, params, poses, links, segments, *,
                 pose_graph: PoseGraphParams | None = None, features=None,
                 workers: int = 1) -> PoseGraphResult:
    """Loop closures and a least-squares SE(2) pose graph over the keyframes.

    Each keyframe is matched with up to ``pose_graph.max_candidates`` earlier,
    non-consecutive keyframes of its segment whose chained positions are
    within ``pose_graph.max_distance_m``; a match is accepted as an extra link
    when its similarity is at least ``min_similarity_share`` of the median
    similarity of the consecutive links, it has ``min_points`` ceiling points,
    and it agrees with the chained poses within ``gate_m`` / ``gate_deg``
    (identical lamps in two rooms cannot close a false loop). All links then
    constrain the poses in a robust (Huber) least-squares fit, keyframe 0
    fixed, each link weighted by ``sigma_m`` and ``sigma_deg``.

    Parameters
    ----------
    images : array_like, (K, H, W) uint8
        The keyframes.
    camera : Camera
    params : kfcore.MatchParams
        The matching of the candidate pairs.
    poses : array_like, (K, 3)
        The chained global poses.
    links : list of MapLink
        The consecutive links (others are ignored).
    segments : array_like, (K,)
        Segment of each keyframe (loops close within a segment).
    pose_graph : PoseGraphParams, optional
        The tunables above (default: ``PoseGraphParams()``).
    features : dict, optional
        Keyframe index -> precomputed features (filled with those computed).
    workers : int
        Forked processes for the candidate matches (same result).

    Returns
    -------
    PoseGraphResult
    """
    pose_graph = PoseGraphParams() if pose_graph is None else pose_graph
    if not isinstance(pose_graph, PoseGraphParams):
        raise ValueError(f"pose_graph must be a PoseGraphParams, got {type(pose_graph).__name__}")
    poses = np.asarray(poses, dtype=np.float64).copy()
    segments = np.asarray(segments)
    k = len(poses)
    max_distance_m = pose_graph.max_distance_m
    if max_distance_m is None:
        # half the ceiling footprint's smaller side: such keyframes overlap a lot
        sx, sy = camera.pixels_per_metre
        max_distance_m = 0.5 * min(camera.width / sx, camera.height / sy)
    base = [l for l in links if l.dst == l.src + 1]
    if k < 3 or not base:
        return PoseGraphResult(poses, [], 0, 0, 0.0, 0.0)
    med_s = float(np.median([l.similarity for l in base]))
    feats = features if features is not None else {}

    def f(n):
        if n not in feats:
            feats[n] = compute_features(images[n], params)
        return feats[n]

    pairs = []
    for j in range(2, k):
        same = np.flatnonzero((segments[:j - 1] == segments[j]))
        if same.size == 0:
            continue
        d = np.hypot(*(poses[same, :2] - poses[j, :2]).T)
        near = same[d <= max_distance_m]
        near = near[np.argsort(d[d <= max_distance_m], kind="stable")][:pose_graph.max_candidates]
        pairs += [(i, j) for i in sorted(near.tolist())]
    for n in sorted({n for pair in pairs for n in pair}):
        f(n)
    outcomes = _match_pairs(images, feats, camera, params, pairs, workers=workers)
    extra, n_rej = [], 0
    for (i, j), out in zip(pairs, outcomes):
        if out is None:
            n_rej += 1
            continue
        sim_, n_points, residual, rel = out
        pred = relative(poses[i], poses[j])
        dpos = float(np.hypot(*(rel[:2] - pred[:2])))
        dang = abs(math.degrees(float(wrap_angle(rel[2] - pred[2]))))
        if (sim_ < pose_graph.min_similarity_share * med_s or n_points < pose_graph.min_points
                or dpos > pose_graph.gate_m or dang > pose_graph.gate_deg):
            n_rej += 1
            continue
        extra.append(MapLink(src=i, dst=j, relative_pose=rel, n_points=n_points,
                             residual_px=residual, similarity=sim_))
    n_cand = len(pairs)
    all_links = base + extra
    edges = np.array([[l.src, l.dst] for l in all_links], dtype=np.int64)
    meas = np.array([l.relative_pose for l in all_links], dtype=np.float64)
    w_xy, w_h = 1.0 / pose_graph.sigma_m, 1.0 / math.radians(pose_graph.sigma_deg)
    x0 = poses[1:].reshape(-1)
    r0 = _residuals(x0, poses[:1], edges, meas, w_xy, w_h)
    if not extra:
        return PoseGraphResult(poses, [], n_cand, n_rej, float(r0 @ r0), float(r0 @ r0))
    # sparsity: each residual depends on the two poses of its link
    m = len(edges)
    sparsity = lil_matrix((3 * m, 3 * (k - 1)), dtype=np.int8)
    for e, (a, b) in enumerate(edges):
        for node in (a, b):
            if node > 0:
                cols = slice(3 * (node - 1), 3 * node)
                for block in range(3):
                    sparsity[block * m + e, cols] = 1
    sol = least_squares(_residuals, x0, args=(poses[:1], edges, meas, w_xy, w_h),
                        jac_sparsity=sparsity, loss="huber", f_scale=3.0, x_scale="jac",
                        max_nfev=200)
    out = np.vstack([poses[:1], sol.x.reshape(-1, 3)])
    out[:, 2] = wrap_angle(out[:, 2])
    r1 = _residuals(sol.x, poses[:1], edges, meas, w_xy, w_h)
    return PoseGraphResult(out, extra, n_cand, n_rej, float(r0 @ r0), float(r1 @ r1))
