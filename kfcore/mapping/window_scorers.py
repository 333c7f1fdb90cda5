"""The scorers of keyframe extraction: ``S`` of a window's frames against the keyframe.

``_SerialScorer`` keeps the features of the buffered frames and scores pairs
in this process; ``_SlotScorer`` offers the same interface over the worker
slots of an executor (:mod:`kfcore.mapping.executor`: forked processes or a
Dask cluster; frame ``i`` belongs to slot ``i % n``), with results identical
to the serial run. :func:`make_scorer` picks one;
:func:`kfcore.mapping.keyframes.iter_windows` drives them.

Package-internal: nothing here is public API (hence the empty ``__all__``).
"""

from __future__ import annotations

import threading
import uuid

import numpy as np

from kfcore.mapping.executor import Executor, FrameReference, frame_reference
from kfcore.mapping.frames import as_gray_uint8
from kfcore.mapping.pair_score import score_pair
from kfcore.matching.features import compute_features

__all__: list[str] = []


class _SerialScorer:
    """Features cache + pair scoring in this process."""

    def __init__(self, camera, params):
        self.camera, self.params = camera, params
        self.cache: dict[int, tuple[np.ndarray, object]] = {}
        self.kf = None

    def add_frame(self, idx, image):
        self.cache[idx] = (image, compute_features(image, self.params))

    def set_keyframe(self, idx):
        self.kf = self.cache[idx]
        for j in [j for j in self.cache if j <= idx]:
            del self.cache[j]

    def n_features(self, idx) -> int:
        return len(self.cache[idx][1])

    def score(self, indices):
        kimg, kfeat = self.kf
        return [score_pair(kimg, kfeat, *self.cache[j], self.camera, self.params, frame_index=j)
                for j in indices]

    def close(self):
        self.cache.clear()


# ----------------------------------------------------------------------------- worker side
# What a worker slot keeps between tasks: (run token, frame index) -> (image, features), and the
# keyframe of each run. One run's entries are dropped as its keyframe moves on and when it ends.
_SLOT_FRAMES: dict[tuple[str, int], tuple[np.ndarray, object]] = {}
_SLOT_KEYFRAME: dict[str, tuple[np.ndarray, object]] = {}
_SLOT_LOCK = threading.Lock()


def _slot_entry(token, idx, frame, params):
    """The image and features of frame ``idx`` on this worker: cached, else read and computed."""
    with _SLOT_LOCK:
        hit = _SLOT_FRAMES.get((token, idx))
    if hit is not None:
        return hit
    if frame is None:
        raise RuntimeError(f"frame {idx} was not sent to this keyframe worker")
    image = frame.read(idx) if isinstance(frame, FrameReference) else frame
    image = as_gray_uint8(image, name=f"frame {idx}")
    entry = (image, compute_features(image, params))
    with _SLOT_LOCK:
        _SLOT_FRAMES[(token, idx)] = entry
    return entry


def _slot_add(token, idx, frame, params) -> None:
    _slot_entry(token, idx, frame, params)


def _slot_keyframe(token, idx, frame, params) -> None:
    entry = _slot_entry(token, idx, frame, params)
    with _SLOT_LOCK:
        _SLOT_KEYFRAME[token] = entry
        for key in [key for key in _SLOT_FRAMES if key[0] == token and key[1] <= idx]:
            del _SLOT_FRAMES[key]


def _slot_n_features(token, idx, frame, params) -> int:
    return len(_slot_entry(token, idx, frame, params)[1])


def _slot_score(token, indices, frames, camera, params):
    kimg, kfeat = _SLOT_KEYFRAME[token]
    return [score_pair(kimg, kfeat, *_slot_entry(token, j, frame, params), camera, params,
                       frame_index=j)
            for j, frame in zip(indices, frames)]


def _slot_forget(token) -> None:
    with _SLOT_LOCK:
        _SLOT_KEYFRAME.pop(token, None)
        for key in [key for key in _SLOT_FRAMES if key[0] == token]:
            del _SLOT_FRAMES[key]


# ----------------------------------------------------------------------------- driver side
class _SlotScorer:
    """The same interface as :class:`_SerialScorer`, over the worker slots of an executor.

    Frame ``i`` belongs to slot ``i % n``: that worker computes and keeps its
    features. Each worker computes the keyframe's features itself (from the
    image, or from the file), so nothing but images or file references and
    the scores travel. With ``reference`` (a distributed executor) the workers
    read the frames from the files; else the images are sent (forked processes).
    """

    def __init__(self, camera, params, executor: Executor, reference: FrameReference | None):
        self.camera, self.params, self.executor = camera, params, executor
        self.reference = reference
        self.n = executor.n_slots
        self.token = uuid.uuid4().hex
        self.images: dict[int, np.ndarray] = {}     # buffered frames (sent images, not files)
        self.pending: dict[int, list] = {w: [] for w in range(self.n)}

    def _owner(self, idx):
        return idx % self.n

    def _frame(self, idx):
        return self.reference if self.reference is not None else self.images.get(idx)

    def _wait(self, w):
        """Surface errors of slot ``w``'s earlier frame tasks (done by now: a slot runs in order)."""
        pending, self.pending[w] = self.pending[w], []
        for future in pending:
            future.result()

    def add_frame(self, idx, image):
        if self.reference is None:
            self.images[idx] = image
        w = self._owner(idx)
        self.pending[w].append(self.executor.submit_to(w, _slot_add, self.token, idx,
                                                       self._frame(idx), self.params))

    def set_keyframe(self, idx):
        frame = self._frame(idx)
        futures = [self.executor.submit_to(w, _slot_keyframe, self.token, idx, frame, self.params)
                   for w in range(self.n)]
        for w, future in enumerate(futures):
            self._wait(w)
            future.result()
        for j in [j for j in self.images if j <= idx]:
            del self.images[j]

    def n_features(self, idx) -> int:
        w = self._owner(idx)
        future = self.executor.submit_to(w, _slot_n_features, self.token, idx, self._frame(idx),
                                         self.params)
        self._wait(w)
        return future.result()

    def score(self, indices):
        futures = {}
        for w in range(self.n):
            mine = [j for j in indices if self._owner(j) == w]
            if mine:
                frames = [self.reference] * len(mine)   # None: sent with add_frame
                futures[w] = self.executor.submit_to(w, _slot_score, self.token, mine, frames,
                                                     self.camera, self.params)
        results = {}
        for w, future in futures.items():
            self._wait(w)
            for s in future.result():
                results[s.frame_index] = s
        return [results[j] for j in indices]

    def close(self):
        self.images.clear()
        self.pending = {w: [] for w in range(self.n)}
        try:
            if self.executor.distributed:      # local slot processes end with release_slots
                for w in range(self.n):
                    self.executor.submit_detached(w, _slot_forget, self.token)
        except Exception:   # noqa: BLE001 - a cluster gone: nothing left to forget there
            pass
        self.executor.release_slots()


def make_scorer(camera, params, executor: Executor, source):
    """The scorer of a run: in this process for a serial executor, else over the executor's slots.

    Raises ``ValueError`` when a distributed executor's workers cannot read the
    frames (not an image folder).
    """
    if not executor.distributed and executor.n_slots == 1:
        return _SerialScorer(camera, params)
    reference = None
    if executor.distributed:
        reference = frame_reference(source)
        if reference is None:
            raise ValueError("a Dask scheduler's workers read the frames from files: give an "
                             "image folder (the frames of a video or in memory cannot be sent)")
    return _SlotScorer(camera, params, executor, reference)
