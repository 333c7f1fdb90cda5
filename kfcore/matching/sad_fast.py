"""The fast block search (``method="fast"``): successive elimination, exact.

Seed an upper bound with exact SADs, drop every candidate whose tile-sum lower
bound exceeds it, compute the exact SAD of the survivors (see
:mod:`kfcore.matching.sad` for the method and the tie rule). Radius search:
``_fast_radius``; exhaustive search: ``_fast_exhaustive``.

Package-internal: the kernels behind :class:`kfcore.matching.sad.BlockSearcher`;
nothing here is public API (hence the empty ``__all__``).
"""

from __future__ import annotations

import cv2
import numpy as np

from kfcore.matching.sad_bounds import _TileBounds, _transposed
from kfcore.matching.sad_inputs import _CHUNK_ELEMENTS, window_view
from kfcore.matching.sad_tables import _padded

__all__: list[str] = []


def _pick_best(n_blocks, kk, cc, val):
    """Per block, the lowest value; among equal values the lowest candidate index."""
    if val.dtype in (np.uint16, np.int32) and (not len(cc) or int(cc.max()) < 2**31):
        # integer SADs (< 2**31) and candidate indices (< 2**31): (value, index) pairs
        # order exactly as the int64 keys value * 2**32 + index, so one minimum does both
        key = (val.astype(np.int64) << 32) | cc.astype(np.int64)
        best = np.full(n_blocks, np.iinfo(np.int64).max)
        np.minimum.at(best, kk, key)
        found = best != np.iinfo(np.int64).max
        best_v = np.where(found, (best >> 32).astype(np.float64), np.inf)
        best_c = np.where(found, best & 0xFFFFFFFF, 0)
        return best_c, best_v
    best_v = np.full(n_blocks, np.inf)
    np.minimum.at(best_v, kk, val.astype(np.float64))      # exact: SADs are < 2**53
    tie = val == best_v[kk]
    best_c = np.full(n_blocks, np.iinfo(np.int64).max)
    np.minimum.at(best_c, kk[tie], cc[tie].astype(np.int64))
    best_c[~np.isfinite(best_v)] = 0
    return best_c, best_v


def _eliminate(arith, blocks, kk, rows, cols, upper, levels):
    """Successive elimination of candidates (kk, rows, cols) against ``upper`` per block.

    ``kk`` index ``upper`` and the bounds' blocks; ``blocks[kk]`` are the blocks of A.
    """
    for bounds in levels:
        if not len(kk):
            break
        lb = bounds.at(kk, rows, cols)
        keep = lb <= upper[kk] + arith.tol
        kk, rows, cols = kk[keep], rows[keep], cols[keep]
    return kk, rows, cols, arith.exact(blocks[kk], rows, cols)


#: survivors per block of the coarse bound above which the fine (2x2 tiles) bound is used
_FINE_BOUND_MIN = 6


class _CandidateMask:
    """The legal positions ``ok`` of a block in B, and the legal displacements of blocks.

    Most blocks of a search lie well inside the overlap: every displacement of
    their window is legal. :meth:`window` finds them from a box count over
    ``ok`` (an integral image, kept per radius) and gathers the legal
    displacements of the other ("edge") blocks only.
    """

    def __init__(self, ok: np.ndarray):
        self.ok = ok
        self.all = bool(ok.all())
        self._padded = {}

    def _padded_ok(self, radius):
        """``ok`` padded by ``radius`` with False, and the integral image of that."""
        if radius not in self._padded:
            pad = _padded(self.ok, ((radius, radius), (radius, radius)))
            self._padded[radius] = pad, cv2.integral(pad.view(np.uint8), sdepth=cv2.CV_32S)
        return self._padded[radius]

    def window(self, org, radius):
        """Legal displacements in ``[-R, R]^2`` of the blocks at ``org``.

        Returns
        -------
        n_cand : ndarray, (K,) int64
            Number of legal displacements of each block.
        edge : ndarray, (E,) int64
            The blocks with an illegal displacement.
        allowed : ndarray, (E, C) bool
            ``allowed[e, (dr + R) * (2R + 1) + dc + R]``: displacement ``(dr, dc)``
            of block ``edge[e]`` is legal.
        """
        side = 2 * radius + 1
        rr, cc = org[:, 0], org[:, 1]
        if self.all:                     # legal = inside B, one axis at a time
            p, q = self.ok.shape
            d = np.arange(-radius, radius + 1)
            row_ok = (rr[None, :] + d[:, None] >= 0) & (rr[None, :] + d[:, None] < p)
            col_ok = (cc[None, :] + d[:, None] >= 0) & (cc[None, :] + d[:, None] < q)
            n_rows, n_cols = row_ok.sum(axis=0), col_ok.sum(axis=0)
            n_cand = (n_rows * n_cols).astype(np.int64)
            edge = np.flatnonzero((n_rows < side) | (n_cols < side))
            allowed = row_ok.T[edge][:, :, None] & col_ok.T[edge][:, None, :]
            return n_cand, edge, allowed.reshape(edge.size, side * side)
        pad, table = self._padded_ok(radius)
        # the window of block k is pad[r:r + side, c:c + side] (pad is offset by R)
        n_cand = ((table[rr + side, cc + side] - table[rr, cc + side])
                  - (table[rr + side, cc] - table[rr, cc])).astype(np.int64)
        edge = np.flatnonzero(n_cand < side * side)
        allowed = window_view(pad, (side, side))[rr[edge], cc[edge]]
        return n_cand, edge, allowed.reshape(edge.size, side * side)


