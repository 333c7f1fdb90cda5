"""Stage 6: mismatched subblocks (eq. 21-22) and N_k.

After the rigid alignment a correct block moves only by the residual wall
distortion, which grows with the distance from the image centre. Eq. (22)
bounds the displacement of a block at offset ``(x, y)`` from the principal
point by an affine model ``dP(x, y) = R(dH_T) (x, y) + (dx_T, dy_T)``. As a
bound on the block's *displacement* this project reads it as the displacement
a residual rotation of up to ``dH_T`` (either sign) about the principal point
plus a residual shift of ``(dx_T, dy_T)`` could cause::

    thr_x(x, y) = (1 - cos dH_T) |x| + sin dH_T |y| + dx_T      (columns, u)
    thr_y(x, y) = sin dH_T |x| + (1 - cos dH_T) |y| + dy_T      (rows, v)

(the largest ``|(R(+-dH_T) - I) (x, y)|`` on each axis, plus the shift). A
searched block whose ``|dcol| > thr_x`` or ``|drow| > thr_y`` is
``"mismatched"``, otherwise ``"matched"``; excluded blocks (outside the mask,
flat, no candidate) stay excluded. ``N_k`` is the number of matched blocks.
"""

from __future__ import annotations

from dataclasses import replace
import functools
import math

import numpy as np

from kfcore.camera import Camera
from kfcore.matching.subblocks import Subblocks

__all__ = ["mismatch_threshold", "classify_blocks", "block_thresholds"]


def mismatch_threshold(offsets, *, dh_deg: float, dx_px: float, dy_px: float) -> np.ndarray:
    """Eq. (22) threshold at block offsets ``(x, y)`` from the principal point.

    Parameters
    ----------
    offsets : array_like, (K, 2)
        ``(x, y) = (u - cx, v - cy)`` of the block centres, pixels.
    dh_deg : float
        ``dH_T``, degrees.
    dx_px, dy_px : float
        ``dx_T``, ``dy_T``, pixels.

    Returns
    -------
    ndarray, (K, 2)
        ``(thr_y, thr_x)``: the largest allowed ``|drow|`` and ``|dcol|`` (same
        order as a block displacement).
    """
    p = np.abs(np.asarray(offsets, dtype=np.float64).reshape(-1, 2))
    t = math.radians(dh_deg)
    s, c1 = math.sin(t), 1.0 - math.cos(t)
    thr_x = c1 * p[:, 0] + s * p[:, 1] + dx_px
    thr_y = s * p[:, 0] + c1 * p[:, 1] + dy_px
    return np.column_stack([thr_y, thr_x])


def classify_blocks(blocks: Subblocks, camera: Camera, *, dh_deg: float = 1.0,
                    dx_px: float = 2.0, dy_px: float = 2.0) -> Subblocks:
    """Mark searched blocks ``"matched"`` or ``"mismatched"`` by the eq. (22) threshold.

    Parameters
    ----------
    blocks : Subblocks
        From :func:`kfcore.matching.subblocks.rebuild_subblocks`.
    camera : Camera
        Working camera (its principal point is the origin of ``(x, y)``).
    dh_deg, dx_px, dy_px : float
        ``dH_T``, ``dx_T``, ``dy_T``.

    Returns
    -------
    Subblocks
        A copy with ``status`` and ``threshold`` filled in.
    """
    thr = block_thresholds(blocks.origins, blocks.block_shape, camera, dh_deg=dh_deg,
                           dx_px=dx_px, dy_px=dy_px).copy()
    exceeds = (np.abs(blocks.displacement) > thr).any(axis=1)
    status = np.full(len(blocks), "excluded", dtype="<U10")
    status[blocks.searched & exceeds] = "mismatched"
    status[blocks.searched & ~exceeds] = "matched"
    return replace(blocks, status=status, threshold=thr)


def block_thresholds(origins, block_shape, camera: Camera, *, dh_deg: float, dx_px: float,
                     dy_px: float) -> np.ndarray:
    """Eq. (22) threshold of blocks at ``origins`` (top-left ``(row, col)``), read-only.

    The :func:`mismatch_threshold` at the block centres
    (:attr:`kfcore.matching.subblocks.Subblocks.centres`) from the camera's principal
    point. It depends only on the grid, the camera and the thresholds, so it
    is computed once and kept (every match of a map uses the same grid).
    """
    org = np.ascontiguousarray(origins, dtype=np.int64)
    return _block_thresholds(org.tobytes(), org.shape, (int(block_shape[0]), int(block_shape[1])),
                             float(camera.cx), float(camera.cy), float(dh_deg), float(dx_px),
                             float(dy_px))


@functools.lru_cache(maxsize=32)
def _block_thresholds(origins_bytes, shape, block_shape, cx, cy, dh_deg, dx_px, dy_px):
    origins = np.frombuffer(origins_bytes, dtype=np.int64).reshape(shape)
    m, n = block_shape
    # the expressions of Subblocks.centres and Camera.principal_point
    centres = np.column_stack([origins[:, 1] + (n - 1) / 2.0, origins[:, 0] + (m - 1) / 2.0])
    thr = mismatch_threshold(centres - np.array([cx, cy]), dh_deg=dh_deg, dx_px=dx_px,
                             dy_px=dy_px)
    thr.flags.writeable = False
    return thr
