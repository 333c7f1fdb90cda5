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

Modules
-------
This module is the API (:func:`search_blocks`, :class:`BlockSearcher`,
:class:`BlockSearch`). The kernels behind it: :mod:`kfcore.matching.sad_inputs`
(input checks, legal block positions), :mod:`kfcore.matching.sad_full` (the exact
reference search), :mod:`kfcore.matching.sad_tables` (:class:`ImageTables`,
integral images, exact SADs of single candidates), :mod:`kfcore.matching.sad_bounds`
(tile-sum lower bounds) and :mod:`kfcore.matching.sad_fast` (successive elimination).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kfcore.matching.sad_fast import _CandidateMask, _fast_exhaustive, _fast_radius
from kfcore.matching.sad_full import _full_exhaustive, _full_radius
from kfcore.matching.sad_inputs import (_check_block_shape, _check_image, _check_origins,
                                        _check_radius, _check_valid_b, candidate_positions_ok)
from kfcore.matching.sad_tables import ImageTables, _Arithmetic

__all__ = ["BlockSearch", "BlockSearcher", "search_blocks", "METHODS"]

METHODS = ("full", "fast")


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
