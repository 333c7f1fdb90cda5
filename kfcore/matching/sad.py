"""Subblock search by the sum of absolute differences (SAD), eq. (20) of the paper.

Each block of image A (``block_shape = (M, N)``, top-left corner at one of
``origins``) is compared with every candidate position of the same block in
image B; the displacement with the lowest SAD wins. Two search domains:

``radius=R``
    displacements ``(drow, dcol)`` in ``[-R, R]^2`` (the project's default);
``radius=None``
    exhaustive: every position of the block inside B, as eq. (20) does.

A candidate counts only when the displaced block lies fully inside B (no
padding) and, when ``valid_b`` is given, fully inside that mask.

Two methods with one result type, :class:`BlockSearch`:

``method="full"``
    the exact reference: every candidate's SAD, vectorised with
    :func:`numpy.lib.stride_tricks.sliding_window_view`.
``method="fast"``
    successive elimination (Li & Salari 1995; multilevel bounds as in Gao et
    al. 2000): the same answer as ``"full"`` with far fewer exact SADs.

Ties: the lowest SAD wins; among equal SADs the candidate first in row-major
order of ``(drow, dcol)`` (drow ascending, then dcol ascending) wins.

Arithmetic: two uint8 images are compared in integer arithmetic (int16
differences, integer sums), so the SAD is exact. Otherwise both images are
compared in float64, and every SAD is one contiguous numpy reduction over the
block's ``M * N`` differences in row-major order, exactly as
``np.abs(a_block - b_block).sum()`` computes it: ``"full"``, ``"fast"`` and a
brute-force loop agree to the last bit.

How ``"fast"`` works
--------------------
Split the block into tiles (4 x 4 tiles, i.e. 4 x 4 pixels for 16 x 16
blocks). By the triangle inequality, for every candidate ::

    LB(d) = sum over tiles |sum_tile A - sum_tile B(d)| <= SAD(d)

and the tile sums of B at every position come from one integral image, so
``LB`` for all ``(2R + 1)^2`` candidates of all blocks costs 16 vectorised
array operations (blocks on the fast axis) instead of 256.

1. Seed: the candidate with the lowest bound; its exact SAD is an upper bound
   ``U`` of the optimum (it usually *is* the optimum on textured blocks).
2. Eliminate: a candidate with ``LB(d) > U`` cannot win (nor tie), so it is
   dropped. When many survive (flat blocks), a tighter bound from 2 x 2-pixel
   tiles prunes them again.
3. The survivors get their exact SAD; the lowest (first in row-major order
   among ties) wins.

No candidate that could win is ever dropped, so ``"fast"`` returns exactly
what ``"full"`` returns, displacement and SAD (float inputs: the pruning keeps
a margin for the rounding of the integral images). The exhaustive mode first
solves the radius-8 search (an upper bound), then bounds every position of B
by whole-block sums, then tile sums, then exact SADs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import numbers

import cv2
import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

__all__ = ["BlockSearch", "BlockSearcher", "ImageTables", "search_blocks", "candidate_positions_ok",
           "METHODS"]

METHODS = ("full", "fast")

#: elements of the largest temporary array the kernels create (bounds memory)
_CHUNK_ELEMENTS = 1 << 22
#: elements of the temporaries of gathered candidates (kept within the CPU caches)
_CACHE_ELEMENTS = 1 << 17


@dataclass(frozen=True)
class BlockSearch:
    """Result of :func:`search_blocks`.

    Attributes
    ----------
    displacement : ndarray, (K, 2) int64
        ``(drow, dcol)``: block ``k`` of A at ``origins[k]`` best matches B at
        ``origins[k] + displacement[k]``. ``(0, 0)`` when ``valid[k]`` is False.
    sad : ndarray, (K,) float64
        Total SAD at the best position (``inf`` when the block had no candidate).
    valid : ndarray, (K,) bool
        False when the block had no candidate position.
    n_candidates : ndarray, (K,) int64
        Number of candidate positions of the search domain (what the full
        search evaluates).
    method : str
        ``"full"`` or ``"fast"``.
    radius : int or None
        Search radius; None = exhaustive.
    origins : ndarray, (K, 2) int64
        Top-left corners ``(row, col)`` of the blocks in A.
    block_shape : tuple of int
        ``(M, N)``.
    n_exact : ndarray, (K,) int64
        Number of candidates whose exact, full-resolution SAD was computed
        (equals ``n_candidates`` for ``"full"``; the work the fast path kept).
    """

    displacement: np.ndarray
    sad: np.ndarray
    valid: np.ndarray
    n_candidates: np.ndarray
    method: str
    radius: int | None
    origins: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    block_shape: tuple[int, int] = (0, 0)
    n_exact: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def __len__(self) -> int:
        return int(self.displacement.shape[0])

    @property
    def matched_origins(self) -> np.ndarray:
        """``origins + displacement``: top-left corners of the best positions in B."""
        return self.origins + self.displacement


def window_view(image: np.ndarray, shape, *, writeable: bool = False) -> np.ndarray:
    """``sliding_window_view(image, shape)`` of a 2-D array, without its generic set-up.

    ``out[y, x]`` is the ``shape`` window of ``image`` whose top-left pixel is
    ``(y, x)``: a view of shape ``(H - M + 1, W - N + 1, M, N)``. numpy's
    function handles any number of axes and costs several microseconds a
    call; the subblock stage makes a few of these views per match.
    """
    m, n = shape
    s0, s1 = image.strides
    return np.lib.stride_tricks.as_strided(
        image, (image.shape[0] - m + 1, image.shape[1] - n + 1, m, n), (s0, s1, s0, s1),
        writeable=writeable)


# --------------------------------------------------------------------------- validation

def _check_image(img, name: str) -> np.ndarray:
    if not isinstance(img, np.ndarray):
        try:
            img = np.asarray(img)
        except Exception as exc:  # pragma: no cover - exotic objects
            raise ValueError(f"{name} must be a 2-D array, got {type(img).__name__}") from exc
    if img.ndim != 2:
        raise ValueError(f"{name} must be a 2-D (gray) image, got ndim={img.ndim} "
                         f"with shape {img.shape}")
    if img.size == 0:
        raise ValueError(f"{name} is empty (shape {img.shape})")
    if img.dtype not in (np.uint8, np.float32, np.float64):
        raise ValueError(f"{name} must be uint8, float32 or float64, got dtype {img.dtype}")
    if img.dtype != np.uint8 and not np.isfinite(img).all():
        raise ValueError(f"{name} contains NaN or infinite values")
    return img


def _check_block_shape(block_shape, image_shape) -> tuple[int, int]:
    try:
        m, n = block_shape
    except (TypeError, ValueError):
        raise ValueError(f"block_shape must be a pair (M, N), got {block_shape!r}") from None
    for v in (m, n):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral):
            raise ValueError(f"block_shape must be two integers, got {block_shape!r}")
    m, n = int(m), int(n)
    if m < 1 or n < 1:
        raise ValueError(f"block_shape must be positive, got {(m, n)}")
    if m > image_shape[0] or n > image_shape[1]:
        raise ValueError(f"block_shape {(m, n)} is larger than the images {image_shape}")
    return m, n


def _check_origins(origins, image_shape, block) -> np.ndarray:
    arr = np.asarray(origins)
    if arr.size == 0:
        return np.zeros((0, 2), np.int64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"origins must have shape (K, 2) of (row, col), got {arr.shape}")
    if arr.dtype.kind not in "iu":
        if arr.dtype.kind == "f" and np.isfinite(arr).all() and (arr == np.round(arr)).all():
            arr = arr.astype(np.int64)
        else:
            raise ValueError(f"origins must be integers (row, col), got dtype {arr.dtype}")
    arr = arr.astype(np.int64)
    h, w = image_shape
    m, n = block
    bad = ((arr[:, 0] < 0) | (arr[:, 1] < 0) | (arr[:, 0] > h - m) | (arr[:, 1] > w - n))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"origins out of range: block {k} at (row, col)={tuple(int(v) for v in arr[k])} "
            f"of shape {block} does not fit inside image_a of shape {image_shape} "
            f"({int(bad.sum())} block(s) out of range)")
    return arr


def _check_radius(radius) -> int | None:
    if radius is None:
        return None
    if isinstance(radius, (bool, np.bool_)) or not isinstance(radius, numbers.Integral):
        raise ValueError(f"radius must be a non-negative integer or None (exhaustive), "
                         f"got {radius!r}")
    if radius < 0:
        raise ValueError(f"radius must be >= 0 (or None for exhaustive), got {radius}")
    return int(radius)


def _check_valid_b(valid_b, shape) -> np.ndarray | None:
    if valid_b is None:
        return None
    mask = np.asarray(valid_b)
    if mask.dtype != np.bool_:
        raise ValueError(f"valid_b must be a bool mask, got dtype {mask.dtype} "
                         f"(pass e.g. mask > 0)")
    if mask.shape != shape:
        raise ValueError(f"valid_b has shape {mask.shape}, image_b has shape {shape}")
    return mask


def candidate_positions_ok(shape, block_shape, valid_b=None) -> np.ndarray:
    """Where a block may sit in B: ``ok[r, c]`` is True when the block at ``(r, c)`` fits.

    Parameters
    ----------
    shape : (int, int)
        Shape of B.
    block_shape : (int, int)
        ``(M, N)``.
    valid_b : ndarray of bool, optional
        Mask of B; a position counts only when the whole block lies inside it.

    Returns
    -------
    ndarray of bool, shape ``(H - M + 1, W - N + 1)``
    """
    h, w = shape
    m, n = block_shape
    if valid_b is None:
        return np.ones((h - m + 1, w - n + 1), dtype=bool)
    # a block fits where the minimum of the mask over the block is 1: an erosion by the
    # M x N rectangle anchored at its top-left pixel (the positions kept below never
    # read past the image, so the border value does not matter)
    eroded = cv2.erode(np.ascontiguousarray(valid_b).view(np.uint8), np.ones((m, n), np.uint8),
                       anchor=(0, 0), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return eroded[:h - m + 1, :w - n + 1].astype(bool)


def _working_pair(image_a: np.ndarray, image_b: np.ndarray):
    """Both images in the arithmetic of the comparison: int16 for uint8, else float64."""
    if image_a.dtype == np.uint8 and image_b.dtype == np.uint8:
        return image_a.astype(np.int16), image_b.astype(np.int16), np.int64
    return image_a.astype(np.float64), image_b.astype(np.float64), np.float64


# --------------------------------------------------------------------------- public entry

def search_blocks(image_a, image_b, origins, block_shape, *, radius: int | None = 8,
                  method: str = "fast", valid_b=None) -> BlockSearch:
    """Find, for each block of A, the displacement into B with the lowest SAD.

    Parameters
    ----------
    image_a, image_b : ndarray, (H, W)
        Gray images of the same shape, uint8 or float32/float64 (finite).
    origins : array_like, (K, 2) int
        Top-left corners ``(row, col)`` of the blocks in A; every block must lie
        fully inside A. ``K`` may be 0.
    block_shape : (int, int)
        ``(M, N)``, the block size in rows and columns.
    radius : int or None, default 8
        Search radius ``R``: displacements in ``[-R, R]^2``. None searches every
        position of the block inside B (exhaustive, eq. 20).
    method : {"fast", "full"}, default "fast"
        ``"full"`` evaluates every candidate (exact reference); ``"fast"`` see Notes.
    valid_b : ndarray of bool, (H, W), optional
        Pixels of B that may be matched; a candidate block must lie fully inside.

    Returns
    -------
    BlockSearch

    Raises
    ------
    ValueError
        Wrong ndim, empty image, shape mismatch, unsupported dtype, NaN/inf,
        origins of the wrong shape or out of range, negative radius, block
        larger than the image, unknown method, bad ``valid_b``.

    Notes
    -----
    Candidates are scanned drow ascending, then dcol ascending; the first
    lowest SAD wins. ``"fast"`` is a successive-elimination search: lower
    bounds of the SAD from sums over tiles of the block (integral images, the
    triangle inequality ``|sum a - sum b| <= sum |a - b|``) discard every
    candidate that cannot beat the exact SAD of the candidate with the lowest
    bound; only the survivors get their exact SAD. It is exact, not a
    heuristic: it returns what ``"full"`` returns (see :mod:`kfcore.matching.sad`).
    ``n_exact`` of the result counts the exact SADs it computed.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.random.default_rng(0).integers(0, 256, (40, 40)).astype(np.uint8)
    >>> b = np.roll(a, (2, -3), axis=(0, 1))
    >>> found = search_blocks(a, b, [[10, 10], [20, 16]], (8, 8), radius=4)
    >>> found.displacement.tolist(), found.sad.tolist()
    ([[2, -3], [2, -3]], [0.0, 0.0])
    """
    return BlockSearcher(image_a, image_b, block_shape, radius=radius, method=method,
                         valid_b=valid_b).search(origins)


class BlockSearcher:
    """:func:`search_blocks` on one image pair, for several sets of blocks.

    The inputs are checked, and the candidate mask, integral images and tile
    sums of B computed, once; each :meth:`search` then costs only its blocks.
    The result of a block does not depend on the other blocks searched with it,
    so searching the blocks in several calls gives what one call gives.

    Parameters
    ----------
    image_a, image_b, block_shape, radius, method, valid_b
        As for :func:`search_blocks`.
    tables_b : ImageTables, optional
        :class:`ImageTables` of ``image_b`` (the same array object), when
        already computed; used by the fast method on uint8 pairs.
    positions_ok : ndarray of bool, optional
        ``candidate_positions_ok(image_b.shape, block_shape, valid_b)``, when
        already computed (it is not recomputed, nor checked beyond its shape).

    Raises
    ------
    ValueError
        As :func:`search_blocks` (origins are checked by :meth:`search`), or
        ``tables_b`` of another image.
    """

    def __init__(self, image_a, image_b, block_shape, *, radius: int | None = 8,
                 method: str = "fast", valid_b=None, tables_b: ImageTables | None = None,
                 positions_ok: np.ndarray | None = None):
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        image_a = _check_image(image_a, "image_a")
        image_b = _check_image(image_b, "image_b")
        if image_a.shape != image_b.shape:
            raise ValueError(f"image_a has shape {image_a.shape}, image_b has shape "
                             f"{image_b.shape}; they must be the same")
        self.image_a, self.image_b = image_a, image_b
        self.block = _check_block_shape(block_shape, image_a.shape)
        self.radius = _check_radius(radius)
        self.method = method
        self._mask = _check_valid_b(valid_b, image_b.shape)
        if tables_b is not None and (not isinstance(tables_b, ImageTables)
                                     or tables_b.image is not image_b):
            raise ValueError("tables_b must be the ImageTables of image_b (the same array)")
        self._tables_b = tables_b
        if positions_ok is not None:
            h, w = image_b.shape
            m, n = self.block
            if positions_ok.dtype != np.bool_ or positions_ok.shape != (h - m + 1, w - n + 1):
                raise ValueError(f"positions_ok must be a bool array of shape "
                                 f"{(h - m + 1, w - n + 1)}, got {positions_ok.dtype} "
                                 f"{positions_ok.shape}")
        self._ok = positions_ok
        self._cand = None
        self._arith = None

    def search(self, origins) -> BlockSearch:
        """The best displacement of each block at ``origins`` (see :func:`search_blocks`)."""
        block, radius, method = self.block, self.radius, self.method
        org = _check_origins(origins, self.image_a.shape, block)
        if org.shape[0] == 0:
            empty = np.zeros(0, np.int64)
            return BlockSearch(np.zeros((0, 2), np.int64), np.zeros(0, np.float64),
                               np.zeros(0, bool), empty, method, radius, org, block,
                               empty.copy())
        if self._ok is None:
            self._ok = candidate_positions_ok(self.image_b.shape, block, self._mask)
        ok = self._ok
        if method == "full":
            if radius is None:
                disp, sad, nc = _full_exhaustive(self.image_a, self.image_b, org, block, ok)
            else:
                disp, sad, nc = _full_radius(self.image_a, self.image_b, org, block, radius, ok)
            n_exact = nc.copy()
        else:
            if self._arith is None:
                self._arith = _Arithmetic(self.image_a, self.image_b, block, self._tables_b)
                self._cand = _CandidateMask(ok)
            arith = self._arith.for_origins(org)
            if radius is None:
                disp, sad, nc, n_exact = _fast_exhaustive(arith, org, self._cand)
            else:
                disp, sad, nc, n_exact = _fast_radius(arith, org, radius, self._cand)
        valid = np.isfinite(sad)
        disp[~valid] = 0
        return BlockSearch(disp, sad, valid, nc, method, radius, org, block, n_exact)


# --------------------------------------------------------------------------- full search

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


# --------------------------------------------------------------------------- fast search

class ImageTables:
    """The tables of one image that the fast search reads on B's side.

    The tile-sum maps of B (zero-padded for the radius search) depend only on
    the image, so they are computed once here and reused by every search
    against it: :class:`kfcore.matching.features.Features` keeps one for its working
    image (``search_tables``), and localization searches each frame against
    many keyframes. Only what a search asked for is kept (for the default
    radius search: one padded map of 4 x 4 tile sums, int16).

    Parameters
    ----------
    image : ndarray, (H, W) uint8
        The image (kept by reference: it must not change afterwards).

    Raises
    ------
    ValueError
        When ``image`` is not a 2-D uint8 array (the tables serve the exact
        integer arithmetic of uint8 pairs only).
    """

    def __init__(self, image):
        image = _check_image(image, "image")
        if image.dtype != np.uint8:
            raise ValueError(f"ImageTables need a uint8 image, got dtype {image.dtype}")
        self.image = image
        self._integral = None
        self._plain = {}
        self._padded = {}

    @property
    def integral(self) -> np.ndarray:
        """Integral image (int32 while its sums fit, else int64), computed on first use."""
        if self._integral is None:
            self._integral = _integral_int(self.image)
        return self._integral

    def _box_sums(self, h, w):
        if 255 * h * w <= 32767:          # int16 sums: a box filter, no integral image
            return _box_sums(None, h, w, self.image)
        return _box_sums(self.integral, h, w)

    def tile_map(self, h: int, w: int) -> np.ndarray:
        """``out[y, x] = sum image[y:y+h, x:x+w]`` at every position (computed once)."""
        key = (h, w)
        if key not in self._plain:
            rows, cols = self.image.shape[0] - h + 1, self.image.shape[1] - w + 1
            for (ph, pw, pad), padded in self._padded.items():
                if (ph, pw) == key:       # the interior of a padded copy: no second copy
                    (top, _), (left, _) = pad
                    self._plain[key] = padded[top:top + rows, left:left + cols]
                    break
            else:
                self._plain[key] = self._box_sums(h, w)
        return self._plain[key]

    def padded_tile_map(self, h: int, w: int, pad) -> np.ndarray:
        """:meth:`tile_map` padded with zeros: ``pad = ((top, bottom), (left, right))``."""
        key = (h, w, pad)
        if key not in self._padded:
            plain = self._plain.get((h, w))
            self._padded[key] = _padded(self._box_sums(h, w) if plain is None else plain, pad)
        return self._padded[key]


def _integral_int(img: np.ndarray) -> np.ndarray:
    """Integral image of a uint8 image: int32 (cv2) while its sums fit, else int64."""
    if 255 * img.size >= 2**31:
        out = np.zeros((img.shape[0] + 1, img.shape[1] + 1), np.int64)
        np.cumsum(np.cumsum(img, axis=0, dtype=np.int64), axis=1, out=out[1:, 1:])
        return out
    return cv2.integral(img, sdepth=cv2.CV_32S)


def _box_sums(integral: np.ndarray | None, h: int, w: int, image_u8=None) -> np.ndarray:
    """``out[y, x] = sum img[y:y+h, x:x+w]`` at every position, in a compact dtype.

    uint8 images whose ``h x w`` sums fit int16 give int16; with ``image_u8``
    given they come from an un-normalised box filter (integer sums, exact, the
    same values as the integral image gives, in one pass; ``integral`` may
    then be None).
    """
    if (image_u8 is not None or integral.dtype != np.float64) and 255 * h * w <= 32767:
        if image_u8 is not None:
            rows, cols = image_u8.shape[0] - h + 1, image_u8.shape[1] - w + 1
            out = cv2.boxFilter(image_u8, cv2.CV_16S, (w, h), anchor=(0, 0), normalize=False,
                                borderType=cv2.BORDER_CONSTANT)
            return out[:rows, :cols]
        out = (integral[h:, w:] - integral[:-h, w:]) - (integral[h:, :-w] - integral[:-h, :-w])
        return out.astype(np.int16)
    return (integral[h:, w:] - integral[:-h, w:]) - (integral[h:, :-w] - integral[:-h, :-w])


def _padded(image: np.ndarray, pad) -> np.ndarray:
    """``np.pad(image, pad)`` (zeros), without numpy.pad's set-up cost."""
    (top, bottom), (left, right) = pad
    h, w = image.shape
    out = np.zeros((top + h + bottom, left + w + right), image.dtype)
    out[top:top + h, left:left + w] = image
    return out


