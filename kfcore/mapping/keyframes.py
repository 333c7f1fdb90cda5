"""Keyframe extraction (section 3.2 of the paper, the rule of ``method.md``).

Frame 0 is keyframe 0. For keyframe ``n`` the similarity ``S`` (eq. 23) with
each of the next ``W`` frames is computed; ``S_max`` is the largest. The next
keyframe is the LAST frame of the window, from the ``S_max`` frame on, whose
``S`` is still ``>= ratio * S_max``, so consecutive keyframes overlap by about
half; a dip below the threshold that recovers later in the window (a passing
occluder, motion blur, a coverage sweep coming back) does not end the keyframe
early. When no frame after ``S_max`` falls below, the ``W``-th frame is the
next keyframe. When
``S_max`` is 0 nothing matched (the robot was carried, the camera covered):
the map has a break and a new segment starts at the next frame (frames too
flat to have any features are skipped). When the video ends inside a window
whose curve never fell below ``ratio * S_max``, every remaining frame overlaps
the last keyframe and extraction stops ("end of video").

:func:`select_next_keyframe` is that rule as a pure function of one curve.
:func:`iter_windows` is the streaming driver: it reads frames one at a time
from any frame source, keeps a look-ahead buffer of at most ``W`` frames and
their features (computed once per frame), and yields one
:class:`WindowStep` per keyframe. With ``workers > 1`` the similarities of a
window are computed by a pool of forked processes, each of which receives
each frame once and owns its features; the result is identical to the serial
run. :func:`extract_keyframes` runs the driver to the end, with a progress
callback, a tqdm bar and a cancel flag.
"""

from __future__ import annotations

from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass
import multiprocessing as mp
import signal
from typing import Callable, Iterator

import numpy as np

from kfcore.camera import Camera
from kfcore.keyframe_map import SimilarityWindow

__all__ = [
    "KeyframeSelection",
    "PairScore",
    "WindowStep",
    "KeyframeExtraction",
    "Cancelled",
    "select_next_keyframe",
    "score_pair",
    "iter_windows",
    "extract_keyframes",
    "as_gray_uint8",
    "iter_indexed_frames",
    "single_threaded_opencv",
]

REASON_DROP = "last >= {ratio:g} S_max after S_max"
REASON_WINDOW_END = "window end"
REASON_BREAK = "break: S_max = 0"
REASON_END = "end of video"


class Cancelled(Exception):
    """Raised by :func:`kfcore.mapping.global_map.build_map` when its cancel flag was set."""


# ----------------------------------------------------------------------------- the rule
@dataclass(frozen=True)
class KeyframeSelection:
    """What the selection rule decided for one similarity curve.

    Attributes
    ----------
    offset : int or None
        Position in the curve of the next keyframe, ``None`` at a break or at
        the end of the video.
    reason : str
        ``"last >= 0.5 S_max after S_max"``, ``"window end"``,
        ``"break: S_max = 0"`` or ``"end of video"``.
    s_max : float
        Largest similarity of the curve (0 for an empty curve).
    argmax : int or None
        Position of ``S_max`` (its first occurrence).
    threshold : float
        ``ratio * S_max``.
    """

    offset: int | None
    reason: str
    s_max: float
    argmax: int | None
    threshold: float

    @property
    def is_break(self) -> bool:
        return self.reason == REASON_BREAK


