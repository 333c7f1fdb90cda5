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
import math

import numpy as np

from kfcore.camera import Camera
from kfcore.subblocks import Subblocks

__all__ = ["mismatch_threshold", "classify_blocks"]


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
        From :func:`kfcore.subblocks.rebuild_subblocks`.
    camera : Camera
        Working camera (its principal point is the origin of ``(x, y)``).
    dh_deg, dx_px, dy_px : float
        ``dH_T``, ``dx_T``, ``dy_T``.

    Returns
    -------
    Subblocks
        A copy with ``status`` and ``threshold`` filled in.
    """
    offsets = blocks.centres - camera.principal_point
    thr = mismatch_threshold(offsets, dh_deg=dh_deg, dx_px=dx_px, dy_px=dy_px)
    exceeds = (np.abs(blocks.displacement) > thr).any(axis=1)
    status = np.full(len(blocks), "excluded", dtype="<U10")
    status[blocks.searched & exceeds] = "mismatched"
    status[blocks.searched & ~exceeds] = "matched"
    return replace(blocks, status=status, threshold=thr)
