"""Streaming frames from a video file or a folder of images.

:func:`open_frames` gives a :class:`FrameSource` that yields ``(index, image)``
one frame at a time (the video is never held in memory), knows its length
when the container does, hashes its input (:meth:`FrameSource.sha256`) for
the map's provenance and reads single frames at random (:meth:`FrameSource.read`).

Library chatter is kept off the terminal, so that a bad frame is one line
(the error) and a good one is none: OpenCV's own log (``imread`` and
``VideoCapture`` warnings) and FFmpeg's (a damaged video's decoder
messages) are silenced when this module is imported, unless
``OPENCV_LOG_LEVEL`` / ``OPENCV_FFMPEG_LOGLEVEL`` are set in the
environment; what libpng, libjpeg or libtiff print on the process's stderr
while an image is decoded is caught around each decode
(:func:`decode_image_quietly`) and, when the decode fails, becomes the
reason in the error (``x.png: not a readable image (libpng error: IDAT: CRC
error)``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
import hashlib
import os
from pathlib import Path
import re
import sys
import tempfile
import threading
from typing import Iterator

import cv2
import numpy as np

try:  # Pillow reads an image's size from its header; without it the file is decoded
    from PIL import Image
except ImportError:  # pragma: no cover - Pillow comes with matplotlib and scikit-image
    Image = None

__all__ = ["FrameSource", "VideoFrames", "FolderFrames", "open_frames", "IMAGE_SUFFIXES",
           "natural_key", "decode_image_quietly"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
_HASH_BLOCK = 1 << 20
#: Most characters of caught library messages kept in an error.
_REASON_CHARS = 200

# FFmpeg reads its level when OpenCV first opens a video: -8 is AV_LOG_QUIET
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
_cv_logging = getattr(getattr(cv2, "utils", None), "logging", None)
if _cv_logging is not None and "OPENCV_LOG_LEVEL" not in os.environ:
    _cv_logging.setLogLevel(_cv_logging.LOG_LEVEL_SILENT)

# one decode at a time redirects the process's stderr (file descriptor 2, shared by threads)
# into one temporary file per process
_STDERR_LOCK = threading.Lock()
_CAUGHT = None


def _new_process_state() -> None:
    # a child forked while another thread held the lock would wait for it forever, and it
    # must not write into its parent's file
    global _STDERR_LOCK, _CAUGHT
    _STDERR_LOCK = threading.Lock()
    _CAUGHT = None


if hasattr(os, "register_at_fork"):      # POSIX
    os.register_at_fork(after_in_child=_new_process_state)


def decode_image_quietly(data: np.ndarray, flags: int) -> tuple[np.ndarray | None, str]:
    """``cv2.imdecode(data, flags)`` with what the image libraries print on stderr caught.

    libpng, libjpeg and libtiff write their warnings and errors (``libpng
    warning: iCCP: known incorrect sRGB profile``) straight to file
    descriptor 2; during the decode it points at a temporary file, and
    whatever landed there is returned instead of shown. Decodes in threads of
    one process take turns.

    Parameters
    ----------
    data : numpy.ndarray
        The file's bytes (uint8).
    flags : int
        ``cv2.IMREAD_*`` flags.

    Returns
    -------
    image : numpy.ndarray or None
        What ``cv2.imdecode`` returned (``None`` when it could not decode).
    messages : str
        What was printed during the decode, on one line (``""`` for none).
    """
    global _CAUGHT
    if not data.size:
        return None, ""
    with _STDERR_LOCK:
        try:
            if _CAUGHT is None:
                _CAUGHT = tempfile.TemporaryFile(buffering=0)
            saved = os.dup(2)
        except OSError:                    # no stderr, or no temporary file: decode as it is
            return cv2.imdecode(data, flags), ""
        try:
            try:
                sys.stderr.flush()         # what Python already wrote goes where it was meant to
            except (AttributeError, OSError, ValueError):   # None, or closed
                pass
            os.dup2(_CAUGHT.fileno(), 2)
            try:
                img = cv2.imdecode(data, flags)
            finally:
                os.dup2(saved, 2)
        finally:
            os.close(saved)
        _CAUGHT.seek(0)
        text = _CAUGHT.read(4 * _REASON_CHARS).decode("utf-8", "replace")
        _CAUGHT.truncate(0)
        _CAUGHT.seek(0)
    messages = "; ".join(line.strip() for line in text.splitlines() if line.strip())
    if len(messages) > _REASON_CHARS:
        messages = messages[:_REASON_CHARS - 3].rstrip() + "..."
    return img, messages


def natural_key(name: str):
    """Sort key that orders ``frame2.png`` before ``frame10.png``."""
    return [(0, int(part), part) if part.isdigit() else (1, 0, part.lower())
            for part in re.split(r"(\d+)", name) if part]


def _check_resize(resize):
    if resize is None:
        return None
    try:
        w, h = resize
    except (TypeError, ValueError):
        raise ValueError(f"resize must be (width, height), got {resize!r}") from None
    if not all(isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n > 0
               for n in (w, h)):
        raise ValueError(f"resize must be two positive integers (width, height), got {resize!r}")
    return int(w), int(h)


class FrameSource(ABC):
    """Frames of a video or an image folder, streamed.

    Iterating yields ``(index, image)``: ``image`` is ``(H, W)`` uint8 when
    ``gray`` (the default), else ``(H, W, 3)`` uint8 RGB, resized to
    ``resize = (width, height)`` when given.

    Attributes
    ----------
    path : pathlib.Path
        The video file or folder.
    gray : bool
    resize : tuple of int or None
    frame_size : tuple of int
        ``(width, height)`` of the frames this source yields.
    native_size : tuple of int
        ``(width, height)`` of the frames in the file(s).
    """

    kind = "frames"

    def __init__(self, path: Path, *, gray: bool, resize):
        self.path = Path(path)
        self.gray = bool(gray)
        self.resize = _check_resize(resize)
        self.native_size: tuple[int, int] = (0, 0)
        self._sha256: str | None = None

    @property
    def frame_size(self) -> tuple[int, int]:
        return self.resize or self.native_size

    @property
    @abstractmethod
    def n_frames(self) -> int | None:
        """Number of frames, or ``None`` when the container does not say."""

    def __len__(self) -> int:
        n = self.n_frames
        if n is None:
            raise TypeError(f"{self.path}: the number of frames is not known before reading them")
        return n

    @abstractmethod
    def __iter__(self) -> Iterator[tuple[int, np.ndarray]]:
        """``(index, image)`` of every frame, in order, read lazily."""

    @abstractmethod
    def read(self, index: int) -> np.ndarray:
        """Frame ``index`` (random access)."""

    @abstractmethod
    def sha256(self) -> str:
        """SHA-256 (hex) of the input, streamed: the video file, or the sorted image files."""

    def close(self) -> None:
        """Release open files (iteration reopens them)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self) -> str:
        n = self.n_frames
        w, h = self.frame_size
        return (f"{type(self).__name__}({str(self.path)!r}, {'?' if n is None else n} frames, "
                f"{w}x{h}, gray={self.gray})")

    def _convert(self, img: np.ndarray) -> np.ndarray:
        """BGR / gray uint8 from OpenCV to the requested output."""
        if self.gray:
            if img.ndim == 3:
                img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        else:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB if img.ndim == 2 else cv2.COLOR_BGR2RGB)
        if self.resize is not None and (img.shape[1], img.shape[0]) != self.resize:
            interp = cv2.INTER_AREA if self.resize[0] < img.shape[1] else cv2.INTER_LINEAR
            img = cv2.resize(img, self.resize, interpolation=interp)
        return np.ascontiguousarray(img)

    def _index(self, index) -> int:
        if isinstance(index, (bool, np.bool_)) or not isinstance(index, (int, np.integer)):
            raise ValueError(f"frame index must be an integer, got {index!r}")
        index = int(index)
        n = self.n_frames
        if index < 0 or (n is not None and index >= n):
            raise IndexError(f"{self.path}: frame {index} out of range (0..{(n or 0) - 1})")
        return index