def _threshold(upper, dtype, arith):
    """Largest bound a candidate may have and still win, in the bound's own dtype.

    Integers compare exactly (SADs of uint8 blocks fit the bound's type);
    floats keep the rounding margin of the integral images.
    """
    if not arith.integer:
        return upper + arith.tol
    info = np.iinfo(dtype)
    return np.clip(upper, 0, info.max).astype(dtype)


#: blocks searched together by the fast radius search (temporaries stay in the caches)
_BLOCKS_PER_CHUNK = 256


def _fast_radius(arith, org, radius, cand):
    k_total = org.shape[0]
    disp = np.zeros((k_total, 2), np.int64)
    sad = np.full(k_total, np.inf)
    n_cand = np.zeros(k_total, np.int64)
    n_exact = np.zeros(k_total, np.int64)
    for s in range(0, k_total, _BLOCKS_PER_CHUNK):
        blocks = np.arange(s, min(s + _BLOCKS_PER_CHUNK, k_total))
        disp[blocks], sad[blocks], n_cand[blocks], n_exact[blocks] = _fast_radius_chunk(
            arith, blocks, org[blocks], radius, cand)
    return disp, sad, n_cand, n_exact


def _fast_radius_chunk(arith, blocks, org, radius, cand):
    """The fast radius search of ``blocks`` (indices into ``arith``) at ``org``."""
    r = radius
    side = 2 * r + 1
    k_total = org.shape[0]
    ks = np.arange(k_total)

    coarse = _TileBounds(arith, org, 4)
    # the bounds are computed with the blocks on the fast axis; block-major from here on
    # (each block's candidates contiguous: a fast argmin, row-wise masks)
    lb = _transposed(coarse.window(org, r).reshape(side * side, k_total))  # (K, C)
    n_cand, edge, allowed = cand.window(org, r)                            # allowed: (E, C)
    if edge.size:                        # illegal displacements never win
        big = np.inf if lb.dtype == np.float64 else np.iinfo(lb.dtype).max
        lb[edge] = np.where(allowed, lb[edge], big)

    # 1. the exact SAD at the lowest bound (the first in row-major order of the
    # displacements) is an upper bound of the optimum
    seed = np.argmin(lb, axis=1)
    has = n_cand > 0
    seed_k = ks[has]
    seed_c = seed[has]
    # the zero displacement (A is already warped by the rigid fit, so most blocks sit
    # there or close by) often has a lower SAD than the lowest bound's candidate: a
    # tighter upper bound that lets fewer candidates through (the search stays exact)
    centre = r * side + r
    zero_ok = has & cand.ok[org[:, 0], org[:, 1]] & (seed != centre)
    zero_k = ks[zero_ok]
    # both sets of exact SADs in one pass
    first_k = np.concatenate([seed_k, zero_k])
    first_c = np.concatenate([seed_c, np.full(zero_k.size, centre, dtype=seed_c.dtype)])
    first_v = arith.exact(blocks[first_k], org[first_k, 0] + first_c // side - r,
                          org[first_k, 1] + first_c % side - r)
    seed_val, zero_val = first_v[:seed_k.size], first_v[seed_k.size:]
    upper = np.full(k_total, -1.0)
    upper[seed_k] = seed_val
    upper[zero_k] = np.minimum(upper[zero_k], zero_val)

    # 2. successive elimination: coarse bound (all candidates), fine bound, exact
    threshold = _threshold(upper, lb.dtype, arith)
    threshold[~has] = 0                  # no candidate: lb is "big" everywhere, nothing kept
    rest = lb <= threshold[:, None]
    if edge.size:
        rest[edge] &= allowed
    rest[seed_k, seed_c] = False
    rest[zero_k, centre] = False

    kk, cc = np.divmod(np.flatnonzero(rest), side * side)
    dr, dc = np.divmod(cc, side)
    rows = org[kk, 0] + (dr - r)
    cols = org[kk, 1] + (dc - r)
    # the tighter bound pays for its set-up only when many candidates survive
    # (_eliminate with that one level, keeping the candidate indices along)
    if len(kk) > _FINE_BOUND_MIN * k_total:
        fine = _TileBounds(arith, org, 8).at(kk, rows, cols)
        keep = fine <= upper[kk] + arith.tol
        kk, cc, rows, cols = kk[keep], cc[keep], rows[keep], cols[keep]
    vals = arith.exact(blocks[kk], rows, cols)

    all_k = np.concatenate([first_k, kk])
    best_c, best_v = _pick_best(k_total, all_k, np.concatenate([first_c, cc]),
                                np.concatenate([first_v, vals]))
    disp = np.stack(np.divmod(best_c, side), axis=1).astype(np.int64, copy=False) - r
    n_exact = np.bincount(all_k, minlength=k_total).astype(np.int64)
    return disp, np.where(has, best_v, np.inf), n_cand, n_exact


