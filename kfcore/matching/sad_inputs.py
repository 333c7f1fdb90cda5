"""What the block-search modules share: input checks, block views, legal positions, budgets.

:func:`candidate_positions_ok` (where a block may sit in B), :func:`window_view`
(the strided view of every block of an image), the checks behind the
``ValueError`` messages of :func:`kfcore.matching.sad.search_blocks`, and the
memory budgets of the kernels. The checks and budgets are package-internal
(leading underscore): only the ``kfcore.matching.sad*`` modules import them.
"""

from __future__ import annotations

import numbers

import cv2
import numpy as np

__all__ = ["candidate_positions_ok"]

#: elements of the largest temporary array the kernels create (bounds memory)
_CHUNK_ELEMENTS = 1 << 22
#: elements of the temporaries of gathered candidates (kept within the CPU caches)
_CACHE_ELEMENTS = 1 << 17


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

