"""Random access to the frames the workbench shows, with a small cache.

The workbench jumps around a video (sliders for frames A and B, a 50-frame
window of the stepper), so it needs ``read(i)`` rather than a stream, and
keeps the last few frames decoded. Three kinds of source:

* a folder of images, a video file or a simulator output folder, through
  :func:`kfcore.io.open_input` (which also finds the camera -- ``camera.yaml``
  or the simulator's ``scene.yaml`` beside the frames -- and the simulator's
  ``frames.csv``, the ground truth the workbench shows);
* a simulator run (:func:`kfcore.sim.simulate`), rendered on demand;
* the keyframe images of a map, when its source video is not reachable.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
import threading
from typing import Callable

import cv2
import numpy as np

from kfcore.io import open_input

__all__ = ["FrameStore", "SourceInfo", "open_source"]


def _to_gray_uint8(image) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 3:
        if img.shape[2] == 4:
            img = img[..., :3]
        if img.dtype != np.uint8:
            img = np.clip(img, 0, 255).astype(np.uint8)
        img = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY)
    if img.ndim != 2:
        raise ValueError(f"a frame must be a 2-D gray or 3-D colour image, got shape {img.shape}")
    if img.dtype != np.uint8:
        if np.issubdtype(img.dtype, np.floating) and img.size and float(np.nanmax(img)) <= 1.0:
            img = img * 255.0
        img = np.clip(np.nan_to_num(img), 0, 255).astype(np.uint8)
    return img


class FrameStore:
    """``len()`` and cached ``read(i)`` (gray uint8) over a frame reader.

    Parameters
    ----------
    reader : callable
        ``reader(i) -> image`` for ``0 <= i < n_frames``.
    n_frames : int
        Number of frames.
    label : str
        What the frames are (shown in the page).
    cache_size : int
        How many decoded frames to keep.
    """

    def __init__(self, reader: Callable[[int], np.ndarray], n_frames: int, *, label: str = "",
                 cache_size: int = 160):
        if n_frames <= 0:
            raise ValueError(f"{label or 'the source'} has no frames")
        self._reader = reader
        self._n = int(n_frames)
        self.label = label
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self._cache_size = int(cache_size)
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return self._n

    def read(self, index: int) -> np.ndarray:
        """Frame ``index`` as a gray uint8 image (read-only)."""
        i = int(index)
        if not 0 <= i < self._n:
            raise IndexError(f"frame {i} is outside 0..{self._n - 1}")
        with self._lock:
            img = self._cache.get(i)
            if img is not None:
                self._cache.move_to_end(i)
                return img
        img = _to_gray_uint8(self._reader(i))
        img.setflags(write=False)
        with self._lock:
            self._cache[i] = img
            while len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        return img

    __getitem__ = read

    @classmethod
    def from_images(cls, images: np.ndarray, *, label: str = "") -> "FrameStore":
        """Frames held in memory (e.g. a map's keyframe images)."""
        arr = np.asarray(images)
        return cls(lambda i: arr[i], len(arr), label=label, cache_size=4)


@dataclass
class SourceInfo:
    """A frame source and what came with it."""

    frames: FrameStore
    camera: object | None          # kfcore.camera.Camera when known
    groundtruth: object | None     # pandas.DataFrame (index, timestamp, x, y, heading, region, kidnapped)
    path: Path | None
    label: str
    scene: object | None = None    # kfcore.sim Scene when known
    frames_path: Path | None = None  # the folder of images or the video file itself


def open_source(path, *, camera=None) -> SourceInfo:
    """Open a frame folder, a video, or a simulator output folder.

    Parameters
    ----------
    path : str or Path
        ``DIR`` written by ``kf simulate`` (``DIR/frames``, ``DIR/scene.yaml``,
        ``DIR/frames.csv``), a folder of images, or a video file (see
        :func:`kfcore.io.open_input`).
    camera : kfcore.camera.Camera, optional
        Overrides the camera found beside the frames.

    Raises
    ------
    FileNotFoundError
        The path does not exist.
    ValueError
        Not frames kfcore can read, a bad camera file, a camera of another
        size than the frames (the message says why).
    """
    found = open_input(path, camera=camera)
    store = FrameStore(found.frames.read, len(found.frames), label=str(found.frames_path))
    return SourceInfo(frames=store, camera=found.camera, groundtruth=found.frames_table,
                      path=found.path, label=str(found.path), frames_path=found.frames_path)


def source_from_run(run, *, label: str = "") -> SourceInfo:
    """A :func:`kfcore.sim.simulate` run rendered on demand."""
    store = FrameStore(run.render, len(run), label=label)
    return SourceInfo(frames=store, camera=run.camera, groundtruth=run.groundtruth, path=None,
                      label=label, scene=getattr(run, "scene", None))