def select_next_keyframe(similarity, *, ratio: float = 0.5, window: int | None = None
                         ) -> KeyframeSelection:
    """The keyframe selection rule of ``method.md`` on one similarity curve.

    Parameters
    ----------
    similarity : array_like, shape (n,)
        ``S`` of the frames following the keyframe, in order (finite, >= 0).
    ratio : float
        The 0.5 of the rule, in ``(0, 1]``.
    window : int, optional
        ``W``. A curve shorter than ``W`` was cut by the end of the video: if
        it never falls below ``ratio * S_max`` after ``S_max``, there is no
        next keyframe (``"end of video"``) instead of the window's last frame.
        ``None`` treats the curve as a complete window.

    Returns
    -------
    KeyframeSelection

    Raises
    ------
    ValueError
        For a curve that is not 1-D, has NaN / infinite or negative values,
        or a ratio outside ``(0, 1]``.
    """
    s = np.asarray(similarity, dtype=np.float64)
    if s.ndim != 1:
        raise ValueError(f"similarity curve must be 1-D, got shape {s.shape}")
    if not np.isfinite(s).all():
        raise ValueError(f"similarity curve has non-finite values at positions "
                         f"{np.flatnonzero(~np.isfinite(s)).tolist()}")
    if (s < 0).any():
        raise ValueError(f"similarity curve has negative values at positions "
                         f"{np.flatnonzero(s < 0).tolist()}")
    if not (isinstance(ratio, (int, float)) and 0.0 < ratio <= 1.0):
        raise ValueError(f"ratio must be in (0, 1], got {ratio!r}")
    if window is not None and (not isinstance(window, (int, np.integer)) or window < 1):
        raise ValueError(f"window must be a positive integer, got {window!r}")
    n = s.size
    if n == 0:
        return KeyframeSelection(None, REASON_END, 0.0, None, 0.0)
    i_max = int(np.argmax(s))
    s_max = float(s[i_max])
    if not s_max > 0.0:
        return KeyframeSelection(None, REASON_BREAK, 0.0, None, 0.0)
    threshold = ratio * s_max
    after = s[i_max + 1:]
    if (after < threshold).any():
        # the LAST frame (from S_max on) still >= ratio * S_max; a dip below the
        # threshold that recovers later (an occluder, blur, a sweep coming back)
        # does not end the keyframe early
        last = i_max + int(np.flatnonzero(s[i_max:] >= threshold)[-1])
        return KeyframeSelection(last, REASON_DROP.format(ratio=ratio), s_max, i_max, threshold)
    if window is not None and n < window:
        return KeyframeSelection(None, REASON_END, s_max, i_max, threshold)
    return KeyframeSelection(n - 1, REASON_WINDOW_END, s_max, i_max, threshold)


# ----------------------------------------------------------------------------- one pair
@dataclass(frozen=True)
class PairScore:
    """The summary of one ``match(keyframe, frame)`` that extraction keeps.

    Attributes
    ----------
    frame_index : int
        Source index of the frame compared with the keyframe.
    similarity, n_correct, correlation, reason
        As in :class:`kfcore.matching.match.MatchResult`.
    relative_pose : numpy.ndarray or None
        Pose of the frame in the keyframe's body frame (m, m, rad).
    n_points : int
        Ceiling points of the rigid fit (0 without a fit).
    residual_px : float
        RMS residual of the fit, pixels (NaN without a fit).
    """

    frame_index: int
    similarity: float
    n_correct: int
    correlation: float
    reason: str | None
    relative_pose: np.ndarray | None
    n_points: int
    residual_px: float


def score_pair(keyframe_image, keyframe_features, image, features, camera: Camera, params,
               *, frame_index: int) -> PairScore:
    """Match a keyframe with one frame (cached features) and keep the summary."""
    from kfcore.matching.match import match

    res = match(keyframe_image, image, camera, params, features_a=keyframe_features,
                features_b=features)
    fit = res.fit
    rel = None if res.relative_pose is None else np.asarray(res.relative_pose, np.float64).copy()
    return PairScore(
        frame_index=int(frame_index),
        similarity=float(res.similarity),
        n_correct=int(res.n_correct),
        correlation=float(res.correlation) if res.correlation is not None else float("nan"),
        reason=res.reason,
        relative_pose=rel,
        n_points=int(fit.n_points) if fit is not None else 0,
        residual_px=float(fit.residual_px) if fit is not None else float("nan"),
    )


# ----------------------------------------------------------------------------- frames
def as_gray_uint8(image, *, name: str = "frame") -> np.ndarray:
    """A frame as the uint8 gray image the map stores (features are computed on it).

    Raises ``ValueError`` (from :func:`kfcore.matching.images.to_gray_float`) naming the
    problem for anything that is not an image.
    """
    img = np.asarray(image)
    if img.ndim == 2 and img.dtype == np.uint8:
        return np.ascontiguousarray(img)
    from kfcore.matching.images import to_gray_float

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


def _source_length(source) -> int | None:
    try:
        n = len(source)
    except TypeError:
        return None
    return int(n) if n is not None else None


# ----------------------------------------------------------------------------- scorers
@contextmanager
def single_threaded_opencv():
    """Run OpenCV single-threaded inside the block (restored afterwards).

    Some OpenCV routines split their work over threads and round the last bit
    differently with another number of threads; extraction and localization
    run OpenCV on one thread in every process, so that a serial run, a
    parallel run and a run on another machine give identical results.
    """
    import cv2

    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


class _SerialScorer:
    """Features cache + pair scoring in this process."""

    def __init__(self, camera, params):
        self.camera, self.params = camera, params
        self.cache: dict[int, tuple[np.ndarray, object]] = {}
        self.kf = None

    def add_frame(self, idx, image):
        from kfcore.matching.features import compute_features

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