def _fast_exhaustive(arith, org, cand):
    ok = cand.ok
    m, n = arith.block
    k_total = org.shape[0]
    q = ok.shape[1]
    positions = np.flatnonzero(ok)                       # row-major = candidate order
    n_cand = np.full(k_total, positions.size, np.int64)
    if positions.size == 0:
        return (np.zeros((k_total, 2), np.int64), np.full(k_total, np.inf), n_cand,
                np.zeros(k_total, np.int64))

    # 1. upper bound: the exact optimum within a small radius (the likely answer)
    local_r = int(min(8, max(ok.shape)))
    local_disp, upper, _, n_exact = _fast_radius(arith, org, local_r, cand)
    local_k = np.flatnonzero(np.isfinite(upper))
    local_c = ((org[local_k, 0] + local_disp[local_k, 0]) * q
               + org[local_k, 1] + local_disp[local_k, 1])
    local_v = upper[local_k].astype(arith.sad_dtype)
    lonely = ~np.isfinite(upper)                         # no candidate near the block
    if lonely.any():                                     # any position gives an upper bound
        kl = np.flatnonzero(lonely)
        p0 = np.full(kl.size, positions[0])
        upper[kl] = arith.exact(kl, p0 // q, p0 % q)

    # 2. tile bounds of every position of B, a finer bound, then exact on survivors
    coarse, fine = _TileBounds(arith, org, 4), _TileBounds(arith, org, 8)
    blocked = ~ok
    found_k, found_c, found_v = [], [], []
    step = max(1, _CHUNK_ELEMENTS // ok.size)
    for s in range(0, k_total, step):
        ks = np.arange(s, min(s + step, k_total))
        lb = coarse.dense(ks, ok.shape)
        keep = lb <= _threshold(upper[ks], lb.dtype, arith)[:, None, None]
        keep &= ~blocked[None]
        for j, k in enumerate(ks):    # the local search settled every candidate near k
            r0, c0 = max(org[k, 0] - local_r, 0), max(org[k, 1] - local_r, 0)
            keep[j, r0:org[k, 0] + local_r + 1, c0:org[k, 1] + local_r + 1] = False
        kk, pos = np.divmod(np.flatnonzero(keep), ok.size)
        kk = ks[kk]
        kk, rows, cols, vals = _eliminate(arith, np.arange(k_total), kk, pos // q, pos % q,
                                          upper, [fine])
        found_k.append(kk)
        found_c.append(rows * q + cols)
        found_v.append(vals)
    kk = np.concatenate(found_k)
    best_c, best_v = _pick_best(k_total, np.concatenate([local_k, kk]),
                                np.concatenate([local_c] + found_c),
                                np.concatenate([local_v] + found_v))
    disp = np.stack([best_c // q - org[:, 0], best_c % q - org[:, 1]], axis=1).astype(np.int64)
    n_exact += np.bincount(kk, minlength=k_total)
    return disp, best_v, n_cand, n_exact
