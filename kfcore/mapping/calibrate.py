"""Self-calibration of the camera's tilt from a study video (seed 001, eq. 2-3, turned around).

With the mount's roll and pitch known, :class:`kfcore.matching.rectify.Rectifier`
warps every frame into the view of a level camera, in which the motion between
two frames is a 2-D rigid motion of the ceiling (eq. 5). Turned around, that
is a criterion for the tilt: under the right rectification, consecutive
motions *become rigid*; under a wrong one the homography left in the images
bends them (a wrong tilt changes the scale across the image by about
``tan(error)`` per normalized unit of radius).

:func:`calibrate_tilt` reads the recorded (not rectified) frames, keeps pairs
of frames that moved the image by at least ``min_motion_px`` (features and
matches of :mod:`kfcore.matching.features`), undoes the lens distortion of the
keypoints (the camera file's), removes wrong matches by a RANSAC homography (the
motion of the ceiling plane between two pinhole views, whatever the tilt: a
similarity would drop exactly the far matches that a tilt bends most, and bias
the estimate towards no tilt), and finds the tilt vector ``w`` (the rotation vector of
:func:`kfcore.camera.tilt_matrix`; ``|w|`` the tilt, its direction the azimuth)
and optionally a focal scale minimising the residual of the best 2-D rigid fit
of every pair (Kabsch in closed form inside the residual, a robust loss,
:func:`scipy.optimize.least_squares`). Too little motion is a one-line error.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

import cv2
import numpy as np
from scipy.optimize import least_squares

from kfcore.camera import MAX_TILT_DEG, Camera, tilt_matrix
from kfcore.mapping.frames import as_gray_uint8, iter_indexed_frames, single_threaded_opencv
from kfcore.matching.features import compute_features, match_features
from kfcore.matching.params import MatchParams
from kfcore.parameters import Parameters, flag, number

__all__ = ["CalibrationParams", "TiltCalibration", "CalibrationPair", "calibrate_tilt",
           "rigidity_residuals"]


@dataclass(frozen=True)
class CalibrationParams(Parameters):
    """Parameters of the tilt self-calibration (:func:`calibrate_tilt`).

    Parameters
    ----------
    min_motion_px : float
        A pair is kept when the median displacement of its matches is at least this
        (pixels): the bending a tilt error causes grows with the motion.
    min_matches : int
        Fewest RANSAC-consistent matches of a kept pair.
    min_pairs : int
        Fewest kept pairs; fewer is "too little motion".
    max_pairs : int
        At most this many pairs are used (evenly spread over the video).
    frame_step : int
        Every ``frame_step``-th frame is read.
    ransac_px : float
        Inlier tolerance of the RANSAC similarity that removes wrong matches (pixels).
    robust_px : float
        Scale of the robust (soft L1) loss of the rigidity residuals (pixels).
    refine_focal : bool
        Also estimate a common scale of ``fx, fy`` (weakly observable, nearly degenerate
        with the tilt; off by default; a fit that runs to the bound 0.7 .. 1.4 is an error).
    """

    min_motion_px: float = number(40.0, low=1.0, unit="px")
    min_matches: int = number(40, low=8, integer=True)
    min_pairs: int = number(8, low=2, integer=True)
    max_pairs: int = number(80, low=2, integer=True)
    frame_step: int = number(1, low=1, integer=True)
    ransac_px: float = number(2.0, low=0.1, unit="px")
    robust_px: float = number(1.0, low=0.01, unit="px")
    refine_focal: bool = flag(False)


@dataclass
class CalibrationPair:
    """One pair of frames used: indices, the matched recorded pixels, their ideal normalized
    coordinates (distortion undone), the median motion (pixels)."""

    index_a: int
    index_b: int
    pixels_a: np.ndarray
    pixels_b: np.ndarray
    normalized_a: np.ndarray
    normalized_b: np.ndarray
    motion_px: float


@dataclass
class TiltCalibration:
    """What :func:`calibrate_tilt` found, with its intermediates.

    Attributes
    ----------
    camera : Camera
        The camera given, with the estimated ``tilt_deg, tilt_azimuth_deg`` (and
        ``fx, fy`` scaled by :attr:`focal_scale` when refined).
    tilt_deg, tilt_azimuth_deg : float
    focal_scale : float
        1 unless ``refine_focal``.
    rms_level_px, rms_px : float
        Root mean square rigidity residual of the inlier matches with no tilt
        (the camera as given, tilt removed) and with the estimate.
    pairs : list of CalibrationPair
    frames_read : int
    params : CalibrationParams
    """

    camera: Camera
    tilt_deg: float
    tilt_azimuth_deg: float
    focal_scale: float
    rms_level_px: float
    rms_px: float
    pairs: list = field(default_factory=list)
    frames_read: int = 0
    params: CalibrationParams = field(default_factory=CalibrationParams)

    def summary(self) -> str:
        """One line for the command line."""
        focal = f", focal x{self.focal_scale:.4f}" if self.params.refine_focal else ""
        return (f"tilt {self.tilt_deg:.2f} deg towards azimuth {self.tilt_azimuth_deg:.1f} deg"
                f"{focal} from {len(self.pairs)} frame pairs ({self.frames_read} frames read); "
                f"rigidity residual {self.rms_level_px:.3f} px level -> {self.rms_px:.3f} px")


def _tilt_of(w) -> tuple[float, float]:
    """``(tilt_deg, azimuth_deg)`` of a tilt rotation vector ``(wx, wy)`` (see :func:`tilt_matrix`)."""
    wx, wy = float(w[0]), float(w[1])
    tilt = math.degrees(math.hypot(wx, wy))
    azimuth = math.degrees(math.atan2(-wx, wy)) if tilt > 0 else 0.0
    return tilt, azimuth


def _level_pixels(norm: np.ndarray, w, focal: float) -> np.ndarray:
    """Ideal normalized coordinates of the tilted camera to level pixels (scale ``focal``)."""
    tilt, azimuth = _tilt_of(w)
    ray = np.column_stack([norm, np.ones(len(norm))]) @ tilt_matrix(tilt, azimuth).T
    return ray[:, :2] / ray[:, 2:] * focal


def _rigid_residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Residual vectors ``(2n,)`` of the best 2-D rigid fit ``b ~ R a + t`` (Kabsch, closed form)."""
    ca, cb = a.mean(0), b.mean(0)
    a0, b0 = a - ca, b - cb
    h = a0.T @ b0
    angle = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    return (b0 - a0 @ rot.T).ravel()


