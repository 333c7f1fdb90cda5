"""Stage 2: ceiling points (eq. 17-19) — matches whose pairwise distances agree in A and B.

Points on the ceiling (one plane at height ``T_z``) move rigidly between two
frames, so the distance between two of them is the same in A and in B
(eq. 17). A point at another height (wall, door, furniture) breaks that
(eq. 18-19). This stage keeps the largest set of matches that agree pairwise.

Algorithm
---------
1. Points are taken as metric offsets from the principal point rescaled to
   pixels of the mean focal length (so distances are isotropic when
   ``fx != fy``); ``D_A``, ``D_B`` are their distance matrices and
   ``E = |D_A - D_B|`` the disagreement matrix.
2. Matches ``i, j`` are consistent when ``E_ij <= tol_px + tol_rel * D_A,ij``.
3. Seeds: the ``n_seeds`` matches with the most consistent partners. For each
   seed, start from the seed and its consistent partners and remove, one at a
   time, the member inconsistent with the most other members (ties: the
   largest total disagreement) until every pair is consistent.
4. The largest set over the seeds wins (ties: the smallest total disagreement).

The result keeps the masks, the disagreement matrix and per-match scores (the
share of the kept points each match disagrees with) for the workbench.

Limitation (inherent to eq. 17-19): the *largest* consistent set wins. When a
plane at another height (a large table top, a shelf) shows more matches than
the ceiling, its points are kept and the ceiling's removed; the rotation is
still right (all horizontal planes turn alike) but the translation has that
plane's scale. ``tests/kfcore/test_ceiling_points.py`` shows both cases on a
rendered two-layer scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kfcore.camera import Camera

__all__ = ["CeilingPoints", "find_ceiling_points", "isotropic_offsets", "greedy_consistent_set"]


@dataclass(frozen=True, eq=False)
class CeilingPoints:
    """Result of :func:`find_ceiling_points`, over the ``M`` matches given.

    Attributes
    ----------
    kept : ndarray, (M,) bool
        Matches used as ceiling points (after the rigid-fit check when built by
        :func:`kfcore.match`).
    removed : ndarray, (M,) bool
        ``~kept``.
    consistent : ndarray, (M,) bool
        The pairwise-consistent set of the distance test alone (eq. 17-19).
    disagreement : ndarray, (M, M) float64
        ``|D_A - D_B|`` in (isotropic) pixels.
    tolerance : ndarray, (M, M) float64
        The tolerance each entry of ``disagreement`` was compared with.
    score : ndarray, (M,) float64
        Share of the consistent set each match is inconsistent with (0 for
        members; close to 1 for a wall point).
    seed : int
        Index of the seed whose set won (-1 when there were fewer than 2 matches).
    """

    kept: np.ndarray
    removed: np.ndarray
    consistent: np.ndarray
    disagreement: np.ndarray
    tolerance: np.ndarray
    score: np.ndarray
    seed: int

    @property
    def n_kept(self) -> int:
        return int(self.kept.sum())

    @property
    def n_removed(self) -> int:
        return int(self.removed.sum())


def isotropic_offsets(points_px: np.ndarray, camera: Camera) -> np.ndarray:
    """Offsets from the principal point, rescaled so both axes use the mean focal length."""
    f = 0.5 * (camera.fx + camera.fy)
    p = np.asarray(points_px, dtype=np.float64) - camera.principal_point
    return p * np.array([f / camera.fx, f / camera.fy])


def _distances(q: np.ndarray) -> np.ndarray:
    # two (M, M) outer differences, squared and summed in place: the same sums as the
    # (M, M, 2) difference tensor reduced over its last axis, bit for bit, with a third
    # of the memory traffic
    dx = np.subtract.outer(q[:, 0], q[:, 0])
    dy = np.subtract.outer(q[:, 1], q[:, 1])
    dx *= dx
    dy *= dy
    dx += dy
    return np.sqrt(dx, out=dx)


def greedy_consistent_set(consistent: np.ndarray, disagreement: np.ndarray,
                          start: np.ndarray) -> np.ndarray:
    """Shrink ``start`` until all its members are pairwise consistent.

    Parameters
    ----------
    consistent : ndarray, (M, M) bool
        Symmetric, True on the diagonal.
    disagreement : ndarray, (M, M) float
        Tie-breaker: among members with equally many inconsistencies, the one
        with the largest total disagreement to the other members goes first.
    start : ndarray, (M,) bool
        Initial members.

    Returns
    -------
    ndarray, (M,) bool
        The members left; every pair of them is consistent.
    """
    return _greedy(_weights(consistent, disagreement), start)


def _weights(consistent: np.ndarray, disagreement: np.ndarray) -> np.ndarray:
    """1 per inconsistency plus the disagreement scaled so that a row's total stays < 1."""
    scale = float(disagreement.sum()) + 1.0
    return (~consistent) + disagreement / scale


