"""Frames in, gray float32 working images out, with clear errors for bad input.

Accepted frames
---------------
- gray ``(H, W)``, ``(H, W, 1)``, colour ``(H, W, 3)`` (RGB, numpy / scikit-image
  order) or ``(H, W, 4)`` (RGBA, alpha ignored); colour is converted with the
  BT.601 luma weights;
- ``uint8`` (0-255), ``uint16`` (0-65535, rescaled to 0-255), other integer
  types holding values in 0-255, or floating point: a float frame whose values
  all lie in ``[0, 1]`` is read as ``[0, 1]`` intensities (scikit-image
  convention) and rescaled, otherwise as 0-255 gray levels.

Anything else (wrong number of dimensions or channels, empty, boolean or
complex dtype, NaN / inf, negative or out-of-range values, smaller than 16 x 16,
two frames of different sizes, a frame that does not match the camera) is a
``ValueError`` naming the problem.

Working images are ``float32`` gray levels in 0-255. Frames wider than
``MatchParams.working_width`` are downsampled with area interpolation
(:func:`working_image`), and :meth:`Camera.scaled` gives the matching camera.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from kfcore.camera import Camera

__all__ = ["to_gray_float", "working_size", "working_image", "check_same_size",
           "check_frame_matches_camera", "read_frame", "MIN_SIDE"]

#: smallest accepted frame side, pixels
MIN_SIDE = 16

_LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)


def to_gray_float(frame, *, name: str = "frame") -> np.ndarray:
    """Validate a frame and convert it to a gray ``float32`` image in 0-255.

    Parameters
    ----------
    frame : array_like
        Gray or colour image (see the module docstring).
    name : str
        What to call the frame in error messages (``"frame A"``...).

    Returns
    -------
    numpy.ndarray
        ``(H, W)`` float32, C-contiguous. A float32 gray input in 0-255 is
        returned without a copy.

    Raises
    ------
    ValueError
        Naming the problem: ndim, channels, empty, dtype, NaN / inf, range, size.
    """
    if frame is None:
        raise ValueError(f"{name} is None, expected an image array")
    arr = np.asarray(frame)
    if arr.dtype == object:
        raise ValueError(f"{name} is not a numeric image array (dtype object)")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[..., 0]
    if arr.ndim not in (2, 3):
        raise ValueError(f"{name} must be 2-D (gray) or 3-D (colour), got {arr.ndim} "
                         f"dimension(s) with shape {arr.shape}")
    if arr.ndim == 3 and arr.shape[2] not in (3, 4):
        raise ValueError(f"{name} has {arr.shape[2]} channels, expected 1, 3 or 4 "
                         f"(shape {arr.shape})")
    if arr.size == 0:
        raise ValueError(f"{name} is empty (shape {arr.shape})")
    if arr.shape[0] < MIN_SIDE or arr.shape[1] < MIN_SIDE:
        raise ValueError(f"{name} is {arr.shape[1]} x {arr.shape[0]} pixels, smaller than the "
                         f"minimum {MIN_SIDE} x {MIN_SIDE}")
    kind = arr.dtype.kind
    if kind == "b":
        raise ValueError(f"{name} has boolean dtype; expected uint8, uint16 or float gray levels")
    if kind == "c":
        raise ValueError(f"{name} has complex dtype {arr.dtype}; expected a real image")
    if kind not in "uif":
        raise ValueError(f"{name} has unsupported dtype {arr.dtype}")

    if arr.dtype == np.uint8:
        gray = arr.astype(np.float32)
    elif arr.dtype == np.uint16:
        gray = arr.astype(np.float32) * np.float32(255.0 / 65535.0)
    elif kind in "ui":
        lo, hi = int(arr.min()), int(arr.max())
        if lo < 0 or hi > 255:
            raise ValueError(f"{name} has integer dtype {arr.dtype} with values in [{lo}, {hi}]; "
                             "expected gray levels in 0-255 (or use uint8 / uint16)")
        gray = arr.astype(np.float32)
    else:
        finite = np.isfinite(arr)
        if not finite.all():
            n_nan = int(np.isnan(arr).sum())
            n_inf = int(arr.size - finite.sum() - n_nan)
            raise ValueError(f"{name} contains {n_nan} NaN and {n_inf} infinite value(s)")
        lo, hi = float(arr.min()), float(arr.max())
        if lo < 0.0:
            raise ValueError(f"{name} has negative values (min {lo:g}); expected intensities "
                             "in [0, 1] or gray levels in [0, 255]")
        if hi <= 1.0:
            gray = arr.astype(np.float32) * np.float32(255.0)
        elif hi <= 255.0 + 1e-3:
            gray = arr.astype(np.float32, copy=False)
        else:
            raise ValueError(f"{name} has float values up to {hi:g}; expected intensities in "
                             "[0, 1] or gray levels in [0, 255]")
    if gray.ndim == 3:
        gray = gray[..., 0] * _LUMA[0] + gray[..., 1] * _LUMA[1] + gray[..., 2] * _LUMA[2]
    return np.ascontiguousarray(gray, dtype=np.float32)


def check_same_size(image_a: np.ndarray, image_b: np.ndarray) -> None:
    """Raise a ValueError naming both sizes when two frames differ in size."""
    if image_a.shape[:2] != image_b.shape[:2]:
        raise ValueError(f"frame A is {image_a.shape[1]} x {image_a.shape[0]} pixels but frame B "
                         f"is {image_b.shape[1]} x {image_b.shape[0]}; both must have the same size")


def check_frame_matches_camera(image: np.ndarray, camera: Camera, *, name: str = "frame") -> None:
    """Raise a ValueError when a frame's size is not the camera's ``width x height``."""
    if not isinstance(camera, Camera):
        raise ValueError(f"camera must be a kfcore.Camera, got {type(camera).__name__}")
    h, w = image.shape[:2]
    camera.check_frame_size(w, h, name=name)


def working_size(width: int, height: int, working_width: int | None) -> tuple[int, int]:
    """``(width, height)`` of the working image: downsampled to ``working_width`` if wider."""
    if working_width is None or width <= working_width:
        return int(width), int(height)
    return int(working_width), max(1, int(round(height * working_width / width)))


def working_image(gray: np.ndarray, working_width: int | None) -> np.ndarray:
    """Downsample a gray float32 image to the working width (area interpolation) if wider."""
    h, w = gray.shape
    ww, wh = working_size(w, h, working_width)
    if (ww, wh) == (w, h):
        return gray
    return cv2.resize(gray, (ww, wh), interpolation=cv2.INTER_AREA)


def read_frame(path) -> np.ndarray:
    """Read an image file as a gray uint8 (or uint16) array.

    Raises
    ------
    FileNotFoundError
        When the file does not exist.
    ValueError
        When it exists but is not an image OpenCV can read.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"image not found: {path}")
    if path.is_dir():
        raise ValueError(f"{path} is a folder, expected an image file")
    data = np.fromfile(str(path), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_ANYDEPTH | cv2.IMREAD_GRAYSCALE) if data.size else None
    if img is None:
        raise ValueError(f"cannot read {path} as an image (not an image file, or corrupted)")
    return img