class FolderFrames(FrameSource):
    """Frames from the image files of a folder, in natural name order.

    Every file's size is checked when the source opens (from the file
    headers); a file of another size than the first is named in the error.
    """

    kind = "folder"

    def __init__(self, path: Path, *, gray: bool = True, resize=None):
        super().__init__(path, gray=gray, resize=resize)
        files = [p for p in self.path.iterdir()
                 if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES and not p.name.startswith(".")]
        if not files:
            raise ValueError(f"{self.path}: folder has no images "
                             f"({', '.join(IMAGE_SUFFIXES)})")
        self.files = sorted(files, key=lambda p: natural_key(p.name))
        self.native_size = self._check_sizes()

    def _size_of(self, file: Path) -> tuple[int, int]:
        try:
            with Image.open(file) as im:
                return im.size
        except Exception:  # no Pillow (Image is None), or a format it does not read
            img = self._decode(file, raw=True)
            return img.shape[1], img.shape[0]

    def _check_sizes(self) -> tuple[int, int]:
        first = self._size_of(self.files[0])
        for file in self.files[1:]:
            size = self._size_of(file)
            if size != first:
                raise ValueError(f"{file}: image is {size[0]}x{size[1]} but {self.files[0].name} "
                                 f"(the first image) is {first[0]}x{first[1]}; all frames must "
                                 "have one size")
        return first

    def _decode(self, file: Path, *, raw: bool = False) -> np.ndarray:
        try:
            data = np.fromfile(file, dtype=np.uint8)
        except OSError as exc:
            raise ValueError(f"{file}: cannot read the file ({exc.strerror})") from None
        # Frames are used as the camera recorded them: no EXIF rotation.
        flag = (cv2.IMREAD_GRAYSCALE if self.gray else cv2.IMREAD_COLOR) | cv2.IMREAD_IGNORE_ORIENTATION
        img, messages = decode_image_quietly(data, flag)
        if img is None:
            reason = f" ({messages})" if messages else ""
            raise ValueError(f"{file}: not a readable image{reason}")
        if not raw and (img.shape[1], img.shape[0]) != self.native_size:
            raise ValueError(f"{file}: image is {img.shape[1]}x{img.shape[0]} but the first image "
                             f"is {self.native_size[0]}x{self.native_size[1]}")
        return img

    @property
    def n_frames(self) -> int:
        return len(self.files)

    def __iter__(self):
        for i, file in enumerate(self.files):
            yield i, self._convert(self._decode(file))

    def read(self, index: int) -> np.ndarray:
        return self._convert(self._decode(self.files[self._index(index)]))

    def sha256(self) -> str:
        """SHA-256 over every image file in order: its name, its length, its bytes."""
        if self._sha256 is None:
            h = hashlib.sha256()
            for file in self.files:
                name = file.name.encode("utf-8")
                h.update(len(name).to_bytes(8, "little") + name)
                h.update(file.stat().st_size.to_bytes(8, "little"))
                with open(file, "rb") as fh:
                    for block in iter(lambda: fh.read(_HASH_BLOCK), b""):
                        h.update(block)
            self._sha256 = h.hexdigest()
        return self._sha256