def _fresh_copy(obj):
    """A copy of a (frozen) dataclass whose numpy arrays are freshly allocated.

    Arrays unpickled from a pipe may sit at another memory alignment than
    freshly computed ones, and numpy's SIMD reductions can then round the last
    bit differently; fresh copies make the workers' sums those of the serial run.
    """
    import dataclasses

    if not dataclasses.is_dataclass(obj):
        return obj
    changes = {f.name: np.array(getattr(obj, f.name), copy=True)
               for f in dataclasses.fields(obj) if isinstance(getattr(obj, f.name), np.ndarray)}
    return dataclasses.replace(obj, **changes)


def _worker_main(conn, camera, params):  # pragma: no cover - runs in a child process
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import cv2

        cv2.setNumThreads(1)
    except Exception:
        pass
    scorer = _SerialScorer(camera, params)
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        op = msg[0]
        try:
            if op == "frame":
                scorer.add_frame(msg[1], msg[2])
            elif op == "keyframe":
                idx, payload = msg[1], msg[2]
                if payload is not None:
                    scorer.cache[idx] = (payload[0], _fresh_copy(payload[1]))
                scorer.set_keyframe(idx)
            elif op == "get":
                conn.send(("ok", scorer.cache[msg[1]]))
            elif op == "nfeat":
                conn.send(("ok", scorer.n_features(msg[1])))
            elif op == "score":
                conn.send(("ok", scorer.score(msg[1])))
            elif op == "stop":
                return
        except Exception as exc:  # report to the parent, which raises it
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


class _PoolScorer:
    """The same interface as :class:`_SerialScorer`, over forked worker processes.

    Frame ``i`` belongs to worker ``i % n``: it is sent there once, and that
    worker computes and keeps its features. A keyframe's image and features
    are fetched from its owner and sent once to the other workers.
    """

    def __init__(self, camera, params, workers: int):
        ctx = mp.get_context("fork")
        self.n = workers
        self.conns, self.procs = [], []
        for _ in range(workers):
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_worker_main, args=(child, camera, params), daemon=True)
            p.start()
            child.close()
            self.conns.append(parent)
            self.procs.append(p)

    def _owner(self, idx):
        return idx % self.n

    def _recv(self, w):
        status, payload = self.conns[w].recv()
        if status == "error":
            raise RuntimeError(f"keyframe worker {w} failed: {payload}")
        return payload

    def add_frame(self, idx, image):
        self.conns[self._owner(idx)].send(("frame", idx, image))

    def set_keyframe(self, idx):
        owner = self._owner(idx)
        self.conns[owner].send(("get", idx))
        payload = self._recv(owner)
        for w, conn in enumerate(self.conns):
            conn.send(("keyframe", idx, None if w == owner else payload))

    def n_features(self, idx) -> int:
        owner = self._owner(idx)
        self.conns[owner].send(("nfeat", idx))
        return self._recv(owner)

    def score(self, indices):
        parts = {}
        for w in range(self.n):
            mine = [j for j in indices if self._owner(j) == w]
            if mine:
                self.conns[w].send(("score", mine))
                parts[w] = mine
        results = {}
        for w in parts:
            for s in self._recv(w):
                results[s.frame_index] = s
        return [results[j] for j in indices]

    def close(self):
        for conn in self.conns:
            try:
                conn.send(("stop",))
            except (BrokenPipeError, OSError):
                pass
        for p in self.procs:
            p.join(timeout=2.0)
            if p.is_alive():
                p.terminate()
                p.join(timeout=2.0)
        for conn in self.conns:
            conn.close()


# ----------------------------------------------------------------------------- driver
@dataclass
class WindowStep:
    """One step of extraction: a keyframe, its window, and the decision.

    Attributes
    ----------
    keyframe : int
        Index of the keyframe (0, 1, ...).
    frame_index : int
        Source frame index of that keyframe.
    image : numpy.ndarray, (H, W) uint8
        The keyframe image.
    segment : int
        Map segment of the keyframe.
    window : SimilarityWindow
        The curve, ``S_max``, the chosen frame and the reason.
    selection : KeyframeSelection
        The rule's decision (positions in the curve, threshold).
    scores : list of PairScore
        The match summary of every frame of the window.
    frames_read : int
        Frames read from the source so far.
    """

    keyframe: int
    frame_index: int
    image: np.ndarray
    segment: int
    window: SimilarityWindow
    selection: KeyframeSelection
    scores: list[PairScore]
    frames_read: int

    @property
    def chosen_score(self) -> PairScore | None:
        """The score of the chosen next keyframe against this one (the link), if any."""
        if self.selection.offset is None:
            return None
        return self.scores[self.selection.offset]


