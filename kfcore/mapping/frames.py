"""Frames as keyframe extraction and localization read them.

:func:`iter_indexed_frames` turns any frame source into ``(index, image)``
pairs, :func:`as_gray_uint8` makes each image the uint8 gray image a map
stores, :func:`single_threaded_opencv` runs OpenCV on one thread so that
serial, parallel and other-machine runs give identical results, and
:func:`check_frames_rectified` refuses the raw frames of a camera with lens
distortion or a tilted mount (they must be rectified first, as every ``kf``
command does).
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator

import cv2
import numpy as np

from kfcore.io.frame_source import FrameSource
from kfcore.io.rectified_frames import RectifiedFrames
from kfcore.matching.images import to_gray_float

__all__ = ["as_gray_uint8", "iter_indexed_frames", "single_threaded_opencv",
           "check_frames_rectified"]


def as_gray_uint8(image, *, name: str = "frame") -> np.ndarray:
    """A frame as the uint8 gray image the map stores (features are computed on it).

    Raises ``ValueError`` (from :func:`kfcore.matching.images.to_gray_float`) naming the
    problem for anything that is not an image.
    """
    img = np.asarray(image)
    if img.ndim == 2 and img.dtype == np.uint8:
        return np.ascontiguousarray(img)
    gray = to_gray_float(img, name=name)
    return np.clip(np.rint(gray), 0, 255).astype(np.uint8)


def iter_indexed_frames(source) -> Iterator[tuple[int, np.ndarray]]:
    """``(index, image)`` pairs from a frame source, a simulator run or an iterable.

    Accepts a :class:`kfcore.io.frame_source.FrameSource` (yields ``(index,
    image)``), a :class:`kfcore.sim` run (``.frames()`` yielding objects with
    ``index`` and ``image``), or any iterable of images, of ``(index, image)``
    pairs or of such objects.
    """
    it = source.frames() if hasattr(source, "frames") and callable(source.frames) else source
    for pos, item in enumerate(it):
        if isinstance(item, tuple) and len(item) == 2:
            yield int(item[0]), item[1]
        elif hasattr(item, "image"):
            yield int(getattr(item, "index", pos)), item.image
        else:
            yield pos, item


@contextmanager
def single_threaded_opencv():
    """Run OpenCV single-threaded inside the block (restored afterwards).

    Some OpenCV routines split their work over threads and round the last bit
    differently with another number of threads; extraction and localization
    run OpenCV on one thread in every process, so that a serial run, a
    parallel run and a run on another machine give identical results.
    """
    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


def check_frames_rectified(source, camera, *, what: str) -> None:
    """Raise a one-line ValueError when ``camera`` has optics but ``source`` reads raw frames.

    A camera with lens distortion or a tilt (:attr:`kfcore.camera.Camera.is_level`
    False) describes recorded frames that the method cannot use as they are:
    a video or image folder (a :class:`kfcore.io.frame_source.FrameSource`)
    must come through :func:`kfcore.io.rectified_frames` for that camera
    (``kf`` does it for every command). Frames of a level camera, rectified
    frames of this camera (or a selection of them) pass, and so do frames in
    memory or from a generator: only their maker knows whether they were
    rectified.

    Parameters
    ----------
    source
        The frames given (a frame source, a selection, a list...).
    camera : Camera or None
    what : str
        Who asks, for the message (``"build_map"``).
    """
    if camera is None or camera.is_level:
        return
    inner = source
    while not isinstance(inner, RectifiedFrames) and hasattr(inner, "indices") \
            and hasattr(inner, "source"):
        inner = inner.source                                # a selection of frames
    optics = ", ".join(f"{k} {v:g}" for k, v in camera.optics().items() if v)
    if isinstance(inner, RectifiedFrames):
        if inner.rectifier.camera == camera:
            return
        raise ValueError(f"{what}: the frames are rectified for another camera than the one given "
                         f"({optics}); rectify the recorded frames for this camera")
    if not isinstance(inner, FrameSource):
        return              # frames in memory or a generator: the caller says they are rectified
    raise ValueError(f"{what}: the camera has {optics} but the frames are not rectified: pass "
                     "kfcore.io.rectified_frames(kfcore.io.open_frames(...), camera), or "
                     "camera.level() for frames you rectified yourself")
