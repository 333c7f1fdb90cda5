"""The evidence behind a frame's localization: its status, the other place, the pose covariance.

A frame is

- ``localized`` when its best keyframe's similarity ``S`` reaches the
  threshold and no keyframe that places the frame somewhere else (farther
  than ``place_separation_m`` or turned by more than ``place_separation_deg``)
  comes close to that ``S`` (their ratio below ``ambiguity_ratio``);
- ``ambiguous`` when such a keyframe does come close: two places of the map
  look the same from here (identical rooms, a ceiling that repeats, a
  corridor that looks the same turned around), and one frame cannot tell
  them apart. It gets no pose by default, only a flagged best guess;
- ``not_localized`` when no keyframe reaches the threshold.

The pose covariance is first order: the rigid fit's least-squares covariance
from its ceiling points (isotropic noise of the fit's RMS residual, at least
:data:`MIN_POINT_SIGMA_PX`), carried through the relative pose and rotated
into the map frame by the keyframe's heading. The keyframe's own pose
uncertainty is not included (the map stores none yet).
"""

from __future__ import annotations

import math

import numpy as np

from kfcore.camera import relative_pose_from_motion, wrap_angle

__all__ = ["LOCALIZED", "AMBIGUOUS", "NOT_LOCALIZED", "STATUSES", "MIN_POINT_SIGMA_PX",
           "different_place", "relative_pose_covariance", "global_covariance"]

LOCALIZED = "localized"
AMBIGUOUS = "ambiguous"
NOT_LOCALIZED = "not_localized"
#: every status a frame can have
STATUSES = (LOCALIZED, AMBIGUOUS, NOT_LOCALIZED)
#: floor of the per-point noise of the covariance (keypoint localisation), working pixels
MIN_POINT_SIGMA_PX = 0.3


def different_place(pose_a, pose_b, *, separation_m: float, separation_deg: float) -> bool:
    """Whether two poses ``(x, y, heading)`` of the frame put it at different places.

    Farther apart than ``separation_m`` metres, or headings more than
    ``separation_deg`` degrees apart (a corridor that looks the same turned
    around is another place).
    """
    a = np.asarray(pose_a, np.float64)
    b = np.asarray(pose_b, np.float64)
    if math.hypot(a[0] - b[0], a[1] - b[1]) > separation_m:
        return True
    return abs(math.degrees(float(wrap_angle(a[2] - b[2])))) > separation_deg


def relative_pose_covariance(result) -> np.ndarray | None:
    """First-order covariance (3, 3) of a match's ``relative_pose`` (m^2, rad^2), or None.

    Parameters
    ----------
    result : kfcore.MatchResult
        A match with a rigid fit (``fit``, ``ceiling``, ``points_a``).

    Notes
    -----
    The fit ``q_B = R(alpha) q_A + tau`` is least squares over the ``n``
    ceiling points ``q_A`` (metres); with isotropic noise ``sigma`` on
    ``q_B`` the covariance of ``(tau_x, tau_y, alpha)`` is
    ``sigma^2 (J^T J)^-1`` with ``J`` the stacked ``[I, dR/dalpha q_A]``.
    It is carried to ``relative_pose = f(alpha, tau)`` by the numerical
    Jacobian of ``f``.
    """
    fit, ceiling = getattr(result, "fit", None), getattr(result, "ceiling", None)
    if fit is None or ceiling is None or result.relative_pose is None:
        return None
    cam = result.working_camera
    kept = np.asarray(ceiling.kept, bool)
    points = np.asarray(result.points_a, np.float64)[kept]
    if len(points) < 3:
        return None
    qa = cam.pixels_to_metres(points)
    sx, sy = cam.pixels_per_metre
    sigma = max(float(fit.residual_px), MIN_POINT_SIGMA_PX) * 2.0 / (sx + sy)
    c, s = math.cos(fit.alpha), math.sin(fit.alpha)
    d_alpha = np.column_stack([-s * qa[:, 0] - c * qa[:, 1], c * qa[:, 0] - s * qa[:, 1]])
    jac = np.zeros((2 * len(qa), 3))
    jac[0::2, 0] = 1.0
    jac[1::2, 1] = 1.0
    jac[0::2, 2] = d_alpha[:, 0]
    jac[1::2, 2] = d_alpha[:, 1]
    normal = jac.T @ jac
    if np.linalg.cond(normal) > 1e12:
        return None
    cov_motion = sigma ** 2 * np.linalg.inv(normal)          # (tau_x, tau_y, alpha)

    def f(m):
        return relative_pose_from_motion(m[2], m[:2])

    m0 = np.array([fit.tau_m[0], fit.tau_m[1], fit.alpha], np.float64)
    eps = 1e-6
    jf = np.column_stack([(f(m0 + eps * e) - f(m0 - eps * e)) / (2 * eps) for e in np.eye(3)])
    cov = jf @ cov_motion @ jf.T
    return 0.5 * (cov + cov.T)


def global_covariance(cov_relative, keyframe_pose) -> np.ndarray | None:
    """The covariance of a relative pose, in the map frame of a keyframe at ``keyframe_pose``."""
    if cov_relative is None:
        return None
    h = float(np.asarray(keyframe_pose, np.float64)[2])
    rot = np.eye(3)
    rot[:2, :2] = [[math.cos(h), -math.sin(h)], [math.sin(h), math.cos(h)]]
    return rot @ np.asarray(cov_relative, np.float64) @ rot.T