def _check_window_args(window, ratio, workers):
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise ValueError(f"window must be a positive integer (frames), got {window!r}")
    if isinstance(ratio, bool) or not isinstance(ratio, (int, float)) or not 0.0 < ratio <= 1.0:
        raise ValueError(f"ratio must be a number in (0, 1], got {ratio!r}")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")


def iter_windows(source, camera: Camera, params=None, *, window: int = 50, ratio: float = 0.5,
                 workers: int = 1, min_keypoints: int | None = None) -> Iterator[WindowStep]:
    """Stream keyframe extraction, one :class:`WindowStep` per keyframe.

    Parameters
    ----------
    source
        Frames: a :class:`kfcore.io.frame_source.FrameSource`, a simulator run or
        any iterable of images / ``(index, image)`` pairs (see
        :func:`iter_indexed_frames`). Read once, front to back.
    camera : Camera
        The camera of the frames (their size must be ``camera.width x height``).
    params : kfcore.MatchParams, optional
        Matching parameters (defaults to ``MatchParams()``).
    window : int
        ``W``, frames compared with each keyframe.
    ratio : float
        The 0.5 of the rule.
    workers : int
        Processes computing the similarities of a window (1: this process).
    min_keypoints : int, optional
        After a break, frames with fewer keypoints than this (flat or covered
        frames that can match nothing) are skipped before the next segment
        starts. Defaults to ``params.min_matches``.

    Yields
    ------
    WindowStep
        In keyframe order. Closing the generator (or an exception, Ctrl-C)
        stops the worker processes.

    Raises
    ------
    ValueError
        Bad arguments, an empty source, a frame that is not an image or whose
        size differs from the camera's.
    """
    from kfcore.matching.params import MatchParams

    _check_window_args(window, ratio, workers)
    if not isinstance(camera, Camera):
        raise ValueError(f"camera must be a kfcore.camera.Camera, got {type(camera).__name__}")
    params = MatchParams() if params is None else params
    if min_keypoints is None:
        min_keypoints = int(getattr(params, "min_matches", 1))

    frames = iter_indexed_frames(source)
    read = 0
    last_index = None

    def next_frame():
        nonlocal read, last_index
        try:
            idx, img = next(frames)
        except StopIteration:
            return None
        img = as_gray_uint8(img, name=f"frame {idx}")
        if img.shape != (camera.height, camera.width):
            raise ValueError(f"frame {idx} is {img.shape[1]}x{img.shape[0]} but the camera is "
                             f"{camera.width}x{camera.height}: give the camera of these frames "
                             "(or resize the frames)")
        if last_index is not None and idx <= last_index:
            raise ValueError(f"frame indices must increase: frame {idx} after {last_index}")
        last_index = idx
        read += 1
        return idx, img

    first = next_frame()
    if first is None:
        raise ValueError("the frame source is empty: no frames to extract keyframes from")

    threads = single_threaded_opencv()
    threads.__enter__()
    try:
        scorer = _SerialScorer(camera, params) if workers == 1 else \
            _PoolScorer(camera, params, workers)
    except BaseException:
        threads.__exit__(None, None, None)
        raise
    try:
        buffer: deque[tuple[int, np.ndarray]] = deque()   # frames after the keyframe, in order
        exhausted = False

        def fill():
            nonlocal exhausted
            while not exhausted and len(buffer) < window:
                item = next_frame()
                if item is None:
                    exhausted = True
                    break
                scorer.add_frame(*item)
                buffer.append(item)

        kf_idx, kf_img = first
        scorer.add_frame(kf_idx, kf_img)
        k, segment = 0, 0
        while True:
            scorer.set_keyframe(kf_idx)
            fill()
            indices = [j for j, _ in buffer]
            scores = scorer.score(indices) if indices else []
            curve = np.array([s.similarity for s in scores], dtype=np.float64)
            sel = select_next_keyframe(curve, ratio=ratio,
                                       window=window if exhausted else None)
            chosen = None if sel.offset is None else indices[sel.offset]
            win = SimilarityWindow(keyframe=k, frame_indices=np.array(indices, dtype=np.int64),
                                   similarity=curve, s_max=sel.s_max, chosen_frame=chosen,
                                   reason=sel.reason)
            yield WindowStep(keyframe=k, frame_index=kf_idx, image=kf_img, segment=segment,
                             window=win, selection=sel, scores=scores, frames_read=read)
            if sel.offset is not None:
                for _ in range(sel.offset):
                    buffer.popleft()
                kf_idx, kf_img = buffer.popleft()
            elif sel.is_break:
                nxt = None
                while True:
                    if not buffer:
                        fill()
                        if not buffer:
                            break
                    cand = buffer.popleft()
                    if scorer.n_features(cand[0]) >= min_keypoints:
                        nxt = cand
                        break
                if nxt is None:
                    return
                kf_idx, kf_img = nxt
                segment += 1
            else:
                return
            k += 1
    finally:
        scorer.close()
        threads.__exit__(None, None, None)


