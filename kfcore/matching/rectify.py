"""Frames of a real camera made those of the ideal level one: undistortion and tilt, one remap.

A camera with lens distortion (``k1 .. k3, p1, p2``, OpenCV's model) or a
tilted mount (``tilt_deg`` towards ``tilt_azimuth_deg``, see
:class:`kfcore.camera.Camera`) gives frames that are not the paper's eq. (4)
view of the ceiling. :class:`Rectifier` warps each frame into the view of the
level, distortion-free camera at the same place, :meth:`Camera.level
<kfcore.camera.Camera.level>` (the same ``K``), so everything downstream sees
the camera the method assumes.

Tilt (seed 001, Hajjdiab & Laganiere, eq. 2-3): with the camera's roll and
pitch known, the rotation ``R`` of the camera's axes in the body frame
(``ray_body = R ray_camera``) makes the level view by the homography ::

    x_tilted ~ K R^T K^-1 x_level

(rotating a camera about its centre moves its image by ``K R K^-1``). The
distortion is undone on the tilted camera's rays, so the whole map from a
level pixel to the recorded pixel is ``distort(R^T K^-1 x_level)`` through
``K``: exactly what :func:`cv2.initUndistortRectifyMap` computes when given
``R`` as its rectification, once per camera; each frame is then one
:func:`cv2.remap`.

Level pixels whose ray the camera did not record (the far side of a tilted
view) take the nearest recorded pixel (``BORDER_REPLICATE``), not black: a
black wedge would put corners at fixed image places, features that do not move
with the ceiling. :attr:`Rectifier.valid_share` says how much of the level
image was recorded.

The remap interpolates bicubically (:data:`INTERPOLATION`), on the exact
floating-point maps. Bilinear sampling smooths each pixel by an amount that
depends on its sub-pixel offset, which varies across a tilted and distorted
frame: the rigid fits then drift. paper-site-tilted (seed 0) came out 3.5x
as far off as level paper-site with bilinear sampling on 1/32-pixel
fixed-point maps, 1.8x on float maps, and 1.1x bicubic (keyframe RMSE 0.028,
0.014, 0.0081 m against 0.0080 m level). Bicubic costs about 0.4 ms more per
320x240 frame (``bench/bench_rectify.py``).
"""

from __future__ import annotations

import cv2
import numpy as np

from kfcore.camera import Camera

__all__ = ["Rectifier", "rectifier_for", "level_homography", "INTERPOLATION"]

#: How a rectified pixel samples the recorded frame (see the module docstring).
INTERPOLATION = cv2.INTER_CUBIC


def level_homography(camera: Camera) -> np.ndarray:
    """``H = K R^T K^-1``: level pixels to the (ideal, undistorted) pixels of the tilted camera."""
    K = camera.intrinsic_matrix
    return K @ camera.tilt_rotation().T @ np.linalg.inv(K)


class Rectifier:
    """The undistortion and tilt rectification of one camera, maps built once.

    Parameters
    ----------
    camera : kfcore.camera.Camera
        The recorded frames' camera, with its distortion and tilt (a level
        camera gives the identity: :meth:`apply` returns the frame itself).

    Attributes
    ----------
    camera : Camera
        The camera given.
    output_camera : Camera
        The camera of the rectified frames: ``camera.level()``, the same
        ``fx, fy, cx, cy, width, height, ceiling_height``, no distortion, no tilt.
    homography : numpy.ndarray, shape (3, 3)
        :func:`level_homography` of the camera.
    map_x, map_y : numpy.ndarray, shape (height, width), float32
        The recorded pixel each level pixel samples (``None`` for a level camera).
    valid_share : float
        Share of the level image's pixels whose ray the camera recorded (1 for no tilt or
        barrel distortion; the rest replicate the nearest recorded pixel).
    """

    def __init__(self, camera: Camera):
        if not isinstance(camera, Camera):
            raise ValueError(f"Rectifier needs a kfcore.Camera, got {type(camera).__name__}")
        self.camera = camera
        self.output_camera = camera.level()
        self.homography = level_homography(camera)
        self.map_x = self.map_y = None
        self.valid_share = 1.0
        if camera.is_level:
            return
        K = camera.intrinsic_matrix
        size = (camera.width, camera.height)
        dist = camera.distortion_coefficients
        R = camera.tilt_rotation()
        self.map_x, self.map_y = cv2.initUndistortRectifyMap(K, dist, R, K, size, cv2.CV_32FC1)
        inside = ((self.map_x >= -0.5) & (self.map_x <= camera.width - 0.5)
                  & (self.map_y >= -0.5) & (self.map_y <= camera.height - 0.5))
        self.valid_share = float(inside.mean())

    @property
    def is_identity(self) -> bool:
        """A level camera: frames pass unchanged."""
        return self.map_x is None

    def apply(self, image: np.ndarray) -> np.ndarray:
        """The level, undistorted view of one recorded frame (same size, same dtype and channels).

        Raises
        ------
        ValueError
            The frame is not the camera's size.
        """
        img = np.asarray(image)
        if img.ndim < 2:
            raise ValueError(f"a frame must be an image (2-D or 3-D array), got shape {img.shape}")
        self.camera.check_frame_size(img.shape[1], img.shape[0], name="the frame to rectify")
        if self.map_x is None:
            return img
        return cv2.remap(img, self.map_x, self.map_y, INTERPOLATION,
                         borderMode=cv2.BORDER_REPLICATE)

    __call__ = apply

    def rectify_points(self, pixels) -> np.ndarray:
        """Recorded pixels ``(..., 2)`` to the level camera's pixels (NaN where there is no ray)."""
        cam = self.camera
        uv = np.asarray(pixels, dtype=float)
        xy = (uv - cam.principal_point) / np.array([cam.fx, cam.fy])
        ray = np.concatenate([cam.undistort_normalized(xy), np.ones(uv.shape[:-1] + (1,))], axis=-1)
        body = ray @ cam.tilt_rotation().T
        with np.errstate(divide="ignore", invalid="ignore"):
            level = np.where(body[..., 2:] > 0, body[..., :2] / body[..., 2:], np.nan)
        return level * np.array([cam.fx, cam.fy]) + cam.principal_point

    def unrectify_points(self, pixels) -> np.ndarray:
        """Level pixels ``(..., 2)`` to the recorded pixels that see them (inverse of
        :meth:`rectify_points`; NaN behind the tilted camera)."""
        cam = self.camera
        uv = np.asarray(pixels, dtype=float)
        xy = (uv - cam.principal_point) / np.array([cam.fx, cam.fy])
        ray = np.concatenate([xy, np.ones(uv.shape[:-1] + (1,))], axis=-1) @ cam.tilt_rotation()
        with np.errstate(divide="ignore", invalid="ignore"):
            tilted = np.where(ray[..., 2:] > 0, ray[..., :2] / ray[..., 2:], np.nan)
        return cam.distort_normalized(tilted) * np.array([cam.fx, cam.fy]) + cam.principal_point

    def __repr__(self) -> str:
        c = self.camera
        what = [f"{k} {v:g}" for k, v in c.optics().items() if v]
        return (f"Rectifier({c.width}x{c.height}, {', '.join(what) or 'level'}, "
                f"valid {100 * self.valid_share:.1f} %)")


_CACHE: dict[Camera, Rectifier] = {}


def rectifier_for(camera: Camera) -> Rectifier:
    """The :class:`Rectifier` of a camera, built once per camera per process (cached)."""
    found = _CACHE.get(camera)
    if found is None:
        if len(_CACHE) > 16:
            _CACHE.clear()
        found = _CACHE[camera] = Rectifier(camera)
    return found