def _greedy(weight: np.ndarray, start: np.ndarray, symmetric: bool = False) -> np.ndarray:
    # one key per match: violations inside the set, plus the total disagreement scaled
    # below 1 as the tie-breaker; non-members get -inf so argmax only sees members
    members = start.copy()
    key = weight[:, members].sum(axis=1)
    key[~members] = -np.inf
    while True:
        worst = int(key.argmax())
        if key[worst] < 1.0:  # no violation left (the tie-breaker part is < 1)
            break
        members[worst] = False
        # a symmetric weight's row is its column, and contiguous
        key -= weight[worst] if symmetric else weight[:, worst]
        key[worst] = -np.inf
    return members


def find_ceiling_points(points_a, points_b, camera: Camera, *, tolerance_px: float = 3.0,
                        tolerance_rel: float = 0.02, n_seeds: int = 4) -> CeilingPoints:
    """Largest set of matches whose pairwise distances agree between A and B.

    Parameters
    ----------
    points_a, points_b : array_like, (M, 2)
        Pixel coordinates ``(u, v)`` of the matched keypoints in A and in B.
    camera : Camera
        The camera of these pixel coordinates (working scale).
    tolerance_px, tolerance_rel : float
        Consistency test ``|D_A - D_B| <= tolerance_px + tolerance_rel * D_A``.
    n_seeds : int
        How many seeds of the consistent-set search to try.

    Returns
    -------
    CeilingPoints
        ``kept == consistent`` here; :func:`kfcore.match` may drop a few more
        after the rigid fit.

    Raises
    ------
    ValueError
        When the point arrays do not have shape (M, 2) with the same M, or hold NaN.
    """
    pa = np.asarray(points_a, dtype=np.float64)
    pb = np.asarray(points_b, dtype=np.float64)
    if pa.ndim != 2 or pa.shape[1:] != (2,) or pb.shape != pa.shape:
        raise ValueError(f"points_a and points_b must both have shape (M, 2), got {pa.shape} "
                         f"and {pb.shape}")
    if not (np.isfinite(pa).all() and np.isfinite(pb).all()):
        raise ValueError("ceiling point coordinates contain NaN or infinite values")
    m = pa.shape[0]
    if m < 2:
        z = np.zeros(m, dtype=bool)
        return CeilingPoints(kept=z, removed=~z, consistent=z.copy(),
                             disagreement=np.zeros((m, m)), tolerance=np.zeros((m, m)),
                             score=np.ones(m), seed=-1)
    qa, qb = isotropic_offsets(pa, camera), isotropic_offsets(pb, camera)
    da = _distances(qa)
    e = _distances(qb)
    np.subtract(da, e, out=e)
    np.abs(e, out=e)
    tol = tolerance_rel * da
    tol += tolerance_px
    consistent = e <= tol
    degree = consistent.sum(axis=1)
    n_seeds = min(int(n_seeds), m)
    seeds = np.argsort(-degree, kind="stable")[:n_seeds]
    weight = _weights(consistent, e)
    best, best_key, best_seed = None, None, -1
    starts, ends = [], []
    for s in seeds:
        if best is not None and degree[s] < best.sum():
            continue  # its set cannot be larger than the best one
        start = consistent[s]
        # the search is deterministic: a start set already tried ends in the same set,
        # and a set already scored has a key that cannot beat the best one (at least
        # its own); both are skipped without changing the winner
        if any(np.array_equal(start, other) for other in starts):
            continue
        starts.append(start)
        members = _greedy(weight, start, symmetric=True)   # da, db, e are symmetric
        n_members = int(members.sum())
        if best_key is not None and n_members < best_key[0]:
            continue  # a smaller set loses whatever its total disagreement
        if any(np.array_equal(members, other) for other in ends):
            continue
        ends.append(members)
        # e[members][:, members] is the array e[np.ix_(members, members)], element for
        # element in the same order: the same sum
        key = (n_members, -float(e[members][:, members].sum()))
        if best_key is None or key > best_key:
            best, best_key, best_seed = members, key, int(s)
    n_best = max(int(best.sum()), 1)
    score = (~consistent[:, best]).sum(axis=1) / n_best
    return CeilingPoints(kept=best.copy(), removed=~best, consistent=best, disagreement=e,
                         tolerance=tol, score=score.astype(np.float64), seed=best_seed)