class _Arithmetic:
    """Working copies, integral images and dtypes of one fast search.

    uint8 pairs: exact integer arithmetic (pixel differences ``|a - b|`` of
    uint8 are exact in uint8, sums of at most ``255 * M * N < 2**31`` exact in
    int32); SADs and bounds kept in uint16 when ``255 * M * N`` fits, else
    int32/int64. B's tables come from ``tables_b`` when given.
    Anything else: float64 throughout.
    """

    def __init__(self, image_a, image_b, block, tables_b: ImageTables | None = None):
        self.block = block
        m, n = block
        self.integer = image_a.dtype == np.uint8 and image_b.dtype == np.uint8
        if self.integer:
            self.tables_b = ImageTables(image_b) if tables_b is None else tables_b
            self.a, self.b = image_a, image_b
            self.ia = _integral_int(image_a)
            peak = 255 * m * n
            self.sad_dtype = (np.uint16 if peak <= 65535 else
                              np.int32 if peak < 2**31 else np.int64)
            self.tol = 0
        else:
            self.tables_b = None
            self.a, self.b = image_a.astype(np.float64), image_b.astype(np.float64)
            self.ia = cv2.integral(self.a, sdepth=cv2.CV_64F)
            self.ib = cv2.integral(self.b, sdepth=cv2.CV_64F)
            self.sad_dtype = np.float64
            # Rounding: every integral value, tile sum and block SAD is a sum of at most
            # H * W terms of |value| <= scale in total, so its error is below
            # (H + W + M * N) * eps * scale (sequential sums); the bounds add up to
            # M * N tile sums. Pruning keeps candidates within this margin.
            scale = max(1.0, float(np.abs(self.a).sum()), float(np.abs(self.b).sum()))
            self.tol = (8 * m * n * (sum(image_a.shape) + m * n + 4)
                        * np.finfo(float).eps * scale)
        self._maps_b = {}
        self.blocks_b = window_view(self.b, block)
        #: the blocks of A being searched, (K, M, N) (see :meth:`for_origins`)
        self.blocks_a = None

    def for_origins(self, org):
        """This arithmetic (integral images and tile maps shared) for the blocks at ``org``."""
        out = object.__new__(_Arithmetic)     # a shallow copy (copy.copy is slower)
        out.__dict__.update(self.__dict__)
        out.blocks_a = window_view(self.a, self.block)[org[:, 0], org[:, 1]]
        return out

    def tile_map_b(self, h, w):
        """Tile sums of B for tiles of ``h x w`` at every position (computed once)."""
        if self.tables_b is not None:
            return self.tables_b.tile_map(h, w)
        key = (h, w)
        if key not in self._maps_b:
            self._maps_b[key] = _box_sums(self.ib, h, w)
        return self._maps_b[key]

    def padded_tile_map_b(self, h, w, pad):
        """:meth:`tile_map_b` padded with zeros: ``pad = ((top, bottom), (left, right))``."""
        if self.tables_b is not None:
            return self.tables_b.padded_tile_map(h, w, pad)
        key = (h, w, pad)
        if key not in self._maps_b:
            self._maps_b[key] = _padded(self.tile_map_b(h, w), pad)
        return self._maps_b[key]

    def exact(self, kk, rows, cols):
        """Exact SAD of block ``kk`` of A against B at (rows, cols); same sums as "full"."""
        m, n = self.block
        out = np.empty(len(kk), self.sad_dtype)
        step = max(1, _CACHE_ELEMENTS // (m * n))
        small = self.integer and self.sad_dtype is not np.int64
        for s in range(0, len(kk), step):
            sl = slice(s, s + step)
            k = kk[sl]
            if small:
                # uint8 pixels: cv2.absdiff gives |a - b| exactly, and cv2.reduce adds each
                # block's M * N differences in int32 (at most 255 * M * N < 2**31: exact)
                pix_b = self.blocks_b[rows[sl], cols[sl]].reshape(len(k), m * n)
                pix_a = self.blocks_a.take(k, axis=0).reshape(len(k), m * n)
                diff = cv2.absdiff(pix_b, pix_a)
                out[sl] = cv2.reduce(diff, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32S)[:, 0]
                continue
            if self.integer:     # blocks too large for int32 sums: int64 throughout
                diff = (self.blocks_b[rows[sl], cols[sl]].astype(np.int64)
                        - self.blocks_a[k].astype(np.int64))
            else:
                diff = self.blocks_b[rows[sl], cols[sl]] - self.blocks_a[k]
            np.abs(diff, out=diff)
            diff.reshape(len(k), m * n).sum(axis=1, dtype=self.sad_dtype, out=out[sl])
        return out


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