class VideoFrames(FrameSource):
    """Frames of a video file, decoded one at a time by ``cv2.VideoCapture``."""

    kind = "video"

    def __init__(self, path: Path, *, gray: bool = True, resize=None):
        super().__init__(path, gray=gray, resize=resize)
        cap = self._open()
        try:
            ok, frame = cap.read()
            if not ok or frame is None:
                raise ValueError(f"{self.path}: video has no frames (empty or unreadable)")
            self.native_size = (frame.shape[1], frame.shape[0])
            count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            fps = float(cap.get(cv2.CAP_PROP_FPS))
        finally:
            cap.release()
        self._count = count if count > 0 else None
        self.fps = fps if np.isfinite(fps) and fps > 0 else None
        self._cap = None
        self._cap_next = 0

    def _open(self) -> cv2.VideoCapture:
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            cap.release()
            raise ValueError(f"{self.path}: cannot open the video (not a video file, a video "
                             "without frames, or a codec OpenCV does not have)")
        return cap

    @property
    def n_frames(self) -> int | None:
        """Frame count from the container (``None`` when it does not give one)."""
        return self._count

    def __iter__(self):
        cap = self._open()
        try:
            i = 0
            while True:
                ok, frame = cap.read()
                if not ok or frame is None:
                    break
                yield i, self._convert(frame)
                i += 1
        finally:
            cap.release()

    def read(self, index: int) -> np.ndarray:
        """Frame ``index``: decoded on from the last read when it follows it, else by seeking."""
        index = self._index(index)
        if self._cap is None:
            self._cap = self._open()
            self._cap_next = 0
        if index != self._cap_next:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, index)
        ok, frame = self._cap.read()
        if not ok or frame is None:
            self.close()
            raise IndexError(f"{self.path}: cannot read frame {index} (past the end of the video?)")
        self._cap_next = index + 1
        return self._convert(frame)

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def sha256(self) -> str:
        """SHA-256 of the video file's bytes."""
        if self._sha256 is None:
            h = hashlib.sha256()
            with open(self.path, "rb") as fh:
                for block in iter(lambda: fh.read(_HASH_BLOCK), b""):
                    h.update(block)
            self._sha256 = h.hexdigest()
        return self._sha256


def open_frames(path, *, gray: bool = True, resize=None) -> FrameSource:
    """Open a video file or an image folder as a stream of frames.

    Parameters
    ----------
    path : str or os.PathLike
        A video file (anything ``cv2.VideoCapture`` reads) or a folder of
        images (png, jpg, jpeg, bmp, tif, tiff; sorted naturally by name; other
        files and names starting with "." are skipped).
    gray : bool, optional
        Yield ``(H, W)`` uint8 gray frames (default); else ``(H, W, 3)`` RGB.
    resize : (int, int), optional
        ``(width, height)`` to resize every frame to.

    Returns
    -------
    FrameSource
        :class:`VideoFrames` or :class:`FolderFrames`.

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    ValueError
        Unreadable or empty video, folder without images, images of
        different sizes (the first offending file is named), bad ``resize``.
    """
    path = Path(os.fspath(path))
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such video file or image folder")
    if path.is_dir():
        return FolderFrames(path, gray=gray, resize=resize)
    if path.stat().st_size == 0:
        raise ValueError(f"{path}: file is empty")
    return VideoFrames(path, gray=gray, resize=resize)