# ----------------------------------------------------------------------------- whole run
@dataclass
class KeyframeExtraction:
    """Everything keyframe extraction found, in keyframe order.

    Attributes
    ----------
    frame_indices : numpy.ndarray, (K,) int64
        Source frame index of each keyframe.
    images : numpy.ndarray, (K, H, W) uint8
        The keyframe images.
    segments : numpy.ndarray, (K,) int32
        Map segment of each keyframe.
    windows : list of SimilarityWindow
        One per keyframe: its curve, ``S_max``, the chosen frame and why.
    scores : list of list of PairScore
        The match summary of every frame of every window.
    links : list of PairScore or None
        ``links[n]`` is the score of keyframe ``n + 1`` against keyframe ``n``
        (``None`` when keyframe ``n + 1`` starts a new segment); ``K - 1`` entries.
    frames_read : int
        Frames read from the source.
    cancelled : bool
        True when the cancel flag stopped the run early (the result holds the
        keyframes found until then).
    window, ratio : int, float
        The rule's parameters.
    """

    frame_indices: np.ndarray
    images: np.ndarray
    segments: np.ndarray
    windows: list[SimilarityWindow]
    scores: list[list[PairScore]]
    links: list[PairScore | None]
    frames_read: int
    cancelled: bool
    window: int
    ratio: float

    def __len__(self) -> int:
        return int(self.frame_indices.size)

    @property
    def keyframe_share(self) -> float:
        """Keyframes / frames read."""
        return len(self) / self.frames_read if self.frames_read else float("nan")


def extract_keyframes(source, camera: Camera, params=None, *, window: int = 50,
                      ratio: float = 0.5, workers: int = 1,
                      progress: Callable[[int, int | None], None] | None = None,
                      cancel=None, tqdm_bar: bool = False,
                      min_keypoints: int | None = None) -> KeyframeExtraction:
    """Run keyframe extraction over a whole frame source.

    Parameters
    ----------
    source, camera, params, window, ratio, workers, min_keypoints
        As in :func:`iter_windows`.
    progress : callable, optional
        ``progress(done, total)`` after every window: frames read so far and
        the source length (``None`` when unknown).
    cancel : object with ``is_set()``, optional
        E.g. a :class:`threading.Event`; checked after every window. When set,
        the run stops (workers stopped) and the result has ``cancelled=True``.
    tqdm_bar : bool
        Show a tqdm progress bar (command line).

    Returns
    -------
    KeyframeExtraction
    """
    total = _source_length(source)
    bar = None
    if tqdm_bar:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="frame", desc="keyframes", dynamic_ncols=True)
    frame_indices, images, segments, windows, scores, links = [], [], [], [], [], []
    cancelled = False
    read = 0
    gen = iter_windows(source, camera, params, window=window, ratio=ratio, workers=workers,
                       min_keypoints=min_keypoints)
    try:
        for step in gen:
            if frame_indices:
                links.append(links_pending[0] if step.segment == segments[-1] else None)
            frame_indices.append(step.frame_index)
            images.append(step.image)
            segments.append(step.segment)
            windows.append(step.window)
            scores.append(step.scores)
            links_pending = [step.chosen_score]
            if bar is not None:
                bar.update(step.frames_read - read)
                bar.set_postfix(keyframes=len(frame_indices))
            read = step.frames_read
            if progress is not None:
                progress(read, total)
            if cancel is not None and cancel.is_set():
                cancelled = True
                break
    finally:
        gen.close()
        if bar is not None:
            bar.close()
    return KeyframeExtraction(
        frame_indices=np.array(frame_indices, dtype=np.int64),
        images=np.stack(images) if images else np.zeros((0, camera.height, camera.width), np.uint8),
        segments=np.array(segments, dtype=np.int32), windows=windows, scores=scores,
        links=links, frames_read=read, cancelled=cancelled, window=int(window),
        ratio=float(ratio))
