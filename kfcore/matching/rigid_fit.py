"""Stage 3: rigid motion of the ceiling between A and B (eq. 5), least squares.

The fit is done in *metric* offsets (:mod:`kfcore.camera`):
``q_B = R(alpha) q_A + tau`` with no scale, minimising ``sum |q_B - R q_A - tau|^2``
(closed form: the 2-D Kabsch / Procrustes solution). The pixel map of A onto B
is :meth:`Camera.motion_matrix_pixels`; the relative pose of B in A's body
frame is :func:`kfcore.camera.relative_pose_from_motion`.

Sign: ``alpha`` is the rotation of the image content from A to B, the angle
OpenCV's ``estimateAffinePartial2D`` would give on the pixels (for square
pixels); the heading change is ``dH = h_B - h_A = -alpha``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from kfcore.camera import Camera, relative_pose_from_motion, rotation

__all__ = ["RigidFit", "fit_rigid", "fit_rigid_robust"]


@dataclass(frozen=True, eq=False)
class RigidFit:
    """Least-squares rigid motion ``q_B = R(alpha) q_A + tau_m`` of the ceiling.

    Attributes
    ----------
    alpha : float
        Rotation, radians (image content A -> B; ``dH = -alpha``).
    tau_m : ndarray, (2,)
        Translation, metres (metric offsets of B).
    matrix_px : ndarray, (2, 3)
        Pixel affine map A -> B (``cv2.warpAffine`` convention).
    residuals_px : ndarray, (n,)
        Distance between each point of B and its point of A mapped by
        ``matrix_px``, pixels (all the points given, inliers or not).
    residual_px : float
        RMS of ``residuals_px`` over the inliers.
    n_points : int
        Number of points the final fit used.
    inliers : ndarray, (n,) bool
        Points used by the final fit.
    """

    alpha: float
    tau_m: np.ndarray
    matrix_px: np.ndarray
    residuals_px: np.ndarray
    residual_px: float
    n_points: int
    inliers: np.ndarray

    @property
    def dH(self) -> float:
        """Heading change ``h_B - h_A``, radians."""
        return float(-self.alpha)

    @property
    def dH_deg(self) -> float:
        return math.degrees(self.dH)

    @property
    def relative_pose(self) -> np.ndarray:
        """``(dx, dy, dheading)`` of B in A's body frame (metres, radians)."""
        return relative_pose_from_motion(self.alpha, self.tau_m)


def _kabsch(qa: np.ndarray, qb: np.ndarray) -> tuple[float, np.ndarray]:
    ca, cb = qa.mean(axis=0), qb.mean(axis=0)
    a, b = qa - ca, qb - cb
    s_cos = float(np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    s_sin = float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    alpha = math.atan2(s_sin, s_cos)
    tau = cb - rotation(alpha) @ ca
    return alpha, tau


def _check_points(points_a, points_b, minimum: int):
    pa = np.asarray(points_a, dtype=np.float64)
    pb = np.asarray(points_b, dtype=np.float64)
    if pa.ndim != 2 or pa.shape[1:] != (2,) or pb.shape != pa.shape:
        raise ValueError(f"points_a and points_b must both have shape (n, 2), got {pa.shape} "
                         f"and {pb.shape}")
    if pa.shape[0] < minimum:
        raise ValueError(f"a rigid fit needs at least {minimum} point pairs, got {pa.shape[0]}")
    if not (np.isfinite(pa).all() and np.isfinite(pb).all()):
        raise ValueError("rigid fit points contain NaN or infinite values")
    return pa, pb


def _result(pa, pb, camera: Camera, alpha, tau, inliers) -> RigidFit:
    m = camera.motion_matrix_pixels(alpha, tau)
    pred = pa @ m[:, :2].T + m[:, 2]
    res = np.hypot(*(pred - pb).T)
    rms = float(np.sqrt(np.mean(res[inliers] ** 2))) if inliers.any() else float("nan")
    return RigidFit(alpha=float(alpha), tau_m=np.asarray(tau, dtype=np.float64), matrix_px=m,
                    residuals_px=res, residual_px=rms, n_points=int(inliers.sum()),
                    inliers=inliers)


def fit_rigid(points_a, points_b, camera: Camera) -> RigidFit:
    """Least-squares rotation + translation (no scale) from matched pixels of A and B.

    Parameters
    ----------
    points_a, points_b : array_like, (n, 2)
        Pixel coordinates ``(u, v)`` of the same ceiling points in A and B, n >= 2.
    camera : Camera
        The camera of these pixels.

    Returns
    -------
    RigidFit

    Raises
    ------
    ValueError
        Wrong shapes, fewer than 2 points, NaN.
    """
    pa, pb = _check_points(points_a, points_b, 2)
    alpha, tau = _kabsch(camera.pixels_to_metres(pa), camera.pixels_to_metres(pb))
    return _result(pa, pb, camera, alpha, tau, np.ones(len(pa), dtype=bool))


def fit_rigid_robust(points_a, points_b, camera: Camera, *, tolerance_px: float = 3.0,
                     iterations: int = 2, min_points: int = 2) -> RigidFit:
    """:func:`fit_rigid`, then drop points whose residual exceeds ``tolerance_px`` and refit.

    Parameters
    ----------
    points_a, points_b : array_like, (n, 2)
        Pixel coordinates in A and B.
    camera : Camera
    tolerance_px : float
        Residual above which a point is dropped.
    iterations : int
        Number of drop-and-refit rounds (stops early when nothing changes, or
        when fewer than ``min_points`` would remain).
    min_points : int
        Never refit on fewer points than this.

    Returns
    -------
    RigidFit
        ``inliers`` marks the points of the final fit.
    """
    pa, pb = _check_points(points_a, points_b, 2)
    qa, qb = camera.pixels_to_metres(pa), camera.pixels_to_metres(pb)
    inliers = np.ones(len(pa), dtype=bool)
    alpha, tau = _kabsch(qa, qb)
    for _ in range(int(iterations)):
        fit = _result(pa, pb, camera, alpha, tau, inliers)
        new = fit.residuals_px <= tolerance_px
        if new.sum() < max(2, min_points) or np.array_equal(new, inliers):
            return fit    # the fit of the current alpha, tau and inliers: nothing changes
        inliers = new
        alpha, tau = _kabsch(qa[inliers], qb[inliers])
    return _result(pa, pb, camera, alpha, tau, inliers)