def rigidity_residuals(pairs_norm, w, focal: float, scale: float = 1.0) -> np.ndarray:
    """Rigidity residuals (pixels) of every pair under tilt vector ``w`` and focal scale ``scale``.

    ``pairs_norm`` holds ``(a, b)`` ideal normalized coordinates (distortion undone) of
    the matches; a focal scale ``s`` divides them by ``s`` (a longer focal length);
    residuals are in pixels of focal length ``focal``.
    """
    out = []
    for a, b in pairs_norm:
        # pixels of the scaled focal length: the scale alone changes no rigidity
        out.append(_rigid_residual(_level_pixels(a / scale, w, focal * scale),
                                   _level_pixels(b / scale, w, focal * scale)))
    return np.concatenate(out) if out else np.zeros(0)


def _select_pairs(source, camera: Camera, params: CalibrationParams, match_params: MatchParams):
    """The pairs of frames that moved enough, their RANSAC inliers; and the number of frames read."""
    pairs, ref, n_read = [], None, 0
    focal = float(math.sqrt(camera.fx * camera.fy))
    for pos, (idx, img) in enumerate(iter_indexed_frames(source)):
        if pos % params.frame_step:
            continue
        n_read += 1
        gray = as_gray_uint8(img, name=f"frame {idx}")
        camera.check_frame_size(gray.shape[1], gray.shape[0], name=f"frame {idx}")
        feats = compute_features(gray, match_params, name=f"frame {idx}")
        if ref is None:
            ref = (idx, feats)
            continue
        m = match_features(ref[1], feats, match_params)
        if len(m) < params.min_matches:
            ref = (idx, feats)                      # lost: start again from this frame
            continue
        pa = ref[1].keypoints[m.pairs[:, 0]] / ref[1].scale
        pb = feats.keypoints[m.pairs[:, 1]] / feats.scale
        na, nb = _normalized(pa, camera), _normalized(pb, camera)
        ok = np.all(np.isfinite(na), axis=1) & np.all(np.isfinite(nb), axis=1)
        if ok.sum() < params.min_matches:
            ref = (idx, feats)
            continue
        # RANSAC homography on the ideal (undistorted) pixels
        _, inl = cv2.findHomography(na[ok] * focal, nb[ok] * focal, cv2.RANSAC,
                                    params.ransac_px, maxIters=1000, confidence=0.995)
        keep = np.zeros(len(pa), bool)
        if inl is not None:
            keep[np.flatnonzero(ok)[inl.ravel().astype(bool)]] = True
        if keep.sum() < params.min_matches:
            ref = (idx, feats)
            continue
        motion = float(np.median(np.hypot(*(nb[keep] - na[keep]).T))) * focal
        if motion >= params.min_motion_px:
            pairs.append(CalibrationPair(ref[0], idx, pa[keep], pb[keep], na[keep], nb[keep],
                                         motion))
            ref = (idx, feats)
    return pairs, n_read


