"""The exact reference block search (``method="full"``): every candidate's SAD.

Every SAD is one contiguous numpy reduction over the block's ``M * N``
differences in row-major order (see :mod:`kfcore.matching.sad`), vectorised with
:func:`numpy.lib.stride_tricks.sliding_window_view`.

Package-internal: the kernels behind :class:`kfcore.matching.sad.BlockSearcher`;
nothing here is public API (hence the empty ``__all__``).
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from kfcore.matching.sad_inputs import _CHUNK_ELEMENTS

__all__: list[str] = []


def _working_pair(image_a: np.ndarray, image_b: np.ndarray):
    """Both images in the arithmetic of the comparison: int16 for uint8, else float64."""
    if image_a.dtype == np.uint8 and image_b.dtype == np.uint8:
        return image_a.astype(np.int16), image_b.astype(np.int16), np.int64
    return image_a.astype(np.float64), image_b.astype(np.float64), np.float64


def _argmin_masked(sad: np.ndarray, allowed: np.ndarray, big):
    """Row-major first argmin of ``sad`` (Kc, C) over ``allowed``; (index, value, count)."""
    sad = np.where(allowed, sad, big)
    idx = np.argmin(sad, axis=1)
    best = np.take_along_axis(sad, idx[:, None], axis=1)[:, 0]
    return idx, best, allowed.sum(axis=1)


def _sum_dtype(acc, block):
    """int32 sums when they cannot overflow (uint8 data), else the accumulator type."""
    if acc is np.int64 and 255 * block[0] * block[1] < 2**31:
        return np.int32
    return acc


def _exact_sads(ablk, wins, offsets, block, acc):
    """Exact SAD of each block against candidate views of its window.

    ``ablk`` (Kc, M, N); ``wins`` (Kc, M + e, N + e); ``offsets`` the (row, col)
    of each candidate inside the window. Returns (Kc, len(offsets)).
    """
    m, n = block
    dt = _sum_dtype(acc, block)
    out = np.empty((ablk.shape[0], len(offsets)), dt)
    tmp = np.empty_like(ablk)
    flat = tmp.reshape(tmp.shape[0], m * n)     # one contiguous reduction per block
    for c, (i, j) in enumerate(offsets):
        np.subtract(wins[:, i:i + m, j:j + n], ablk, out=tmp)
        np.abs(tmp, out=tmp)
        flat.sum(axis=1, dtype=dt, out=out[:, c])
    return out


def _full_radius(image_a, image_b, org, block, radius, ok):
    a, b, acc = _working_pair(image_a, image_b)
    m, n = block
    r = radius
    side = 2 * r + 1
    k_total = org.shape[0]
    b_pad = np.pad(b, r)
    ok_pad = np.pad(ok, r, constant_values=False)
    blocks_a = sliding_window_view(a, (m, n))
    windows_b = sliding_window_view(b_pad, (m + 2 * r, n + 2 * r))
    windows_ok = sliding_window_view(ok_pad, (side, side))
    offsets = [(i, j) for i in range(side) for j in range(side)]
    big = np.iinfo(np.int64).max if acc is np.int64 else np.inf

    disp = np.zeros((k_total, 2), np.int64)
    sad_out = np.full(k_total, np.inf)
    n_cand = np.zeros(k_total, np.int64)
    chunk = max(1, _CHUNK_ELEMENTS // (4 * (m + 2 * r) * (n + 2 * r)))
    for s in range(0, k_total, chunk):
        rows, cols = org[s:s + chunk, 0], org[s:s + chunk, 1]
        sad = _exact_sads(blocks_a[rows, cols], windows_b[rows, cols], offsets, block, acc)
        allowed = windows_ok[rows, cols].reshape(len(rows), -1)
        idx, best, count = _argmin_masked(sad.astype(acc, copy=False), allowed, big)
        disp[s:s + chunk, 0] = idx // side - r
        disp[s:s + chunk, 1] = idx % side - r
        sad_out[s:s + chunk] = np.where(count > 0, best.astype(np.float64), np.inf)
        n_cand[s:s + chunk] = count
    return disp, sad_out, n_cand


def _full_exhaustive(image_a, image_b, org, block, ok):
    a, b, acc = _working_pair(image_a, image_b)
    m, n = block
    p, q = ok.shape
    blocks_a = sliding_window_view(a, (m, n))
    cand_b = sliding_window_view(b, (m, n))                      # (P, Q, M, N)
    n_ok = int(ok.sum())
    k_total = org.shape[0]
    disp = np.zeros((k_total, 2), np.int64)
    sad_out = np.full(k_total, np.inf)
    n_cand = np.full(k_total, n_ok, np.int64)
    if n_ok == 0:
        return disp, sad_out, n_cand
    big = np.iinfo(np.int64).max if acc is np.int64 else np.inf
    rows_per_chunk = max(1, _CHUNK_ELEMENTS // (q * m * n))
    for k in range(k_total):
        ablk = blocks_a[org[k, 0], org[k, 1]]
        best_val, best_pos = big, -1
        for r0 in range(0, p, rows_per_chunk):
            view = cand_b[r0:r0 + rows_per_chunk]
            diff = np.empty(view.shape, a.dtype)        # C order: one contiguous sum per block
            np.subtract(view, ablk, out=diff)
            np.abs(diff, out=diff)
            sad = diff.reshape(diff.shape[0], q, m * n).sum(axis=-1, dtype=acc)
            sad = np.where(ok[r0:r0 + rows_per_chunk], sad, big).ravel()
            i = int(np.argmin(sad))
            if sad[i] < best_val:                 # strict: earlier chunks win ties
                best_val, best_pos = sad[i], r0 * q + i
        if best_pos >= 0 and (acc is not np.int64 or best_val != big):
            disp[k] = (best_pos // q - org[k, 0], best_pos % q - org[k, 1])
            sad_out[k] = float(best_val)
    return disp, sad_out, n_cand
