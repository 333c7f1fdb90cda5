"""Known-answer frame pairs: views of a flat textured ceiling at known poses.

A *ceiling canvas* is a texture laid on the ceiling plane at a known scale.
:func:`render_ceiling_view` renders what the upward-looking camera sees of it
from a robot pose, using the conventions of :mod:`kfcore.camera`, so the true
image motion between two views is known exactly. Textures are scikit-image's
bundled photographs (no download).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np
import skimage.data

from kfcore.camera import Camera, compose, motion_from_relative_pose, relative

__all__ = ["CeilingCanvas", "texture", "render_ceiling_view", "make_pair", "SyntheticPair",
           "TEXTURES"]

TEXTURES = ("brick", "gravel", "camera", "grass", "coffee", "rocket", "astronaut", "moon",
            "text", "coins", "page", "chelsea")


def texture(name: str, *, size: int | None = None) -> np.ndarray:
    """A gray uint8 texture from scikit-image's data (``brick``, ``gravel``, ...).

    Parameters
    ----------
    name : str
        Name of a function of :mod:`skimage.data` returning an image.
    size : int, optional
        Resize (keeping aspect) so the shorter side is ``size`` pixels.
    """
    getter = getattr(skimage.data, name, None)
    if getter is None or not callable(getter):
        raise ValueError(f"unknown texture {name!r}; known: {', '.join(TEXTURES)}")
    img = np.asarray(getter())
    if img.ndim == 3:
        img = cv2.cvtColor(img[..., :3].astype(np.uint8), cv2.COLOR_RGB2GRAY)
    img = img.astype(np.uint8)
    if size is not None:
        scale = size / min(img.shape)
        img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA
                         if scale < 1 else cv2.INTER_CUBIC)
    return img


@dataclass(frozen=True)
class CeilingCanvas:
    """A texture on the ceiling plane.

    ``image[row, col]`` lies at world ``X = (col - origin_col) / pixels_per_metre``,
    ``Y = (row - origin_row) / pixels_per_metre``.
    """

    image: np.ndarray
    pixels_per_metre: float
    origin_col: float = 0.0
    origin_row: float = 0.0

    @classmethod
    def tiled(cls, name: str, *, metres: float = 12.0, pixels_per_metre: float = 120.0,
              tile_metres: float = 4.0) -> "CeilingCanvas":
        """A canvas ``metres`` wide, centred on the world origin, tiled with one texture."""
        n = int(round(metres * pixels_per_metre))
        tile = texture(name, size=int(round(tile_metres * pixels_per_metre)))
        reps = (n // tile.shape[0] + 1, n // tile.shape[1] + 1)
        # Mirror alternate tiles so the seams are continuous.
        row = np.concatenate([tile if i % 2 == 0 else tile[:, ::-1] for i in range(reps[1])], 1)
        block = np.concatenate([row if i % 2 == 0 else row[::-1] for i in range(reps[0])], 0)
        img = np.ascontiguousarray(block[:n, :n])
        return cls(img, pixels_per_metre, origin_col=n / 2.0, origin_row=n / 2.0)


def render_ceiling_view(canvas: CeilingCanvas, camera: Camera, pose) -> np.ndarray:
    """What the camera at ``pose = (x, y, heading)`` sees of the canvas (uint8, gray).

    Pixel ``(u, v)`` sees body metres ``(u - cx, v - cy) / s`` (see
    :mod:`kfcore.camera`), rotated by the heading and shifted by the position.
    """
    x, y, h = (float(v) for v in pose)
    sx, sy = camera.pixels_per_metre
    c, s = math.cos(h), math.sin(h)
    k = canvas.pixels_per_metre
    # world = pos + R(h) @ ((u - cx) / sx, (v - cy) / sy); canvas = k * world + origin
    a = np.array([[k * c / sx, -k * s / sy], [k * s / sx, k * c / sy]])
    t = np.array([k * x + canvas.origin_col, k * y + canvas.origin_row]) - a @ camera.principal_point
    m = np.hstack([a, t[:, None]])
    return cv2.warpAffine(canvas.image, m, (camera.width, camera.height),
                          flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REFLECT)


@dataclass(frozen=True)
class SyntheticPair:
    """Two views with their true poses and the true image motion between them."""

    frame_a: np.ndarray
    frame_b: np.ndarray
    pose_a: np.ndarray
    pose_b: np.ndarray
    camera: Camera
    #: pose of B in A's body frame (dx, dy, dheading)
    relative_pose: np.ndarray
    #: metric motion q_B = R(alpha) q_A + tau_m
    alpha: float
    tau_m: np.ndarray
    #: 2x3 pixel affine A -> B
    motion_px: np.ndarray


def make_pair(texture_name: str = "brick", *, angle_deg: float = 10.0, shift_px=(20.0, -10.0),
              camera: Camera | None = None, canvas: CeilingCanvas | None = None,
              pose_a=(0.0, 0.0, 0.0)) -> SyntheticPair:
    """A pair of ceiling views whose image motion is a rotation plus a shift.

    Parameters
    ----------
    texture_name : str
        scikit-image texture (ignored when ``canvas`` is given).
    angle_deg : float
        Heading change ``h_b - h_a`` in degrees.
    shift_px : (float, float)
        Translation of the robot, in pixels of A's image (``(du, dv)`` of the
        ceiling seen by A), i.e. B's position is A's plus that shift in body metres.
    """
    camera = camera or Camera.from_fov(320, 240, fov_deg=100.0, ceiling_height=2.5)
    canvas = canvas or CeilingCanvas.tiled(texture_name)
    sx, sy = camera.pixels_per_metre
    pose_a = np.asarray(pose_a, dtype=float)
    delta = np.array([shift_px[0] / sx, shift_px[1] / sy, math.radians(angle_deg)])
    pose_b = compose(pose_a, delta)
    rel = relative(pose_a, pose_b)
    alpha, tau = motion_from_relative_pose(rel)
    return SyntheticPair(
        frame_a=render_ceiling_view(canvas, camera, pose_a),
        frame_b=render_ceiling_view(canvas, camera, pose_b),
        pose_a=pose_a, pose_b=pose_b, camera=camera, relative_pose=rel, alpha=alpha,
        tau_m=tau, motion_px=camera.motion_matrix_pixels(alpha, tau),
    )
