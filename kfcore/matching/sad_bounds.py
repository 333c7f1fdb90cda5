"""Lower bounds of the SAD from tile sums (the triangle inequality), for the fast search.

For a block split into tiles ``T``, ``sum_T |sum_T a - sum_T b| <= SAD(a, b)``;
``_TileBounds`` evaluates that bound for every displacement of a radius window,
every position of B, or single candidates (see :mod:`kfcore.matching.sad`).

Package-internal: used by :mod:`kfcore.matching.sad_fast`; nothing here is
public API (hence the empty ``__all__``).
"""

from __future__ import annotations

import cv2
import numpy as np

from kfcore.matching.sad_inputs import _CACHE_ELEMENTS, window_view
from kfcore.matching.sad_tables import _Arithmetic

__all__: list[str] = []


def _transposed(a: np.ndarray) -> np.ndarray:
    """``a.T`` of a 2-D array as a new C-ordered array (cv2's blocked transpose when it can)."""
    if a.dtype in (np.int16, np.uint16, np.int32, np.float64):
        return cv2.transpose(np.ascontiguousarray(a))
    return np.ascontiguousarray(a.T)


def _axis_tiles(length: int, parts: int) -> list[tuple[int, int, int]]:
    """Uniform runs covering ``range(length)``: [(offset, size, count), ...]."""
    parts = min(parts, length)
    size = length // parts
    runs = [(0, size, parts)]
    if length - size * parts:
        runs.append((size * parts, length - size * parts, 1))
    return runs


