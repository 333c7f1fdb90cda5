"""Stage 7: similarity of two frames (eq. 23), ``S = N_k * r``.

``r`` is the Pearson correlation between the rebuilt overlap of A and B's
overlap region over the matched blocks: the pixels of each matched block of
warped A against the pixels of B where that block was placed.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np

from kfcore.matching.subblocks import Subblocks, gather_blocks

__all__ = ["Similarity", "pearson", "similarity"]


@dataclass(frozen=True)
class Similarity:
    """Result of :func:`similarity`.

    Attributes
    ----------
    similarity : float
        ``S = N_k * r`` (0 when ``N_k == 0``).
    n_correct : int
        ``N_k``, the number of matched blocks.
    correlation : float
        ``r`` (0 when undefined: no matched block or a constant side).
    n_pixels : int
        Pixels the correlation was computed over.
    """

    similarity: float
    n_correct: int
    correlation: float
    n_pixels: int


def pearson(x, y) -> float:
    """Pearson correlation of two equally long samples; 0.0 when either is constant or empty.

    Raises
    ------
    ValueError
        When the samples differ in length.
    """
    x = np.asarray(x).ravel()
    y = np.asarray(y).ravel()
    if x.shape != y.shape:
        raise ValueError(f"samples differ in length: {x.size} and {y.size}")
    if x.size < 2:
        return 0.0
    # centred float32 samples, float64 accumulation; einsum, not np.dot (BLAS threads are
    # slow on a shared, busy machine)
    xc = _centred(x)
    yc = _centred(y)
    sxx = float(np.einsum("i,i->", xc, xc, dtype=np.float64))
    syy = float(np.einsum("i,i->", yc, yc, dtype=np.float64))
    den = math.sqrt(sxx * syy)
    if den <= 1e-9 * max(x.size, 1):
        return 0.0
    return float(np.clip(np.einsum("i,i->", xc, yc, dtype=np.float64) / den, -1.0, 1.0))


def _centred(x: np.ndarray) -> np.ndarray:
    """``x.astype(float32) - float32(x.mean(dtype=float64))``, in one pass for uint8 samples."""
    if x.dtype != np.uint8:
        return x.astype(np.float32) - np.float32(x.mean(dtype=np.float64))
    # the sum of uint8 values is an integer far below 2**53, exact in any order: cv2's
    # integer sum over the array is the float64 sum numpy's mean divides by n; the
    # subtraction casts the uint8 values to float32 exactly, as astype does
    mean = cv2.sumElems(x)[0] / x.size
    return np.subtract(x, np.float32(mean), dtype=np.float32)


def similarity(blocks: Subblocks, warped_a: np.ndarray, image_b: np.ndarray) -> Similarity:
    """Eq. (23) over the matched blocks.

    Parameters
    ----------
    blocks : Subblocks
        Classified blocks (:func:`kfcore.matching.mismatch.classify_blocks`).
    warped_a : ndarray, (H, W)
        A warped into B's frame.
    image_b : ndarray, (H, W)
        B's working image.
    """
    idx = np.flatnonzero(blocks.matched)
    n_k = int(idx.size)
    if n_k == 0:
        return Similarity(0.0, 0, 0.0, 0)
    org = blocks.origins[idx]
    pa = gather_blocks(warped_a, org, blocks.block_shape)
    pb = gather_blocks(image_b, org + blocks.displacement[idx], blocks.block_shape)
    r = pearson(pa, pb)
    return Similarity(similarity=n_k * r, n_correct=n_k, correlation=r, n_pixels=int(pa.size))
