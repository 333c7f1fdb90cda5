"""Stage 5: subblock rebuild (eq. 20) — blocks of warped A matched into B by SAD.

A fixed grid of ``M x N`` blocks (centred on the image, in B's frame) covers
the frame. A block takes part when it lies fully inside the overlap mask and is
textured (intensity standard deviation of warped A >= ``texture_threshold``);
:func:`kfcore.matching.sad.search_blocks` then finds its displacement into B, searching
only positions fully inside the overlap (B's overlap region ``B_L`` of eq. 20),
within ``search_radius`` (or exhaustively). Placing every searched block at its
matched position gives the rebuilt overlap region of A.

Exposure (issue 10): when B is brighter or darker than warped A over the
overlap by more than ``exposure_tolerance`` (the ratio of their gray-level
spreads, :func:`exposure_match`), A's blocks are brought to B's exposure by
that gain and offset before the SAD search (SAD compares gray levels, so a
30 % exposure step between two frames would otherwise shift the minimum of
many blocks). Frames of the same exposure are searched as they are.

Each block gets a status: ``"excluded"`` here (with ``excluded_reason``
``"outside"``, ``"flat"`` or ``"no candidate"``) or ``"searched"``;
:func:`kfcore.matching.mismatch.classify_blocks` turns ``"searched"`` into
``"matched"`` / ``"mismatched"``.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math

import cv2
import numpy as np

from kfcore.matching.overlap import Overlap
from kfcore.matching.sad import BlockSearcher
from kfcore.matching.sad_inputs import candidate_positions_ok, window_view
from kfcore.matching.sad_tables import ImageTables

__all__ = ["Subblocks", "SearchableBlocks", "block_grid", "rebuild_subblocks", "searchable_blocks",
           "gather_blocks", "exposure_match", "STATUSES", "EXPOSURE_PERCENTILES",
           "EXPOSURE_MIN_CORRELATION", "EXPOSURE_AGREEMENT"]

#: Percentiles of the overlap's gray levels whose spread gives the exposure gain.
EXPOSURE_PERCENTILES = (5.0, 95.0)
#: Smallest Pearson correlation of warped A and B over the overlap for the exposure match (true
#: overlaps: 0.70-0.98 on the simulator and the real pairs; the wrong fit pg2/pg5: 0.31).
EXPOSURE_MIN_CORRELATION = 0.5
#: Largest relative disagreement of the median ratio with the spread gain of an exposure step.
EXPOSURE_AGREEMENT = 0.15

STATUSES = ("matched", "mismatched", "excluded", "searched")


@dataclass(frozen=True, eq=False)
class Subblocks:
    """Per-block results over the grid (``K = rows * cols`` blocks, row-major).

    Attributes
    ----------
    grid_shape : (int, int)
        Number of block rows and columns.
    block_shape : (int, int)
        ``(M, N)`` pixels.
    origins : ndarray, (K, 2) int64
        Top-left corner ``(row, col)`` of each block in B's frame (warped A).
    displacement : ndarray, (K, 2) int64
        ``(drow, dcol)``: the block matches B at ``origins + displacement``
        (0 when not searched).
    sad : ndarray, (K,) float64
        SAD at the match (``inf`` when not searched).
    texture : ndarray, (K,) float64
        Standard deviation of warped A (rounded to uint8) over the block (gray levels).
    inside : ndarray, (K,) bool
        Block fully inside the overlap mask.
    searched : ndarray, (K,) bool
        A displacement was found (inside, textured, with a candidate).
    status : ndarray, (K,) str
        ``"matched"``, ``"mismatched"``, ``"excluded"`` (or ``"searched"`` before
        :func:`kfcore.matching.mismatch.classify_blocks`).
    excluded_reason : ndarray, (K,) str
        ``"outside"``, ``"flat"``, ``"no candidate"`` or ``""``.
    threshold : ndarray, (K, 2) float64
        Eq. (22) threshold ``(rows, cols)`` of each block (NaN before classification).
    radius : int or None
        Search radius used (None = exhaustive).
    method : str
        SAD method used.
    exposure : (float, float) or None
        ``(gain, offset)`` applied to warped A's gray levels before the search
        (:func:`exposure_match`), None when A was searched as it was.
    """

    grid_shape: tuple[int, int]
    block_shape: tuple[int, int]
    origins: np.ndarray
    displacement: np.ndarray
    sad: np.ndarray
    texture: np.ndarray
    inside: np.ndarray
    searched: np.ndarray
    status: np.ndarray
    excluded_reason: np.ndarray
    threshold: np.ndarray
    radius: int | None
    method: str
    exposure: tuple | None = None

    def __len__(self) -> int:
        return int(self.origins.shape[0])

    @property
    def matched(self) -> np.ndarray:
        return self.status == "matched"

    @property
    def mismatched(self) -> np.ndarray:
        return self.status == "mismatched"

    @property
    def excluded(self) -> np.ndarray:
        return self.status == "excluded"

    @property
    def n_matched(self) -> int:
        return int(self.matched.sum())

    @property
    def centres(self) -> np.ndarray:
        """``(u, v)`` pixel centre of each block (at its grid position), shape (K, 2)."""
        m, n = self.block_shape
        return np.column_stack([self.origins[:, 1] + (n - 1) / 2.0,
                                self.origins[:, 0] + (m - 1) / 2.0])

    def count(self, status: str) -> int:
        return int((self.status == status).sum())


def block_grid(shape: tuple[int, int], block_shape: tuple[int, int]) -> tuple[np.ndarray,
                                                                              tuple[int, int]]:
    """Origins ``(K, 2)`` of a grid of blocks centred on an image, and the grid shape.

    The origins array is shared between calls with the same sizes (read-only).

    Raises
    ------
    ValueError
        When the block is larger than the image.
    """
    return _block_grid((int(shape[0]), int(shape[1])), (int(block_shape[0]), int(block_shape[1])))


@functools.lru_cache(maxsize=32)
def _block_grid(shape, block_shape):
    h, w = shape
    m, n = block_shape
    rows, cols = h // m, w // n
    if rows == 0 or cols == 0:
        raise ValueError(f"block_shape {block_shape} is larger than the working image {shape}")
    r0, c0 = (h - rows * m) // 2, (w - cols * n) // 2
    rr, cc = np.meshgrid(r0 + m * np.arange(rows), c0 + n * np.arange(cols), indexing="ij")
    origins = np.column_stack([rr.ravel(), cc.ravel()]).astype(np.int64)
    origins.flags.writeable = False
    return origins, (rows, cols)


def gather_blocks(image: np.ndarray, origins: np.ndarray, block_shape) -> np.ndarray:
    """Pixels of the blocks at ``origins`` as a ``(K, M, N)`` array (a copy; no Python loop)."""
    windows = window_view(np.asarray(image), tuple(int(v) for v in block_shape))
    return windows[origins[:, 0], origins[:, 1]]


def _as_uint8(image: np.ndarray) -> np.ndarray:
    if image.dtype == np.uint8:
        return image
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


@dataclass(frozen=True, eq=False)
class SearchableBlocks:
    """Which grid blocks the subblock stage will search, before any SAD.

    Attributes
    ----------
    inside : ndarray, (K,) bool
        Block fully inside the overlap mask.
    texture : ndarray, (K,) float64
        Standard deviation of warped A (rounded to uint8) over the block.
    todo : ndarray, (K,) bool
        Inside and textured: the blocks :func:`rebuild_subblocks` searches.
    warped_u8 : ndarray, (H, W) uint8
        Warped A rounded to uint8 (what the SAD search reads).
    positions_ok : ndarray, (H - M + 1, W - N + 1) bool or None
        Where a block lies fully inside the overlap mask
        (:func:`kfcore.matching.sad_inputs.candidate_positions_ok`): the candidate positions
        of the SAD search, and ``inside`` at the grid origins.
    """

    inside: np.ndarray
    texture: np.ndarray
    todo: np.ndarray
    warped_u8: np.ndarray
    positions_ok: np.ndarray | None = None

    @property
    def n_todo(self) -> int:
        """Blocks searched: an upper bound of ``N_k`` and so of ``S = N_k * r`` (r <= 1)."""
        return int(self.todo.sum())


def searchable_blocks(overlap: Overlap, *, block_shape=(16, 16),
                      texture_threshold: float = 4.0) -> SearchableBlocks:
    """The blocks of the grid inside the overlap and textured (no SAD: box sums only).

    Their number bounds the similarity of the match from above (``N_k`` counts
    a subset of them and ``r <= 1``), which lets localization skip keyframes
    that cannot win without changing the winner.
    """
    warped, mask = overlap.warped_a, overlap.mask
    block = (int(block_shape[0]), int(block_shape[1]))
    origins, _ = block_grid(warped.shape, block)
    m, n = block
    r, c = origins[:, 0], origins[:, 1]

    def box(table):
        return table[r + m, c + n] - table[r, c + n] - table[r + m, c] + table[r, c]

    # a block is inside when every pixel is: the positions where the SAD search may place
    # a block, read at the grid origins
    positions_ok = candidate_positions_ok(mask.shape, block, mask)
    inside = positions_ok[r, c]
    a8 = _as_uint8(warped)
    # block sums and sums of squares are integers, exact in both tables: the sums in
    # int32 while they fit (a far faster integral2 than float64 for both)
    sdepth = cv2.CV_32S if 255 * a8.size < 2**31 else cv2.CV_64F
    s1, s2 = cv2.integral2(a8, sdepth=sdepth, sqdepth=cv2.CV_64F)
    area = float(m * n)
    mean = box(s1) / area
    texture = np.sqrt(np.maximum(box(s2) / area - mean * mean, 0.0))
    todo = inside & ~(texture < texture_threshold)
    return SearchableBlocks(inside=inside, texture=texture, todo=todo, warped_u8=a8,
                            positions_ok=positions_ok)


#: the search order with ``stop``: every ``_SPREAD``-th block first (spread over the frame)
_SPREAD = 5


def _percentiles_u8(values: np.ndarray, qs) -> np.ndarray:
    """Percentiles of uint8 values (the lowest gray level reaching each share), off the histogram."""
    cum = np.cumsum(np.bincount(values, minlength=256))
    return np.searchsorted(cum, np.asarray(qs, np.float64) / 100.0 * values.size).astype(
        np.float64)


def exposure_match(warped_u8: np.ndarray, image_b_u8: np.ndarray, mask: np.ndarray, *,
                   tolerance: float = 0.0) -> tuple[float, float] | None:
    """Gain and offset that bring warped A's gray levels to B's over the overlap.

    ``gain`` is the ratio of the spreads (:data:`EXPOSURE_PERCENTILES`) of B
    and of warped A over ``mask`` (read on every other row and column),
    ``offset`` makes their medians agree:
    ``B ~ gain * A + offset``. Moments of the two histograms, not a regression
    of B on A, so a slight misalignment does not shrink the gain.

    Returns None when the overlap is empty, A's spread is zero, the gain is
    within ``tolerance`` of 1, the ratio of the medians disagrees with the gain
    by more than :data:`EXPOSURE_AGREEMENT` (a change of content, not of
    exposure), or the two overlaps do not look alike (Pearson
    correlation of their pixels below :data:`EXPOSURE_MIN_CORRELATION`: the
    fit is wrong or the content differs, and a gain would only make unrelated
    blocks look alike).
    """
    # every other row and column: a quarter of the pixels give the same histogram moments
    sub = mask[::2, ::2]
    a = warped_u8[::2, ::2][sub]
    if a.size == 0:
        return None
    b = image_b_u8[::2, ::2][sub]
    lo, hi = EXPOSURE_PERCENTILES
    pa = _percentiles_u8(a, [lo, 50.0, hi])
    pb = _percentiles_u8(b, [lo, 50.0, hi])
    if pa[2] - pa[0] <= 0:
        return None
    gain = float((pb[2] - pb[0]) / (pa[2] - pa[0]))
    if abs(gain - 1.0) <= tolerance or pa[1] <= 0 or pb[1] <= 0:
        return None
    # an exposure step scales every gray level: the medians must change by the same gain (the
    # spreads of two views of a scene also differ when a lamp or a wall enters one of them,
    # their medians hardly: 0.45-1.22 against 0.99-1.06 on the tiny building)
    if abs(math.log(float(pb[1] / pa[1]) / gain)) > math.log(1.0 + EXPOSURE_AGREEMENT):
        return None
    step = max(1, a.size // 50000)                       # the correlation of a sample
    av, bv = a[::step].astype(np.float64), b[::step].astype(np.float64)
    if av.std() == 0 or bv.std() == 0 or \
            float(np.corrcoef(av, bv)[0, 1]) < EXPOSURE_MIN_CORRELATION:
        return None
    return gain, float(pb[1] - gain * pa[1])


def rebuild_subblocks(overlap: Overlap, image_b: np.ndarray, *, block_shape=(16, 16),
                      search_radius: int | None = 8, sad_method: str = "fast",
                      texture_threshold: float = 4.0,
                      searchable: SearchableBlocks | None = None,
                      stop=None, stop_after=(), tables_b: ImageTables | None = None,
                      exposure_tolerance: float | None = None,
                      ) -> tuple[Subblocks, np.ndarray, np.ndarray] | None:
    """Match the blocks of A's overlap region into B's, and rebuild A's overlap.

    Parameters
    ----------
    overlap : Overlap
        Warped A and the overlap mask (B's frame).
    image_b : ndarray, (H, W)
        B's gray working image.
    block_shape : (int, int)
        ``(M, N)``.
    search_radius : int or None
        SAD search radius (None = exhaustive over the overlap).
    sad_method : {"fast", "full"}
        :func:`kfcore.matching.sad.search_blocks` method.
    texture_threshold : float
        Blocks with a smaller intensity standard deviation are flat (excluded).
    searchable : SearchableBlocks, optional
        :func:`searchable_blocks` of this overlap with the same block shape and
        texture threshold, when already computed (it is not recomputed).
    stop : callable, optional
        ``stop(done, displacement, valid) -> bool``, asked after each count
        of searched blocks in ``stop_after``: ``done`` are the grid indices
        searched so far, ``displacement`` ``(len(done), 2)`` and ``valid``
        ``(len(done),)`` their results. When it returns True the search ends
        there and None is returned (this is how localization abandons a
        keyframe that can no longer win). With ``stop`` the blocks are
        searched in an order spread over the frame (every 5th block of the
        grid first, then the next, ...); a block's result does not depend on
        the blocks searched with it.
    stop_after : sequence of int
        Counts of searched blocks after which ``stop`` is asked.
    tables_b : kfcore.matching.sad_tables.ImageTables, optional
        The search tables of ``image_b`` when it is uint8 and they are already
        computed (:attr:`kfcore.matching.features.Features.search_tables`); ignored otherwise.
    exposure_tolerance : float or None
        When the gain of :func:`exposure_match` differs from 1 by more than
        this (and the overlaps correlate), warped A's blocks are searched at B's exposure
        (``clip(gain * A + offset)``, recorded in ``Subblocks.exposure``);
        None (default) never.

    Returns
    -------
    blocks : Subblocks
        Status ``"searched"`` or ``"excluded"``.
    rebuilt_a : ndarray, (H, W) float32
        Every searched block of warped A placed at its matched position in B's
        frame (0 elsewhere; later blocks overwrite earlier ones where they overlap).
    rebuilt_mask : ndarray, (H, W) bool
        Pixels of ``rebuilt_a`` covered by a placed block.
    None
        When ``stop`` ended the search.
    """
    warped, mask = overlap.warped_a, overlap.mask
    if image_b.shape != warped.shape:
        raise ValueError(f"image_b has shape {image_b.shape}, warped A has {warped.shape}")
    if stop is not None and not callable(stop):
        raise ValueError(f"stop must be callable, got {type(stop).__name__}")
    try:
        cuts = sorted({int(c) for c in stop_after})
    except (TypeError, ValueError):
        raise ValueError(f"stop_after must be a sequence of block counts, got {stop_after!r}") \
            from None
    block = (int(block_shape[0]), int(block_shape[1]))
    origins, grid = block_grid(warped.shape, block)
    k = origins.shape[0]
    cand = searchable
    if cand is None:
        cand = searchable_blocks(overlap, block_shape=block, texture_threshold=texture_threshold)
    elif cand.todo.shape != (k,):
        raise ValueError(f"searchable covers {cand.todo.shape[0]} blocks, the grid has {k}")
    inside, texture, a8 = cand.inside, cand.texture, cand.warped_u8
    flat = texture < texture_threshold
    todo = cand.todo

    displacement = np.zeros((k, 2), dtype=np.int64)
    sad = np.full(k, np.inf)
    searched = np.zeros(k, dtype=bool)
    idx = np.flatnonzero(todo)
    b8 = _as_uint8(image_b)
    exposure = None
    if exposure_tolerance is not None and idx.size:
        exposure = exposure_match(a8, b8, mask, tolerance=exposure_tolerance)
        if exposure is not None:
            a8 = np.clip(np.rint(a8.astype(np.float32) * np.float32(exposure[0])
                                 + np.float32(exposure[1])), 0, 255).astype(np.uint8)
    if idx.size:
        if tables_b is not None and tables_b.image is not b8:
            tables_b = None
        positions_ok = cand.positions_ok
        if positions_ok is not None and positions_ok.shape != (
                mask.shape[0] - block[0] + 1, mask.shape[1] - block[1] + 1):
            positions_ok = None
        searcher = BlockSearcher(a8, b8, block, radius=search_radius, method=sad_method,
                                 valid_b=mask, tables_b=tables_b, positions_ok=positions_ok)
        if stop is None:
            parts = [idx]
        else:
            spread = np.concatenate([idx[j::_SPREAD] for j in range(_SPREAD)])
            parts = np.split(spread, [c for c in cuts if 0 < c < idx.size])
        for j, part in enumerate(parts):
            found = searcher.search(origins[part])
            displacement[part] = found.displacement
            sad[part] = found.sad
            searched[part] = found.valid
            if stop is not None and j < len(parts) - 1:
                done = np.sort(np.concatenate(parts[:j + 1]))
                if stop(done, displacement[done], searched[done]):
                    return None
    reason = np.full(k, "", dtype="<U12")
    reason[~inside] = "outside"
    reason[inside & flat] = "flat"
    reason[todo & ~searched] = "no candidate"
    status = np.full(k, "excluded", dtype="<U10")
    status[searched] = "searched"

    rebuilt = np.zeros(warped.shape, dtype=np.float32)
    placed = np.flatnonzero(searched)
    if placed.size:
        pix = gather_blocks(warped, origins[placed], block)
        target = origins[placed] + displacement[placed]
        # assignment through writeable overlapping windows lands in the base image;
        # where placed blocks overlap, the later block wins
        window_view(rebuilt, block, writeable=True)[target[:, 0], target[:, 1]] = pix
        # covered pixels: a 1 at each block's top-left corner, dilated by the block
        # anchored at its bottom-right pixel (the union of the placed blocks)
        corners = np.zeros(warped.shape, dtype=np.uint8)
        corners[target[:, 0], target[:, 1]] = 1
        rebuilt_mask = cv2.dilate(corners, np.ones(block, np.uint8),
                                  anchor=(block[1] - 1, block[0] - 1)).astype(bool)
    else:
        rebuilt_mask = np.zeros(warped.shape, dtype=bool)
    blocks = Subblocks(grid_shape=grid, block_shape=block, origins=origins,
                       displacement=displacement, sad=sad, texture=texture, inside=inside,
                       searched=searched, status=status,
                       excluded_reason=reason, threshold=np.full((k, 2), np.nan),
                       radius=search_radius, method=sad_method, exposure=exposure)
    return blocks, rebuilt, rebuilt_mask