def _normalized(pixels: np.ndarray, camera: Camera) -> np.ndarray:
    """Ideal normalized coordinates (lens distortion undone) of recorded pixels; NaN for none."""
    xy = (pixels - camera.principal_point) / np.array([camera.fx, camera.fy])
    return camera.undistort_normalized(xy) if camera.has_distortion else xy


def calibrate_tilt(source, camera: Camera, params: CalibrationParams | None = None, *,
                   match_params: MatchParams | None = None, name: str = "the video") -> TiltCalibration:
    """Estimate the camera's tilt (and optionally its focal scale) from recorded frames.

    Parameters
    ----------
    source
        The recorded frames, not rectified (a frame source, a simulator run or
        an iterable, see :func:`kfcore.mapping.frames.iter_indexed_frames`).
    camera : Camera
        Their camera: intrinsics and lens distortion are used; its tilt is ignored
        (estimated here).
    params : CalibrationParams, optional
    match_params : MatchParams, optional
        Features and matcher (default ``MatchParams()``).
    name : str
        What to call the frames in error messages.

    Returns
    -------
    TiltCalibration

    Raises
    ------
    ValueError
        Too little motion (fewer than ``min_pairs`` frame pairs that moved the image
        by ``min_motion_px``), frames of another size than the camera.
    """
    params = params or CalibrationParams()
    match_params = match_params or MatchParams()
    with single_threaded_opencv():
        pairs, n_read = _select_pairs(source, camera, params, match_params)
    if len(pairs) < params.min_pairs:
        raise ValueError(f"too little motion to calibrate the tilt: {name} has {len(pairs)} frame "
                         f"pairs whose image moves by at least {params.min_motion_px:g} px with "
                         f"{params.min_matches} matches ({n_read} frames read), {params.min_pairs} "
                         "are needed: record the robot driving and turning under a textured ceiling")
    if len(pairs) > params.max_pairs:
        pick = np.unique(np.linspace(0, len(pairs) - 1, params.max_pairs).round().astype(int))
        pairs = [pairs[i] for i in pick]
    pairs_norm = [(p.normalized_a, p.normalized_b) for p in pairs]
    focal = float(math.sqrt(camera.fx * camera.fy))
    bound = math.radians(MAX_TILT_DEG)

    def residuals(x):
        return rigidity_residuals(pairs_norm, x[:2], focal, math.exp(x[2]) if len(x) > 2 else 1.0)

    x0 = np.zeros(3 if params.refine_focal else 2)
    lo = np.full(len(x0), -bound)
    hi = np.full(len(x0), bound)
    if params.refine_focal:
        lo[2], hi[2] = math.log(0.7), math.log(1.4)
    fit = least_squares(residuals, x0, bounds=(lo, hi), loss="soft_l1", f_scale=params.robust_px,
                        x_scale=np.full(len(x0), 0.01), diff_step=1e-4)
    tilt, azimuth = _tilt_of(fit.x[:2])
    if tilt > MAX_TILT_DEG:
        raise ValueError(f"the tilt estimated from {name} is {tilt:.1f} deg, more than the "
                         f"{MAX_TILT_DEG:g} deg modelled: the frames are not of this camera")
    scale = math.exp(fit.x[2]) if params.refine_focal else 1.0
    if params.refine_focal and min(abs(fit.x[2] - lo[2]), abs(fit.x[2] - hi[2])) < 1e-3:
        raise ValueError(f"the focal length is not observable from {name}: its fit ran to the "
                         f"bound (x{scale:.2f}); calibrate the tilt alone (no --refine-focal)")
    out = replace(camera, tilt_deg=round(tilt, 4), tilt_azimuth_deg=round(azimuth, 3),
                  fx=camera.fx * scale, fy=camera.fy * scale)
    rms0 = float(np.sqrt(np.mean(rigidity_residuals(pairs_norm, np.zeros(2), focal) ** 2)))
    rms1 = float(np.sqrt(np.mean(residuals(fit.x) ** 2)))
    return TiltCalibration(camera=out, tilt_deg=tilt, tilt_azimuth_deg=azimuth, focal_scale=scale,
                           rms_level_px=rms0, rms_px=rms1, pairs=pairs, frames_read=n_read,
                           params=params)
