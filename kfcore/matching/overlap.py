"""Stage 4: overlap extraction (Fig. 3-4) — A warped into B's frame, and where both see.

With the rigid motion of the ceiling (a 2x3 pixel map A -> B), A is resampled
into B's pixel grid (``cv2.warpAffine``, bilinear). A pixel of B belongs to the
overlap when its pre-image in A lies inside A, ``border`` pixels away from A's
edge (so no interpolated pixel mixes in the outside). The same test the other
way gives the overlap region in A's own frame.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools

import cv2
import numpy as np

__all__ = ["Overlap", "extract_overlap", "coverage_mask", "blocks_possibly_inside"]


@dataclass(frozen=True, eq=False)
class Overlap:
    """Result of :func:`extract_overlap`.

    Attributes
    ----------
    warped_a : ndarray, (H, W)
        A resampled into B's frame (0 outside ``mask``), same dtype as A
        (uint8 or float32).
    mask : ndarray, (H, W) bool
        Overlap in B's frame: pixels of B that A also sees (``region_b``).
    matrix_px : ndarray, (2, 3)
        The pixel map A -> B used.
    fraction : float
        Share of B's pixels in the overlap.
    shape_a : (int, int)
        ``(height, width)`` of A.
    border : float
        Margin kept from the image edges.

    ``region_a`` (the overlap in A's own frame) is computed on first access:
    the matching itself does not need it.
    """

    warped_a: np.ndarray
    mask: np.ndarray
    matrix_px: np.ndarray
    fraction: float
    shape_a: tuple[int, int]
    border: float = 0.0

    @functools.cached_property
    def region_a(self) -> np.ndarray:
        """Overlap in A's own frame: pixels of A that land inside B, (H_A, W_A) bool."""
        return coverage_mask(_invert(self.matrix_px), self.shape_a, self.mask.shape,
                             border=self.border)

    @property
    def region_b(self) -> np.ndarray:
        """Overlap in B's frame (same as ``mask``)."""
        return self.mask

    def overlap_b(self, image_b: np.ndarray) -> np.ndarray:
        """B's overlap region: ``image_b`` with everything outside the mask set to 0."""
        return np.where(self.mask, image_b, 0).astype(np.float32)


def _det(matrix: np.ndarray) -> float:
    return float(matrix[0, 0] * matrix[1, 1] - matrix[0, 1] * matrix[1, 0])


def _invert(matrix: np.ndarray) -> np.ndarray:
    """Inverse of a 2x3 affine map (closed form; cheaper than numpy.linalg at this size)."""
    (a, b, tx), (c, d, ty) = matrix
    det = a * d - b * c
    ia, ib, ic, id_ = d / det, -b / det, -c / det, a / det
    return np.array([[ia, ib, -(ia * tx + ib * ty)], [ic, id_, -(ic * tx + id_ * ty)]])


def coverage_mask(matrix_px: np.ndarray, shape: tuple[int, int], source_shape: tuple[int, int],
                  *, border: float = 0.0) -> np.ndarray:
    """Pixels ``x`` of an image of ``shape`` whose pre-image ``M^-1 x`` lies inside the source.

    Parameters
    ----------
    matrix_px : ndarray, (2, 3)
        Map source pixels -> destination pixels.
    shape, source_shape : (int, int)
        ``(height, width)`` of destination and source.
    border : float
        Pre-images must be at least this far inside the source's pixel centres.
    """
    inv = _invert(np.asarray(matrix_px, dtype=np.float64))
    h, w = shape
    hs, ws = source_shape
    u = np.arange(w, dtype=np.float32)
    v = np.arange(h, dtype=np.float32)
    inv = inv.astype(np.float32)
    su = inv[0, 0] * u[None, :] + (inv[0, 1] * v + inv[0, 2])[:, None]
    sv = inv[1, 0] * u[None, :] + (inv[1, 1] * v + inv[1, 2])[:, None]
    return ((su >= border) & (su <= ws - 1 - border) & (sv >= border) & (sv <= hs - 1 - border))


def extract_overlap(image_a: np.ndarray, image_b: np.ndarray, matrix_px, *,
                    border: float = 0.0) -> Overlap:
    """Warp A into B's frame and find the overlap of the two views.

    Parameters
    ----------
    image_a, image_b : ndarray, (H, W)
        Gray working images (uint8, or float: warped as float32).
    matrix_px : array_like, (2, 3)
        Pixel affine map A -> B (:attr:`RigidFit.matrix_px`).
    border : float
        Margin, pixels, kept from A's edge.

    Returns
    -------
    Overlap

    Raises
    ------
    ValueError
        When the images are not 2-D or the matrix is not an invertible 2x3 map.
    """
    m = np.asarray(matrix_px, dtype=np.float64)
    if m.shape != (2, 3) or not np.isfinite(m).all():
        raise ValueError(f"matrix_px must be a finite 2x3 array, got shape {m.shape}")
    if abs(_det(m)) < 1e-12:
        raise ValueError("matrix_px is not invertible")
    if image_a.ndim != 2 or image_b.ndim != 2:
        raise ValueError(f"images must be 2-D gray arrays, got {image_a.shape} and {image_b.shape}")
    h, w = image_b.shape
    src = image_a if image_a.dtype == np.uint8 else np.asarray(image_a, dtype=np.float32)
    warped = cv2.warpAffine(src, m, (w, h),
                            flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    mask = coverage_mask(m, (h, w), image_a.shape, border=border)
    if warped.dtype == np.uint8:
        np.multiply(warped, mask, out=warped)      # x * 1 = x, x * 0 = 0: exact in uint8
    else:
        warped[~mask] = 0
    # the mean of a bool mask is its count over its size (an exact integer sum)
    fraction = np.count_nonzero(mask) / mask.size
    return Overlap(warped_a=warped, mask=mask, matrix_px=m, fraction=float(fraction),
                   shape_a=(int(image_a.shape[0]), int(image_a.shape[1])), border=float(border))


def blocks_possibly_inside(matrix_px, shape_a: tuple[int, int], origins, block_shape, *,
                           border: float = 0.0, slack: float = 1e-2) -> np.ndarray:
    """Blocks of B's frame that may lie fully inside the overlap, without warping.

    The overlap is the pre-image of A's rectangle, a convex region, so a block
    lies inside exactly when its four corner pixels do. The corners are tested
    with ``slack`` pixels to spare (more than the float32 rounding of
    :func:`coverage_mask`), so every block inside the overlap mask of
    :func:`extract_overlap` is flagged here: their count is an upper bound of
    the blocks the subblock stage can search, known before any pixel is read.

    Parameters
    ----------
    matrix_px : array_like, (2, 3)
        Pixel map A -> B.
    shape_a : (int, int)
        ``(height, width)`` of A.
    origins : ndarray, (K, 2)
        Top-left ``(row, col)`` of the blocks in B's frame.
    block_shape : (int, int)
        ``(M, N)``.
    border, slack : float
        The border of :func:`extract_overlap`; the spare margin, pixels.

    Returns
    -------
    ndarray, (K,) bool
    """
    inv = _invert(np.asarray(matrix_px, dtype=np.float64))
    hs, ws = shape_a
    m, n = block_shape
    org = np.asarray(origins, dtype=np.float64)
    inside = np.ones(org.shape[0], dtype=bool)
    lo_u, hi_u = border - slack, ws - 1 - border + slack
    lo_v, hi_v = border - slack, hs - 1 - border + slack
    for dv in (0, m - 1):
        for du in (0, n - 1):
            u, v = org[:, 1] + du, org[:, 0] + dv
            su = inv[0, 0] * u + inv[0, 1] * v + inv[0, 2]
            sv = inv[1, 0] * u + inv[1, 1] * v + inv[1, 2]
            inside &= (su >= lo_u) & (su <= hi_u) & (sv >= lo_v) & (sv <= hi_v)
    return inside