class _TileBounds:
    """Lower bounds of the SAD from sums over a partition of the block into tiles.

    For a block split into tiles ``T``, ``sum_T |sum_T a - sum_T b| <= SAD(a, b)``
    (triangle inequality). The tile sums of every position come from one
    integral image per image; each group of equal tiles is read with one
    strided view.
    """

    def __init__(self, arith: _Arithmetic, org, parts):
        m, n = arith.block
        self.arith = arith
        # (oi, hi, ni, oj, wj, nj, int16 tile sums?, sums_a (ni, nj, K)); B's tile maps are
        # fetched where they are read (the radius search reads only the padded ones)
        self.groups = []
        self.sums_a_by_block = []   # the same sums of A, block-major (K, ni, nj)
        for oi, hi, ni in _axis_tiles(m, parts):
            for oj, wj, nj in _axis_tiles(n, parts):
                small = arith.integer and 255 * hi * wj <= 32767    # tile maps in int16
                sums_a = self._sums_at(arith.ia, org[:, 0] + oi, org[:, 1] + oj, hi, ni, wj, nj)
                if small:
                    sums_a = sums_a.astype(np.int16)
                self.groups.append((oi, hi, ni, oj, wj, nj, small,
                                    np.ascontiguousarray(sums_a.transpose(1, 2, 0))))
                self.sums_a_by_block.append(np.ascontiguousarray(sums_a))   # (K, ni, nj)
        self.narrow = arith.integer and all(g[6] for g in self.groups)
        if self.narrow and arith.sad_dtype is np.uint16:
            self.diff_dtype, self.lb_dtype = np.int16, np.uint16
        elif arith.integer:
            self.diff_dtype = self.lb_dtype = np.int64
        else:
            self.diff_dtype = self.lb_dtype = np.float64

    @staticmethod
    def _sums_at(integral, rows, cols, hi, ni, wj, nj):
        """Tile sums (K, ni, nj) of the blocks whose first tile is at (rows, cols)."""
        s0, s1 = integral.strides
        shape = (integral.shape[0] - ni * hi, integral.shape[1] - nj * wj, ni + 1, nj + 1)
        corners = np.lib.stride_tricks.as_strided(
            integral, shape, (s0, s1, hi * s0, wj * s1), writeable=False)[rows, cols]
        return (corners[:, 1:, 1:] - corners[:, :-1, 1:]) - (corners[:, 1:, :-1]
                                                             - corners[:, :-1, :-1])

    @staticmethod
    def _tiles_at(map_, hi, ni, wj, nj):
        """View ``(Y, X, ni, nj)``: the tile sums of a block whose first tile is at (Y, X)."""
        s0, s1 = map_.strides
        shape = (map_.shape[0] - (ni - 1) * hi, map_.shape[1] - (nj - 1) * wj, ni, nj)
        return np.lib.stride_tricks.as_strided(map_, shape, (s0, s1, hi * s0, wj * s1),
                                               writeable=False)

    def window(self, org, radius):
        """Bounds of every displacement in [-R, R]^2, candidate-major: (2R+1, 2R+1, K)."""
        m, n = self.arith.block
        side = 2 * radius + 1
        k = org.shape[0]
        lb = np.empty((side, side, k), self.lb_dtype)
        tmp = np.empty((side, side, k), self.diff_dtype)
        add = tmp.view(np.uint16) if self.lb_dtype is np.uint16 else tmp
        first = lb.view(self.diff_dtype)     # the first tile's term is written, not added
        for oi, hi, ni, oj, wj, nj, _, sums_a in self.groups:
            span_r, span_c = (ni - 1) * hi + side, (nj - 1) * wj + side
            pad = self.arith.padded_tile_map_b(hi, wj, ((radius, radius + m), (radius, radius + n)))
            win = window_view(pad, (span_r, span_c))[org[:, 0] + oi, org[:, 1] + oj]
            win = _transposed(win.reshape(k, span_r * span_c)).reshape(span_r, span_c, k)
            # each block's tile sums repeated along a row of displacements: a row of the
            # subtraction is then side * K contiguous values of both operands, not K
            rows_a = np.ascontiguousarray(np.broadcast_to(sums_a[:, :, None, :],
                                                          (ni, nj, side, k)))
            for i in range(ni):
                for j in range(nj):
                    view = win[i * hi:i * hi + side, j * wj:j * wj + side]
                    np.subtract(view, rows_a[i, j], out=tmp, casting="unsafe")
                    if first is not None:
                        np.abs(tmp, out=first)
                        first = None
                    else:
                        np.abs(tmp, out=tmp)
                        np.add(lb, add, out=lb)
        return lb

    def dense(self, ks, shape):
        """Bounds of every position ``(P, Q) = shape`` of B for blocks ``ks``: (len(ks), P, Q)."""
        p, q = shape
        lb = np.zeros((len(ks), p, q), self.lb_dtype)
        tmp = np.empty((len(ks), p, q), self.diff_dtype)
        add = tmp.view(np.uint16) if self.lb_dtype is np.uint16 else tmp
        for oi, hi, ni, oj, wj, nj, _, sums_a in self.groups:
            map_b = self.arith.tile_map_b(hi, wj)
            for i in range(ni):
                for j in range(nj):
                    y, x = oi + i * hi, oj + j * wj
                    np.subtract(map_b[None, y:y + p, x:x + q], sums_a[i, j, ks, None, None],
                                out=tmp, casting="unsafe")
                    np.abs(tmp, out=tmp)
                    np.add(lb, add, out=lb)
        return lb

    def at(self, kk, rows, cols):
        """Bounds of single candidates: block ``kk`` with its block at (rows, cols) of B."""
        lb = np.zeros(len(kk), self.lb_dtype)
        step = max(1, _CACHE_ELEMENTS // max(ni * nj for _, _, ni, _, _, nj, _, _ in self.groups))
        for (oi, hi, ni, oj, wj, nj, _, _), sums_a in zip(self.groups, self.sums_a_by_block):
            tiles_b = self._tiles_at(self.arith.tile_map_b(hi, wj), hi, ni, wj, nj)
            for s in range(0, len(kk), step):
                sl = slice(s, s + step)
                vb = tiles_b[rows[sl] + oi, cols[sl] + oj].astype(self.diff_dtype, copy=False)
                np.subtract(vb, sums_a[kk[sl]], out=vb, casting="unsafe")      # (S, ni, nj)
                np.abs(vb, out=vb)
                flat = vb.reshape(len(vb), -1)
                if self.lb_dtype is np.uint16:
                    flat = flat.view(np.uint16)
                lb[sl] += flat.sum(axis=1, dtype=self.lb_dtype)
        return lb
