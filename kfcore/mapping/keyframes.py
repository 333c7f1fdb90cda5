"""Keyframe extraction (section 3.2 of the paper, the rule of ``method.md``).

Frame 0 is keyframe 0. For keyframe ``n`` the similarity ``S`` (eq. 23) with
each of the next ``W`` frames is computed; ``S_max`` is the largest. The next
keyframe is the LAST frame of the window, from the ``S_max`` frame on, whose
``S`` is still ``>= ratio * S_max``, so consecutive keyframes overlap by about
half; a dip below the threshold that recovers later in the window (a passing
occluder, motion blur, a coverage sweep coming back) does not end the keyframe
early. When no frame after ``S_max`` falls below, the ``W``-th frame is the
next keyframe. When ``S_max`` is 0 nothing matched (the robot was carried,
the camera covered): the map has a break and a new segment starts at the
next frame (frames too flat to have any features are skipped). When the
video ends inside a window whose curve never fell below ``ratio * S_max``,
every remaining frame overlaps the last keyframe and extraction stops ("end
of video").

:func:`select_next_keyframe` is that rule as a pure function of one curve.
:func:`iter_windows` is the streaming driver: it reads frames one at a time
from any frame source, keeps a look-ahead buffer of at most ``W`` frames and
their features (computed once per frame), and yields one
:class:`WindowStep` per keyframe. With ``workers > 1`` (or an executor,
:mod:`kfcore.mapping.executor`) the similarities of a window are computed on
worker slots — forked processes, or a Dask cluster's workers reading the
frames from their files — each of which gets each frame once and owns its
features; the result is identical to the serial run. :func:`extract_keyframes` runs the driver to the end, with a progress
callback, a tqdm bar and a cancel flag.

Modules: the rule is :mod:`kfcore.mapping.keyframe_selection`, one pair's
summary :mod:`kfcore.mapping.pair_score`, the frame helpers
:mod:`kfcore.mapping.frames`, the serial / worker-slot scorers
:mod:`kfcore.mapping.window_scorers`; this module is the extraction loop.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np
from tqdm import tqdm

from kfcore.camera import Camera
from kfcore.keyframe_map import SimilarityWindow
from kfcore.mapping.continuity import CHECK_VERIFIED, ContinuityCheck, check_continuity
from kfcore.mapping.frames import as_gray_uint8, iter_indexed_frames, single_threaded_opencv
from kfcore.mapping.keyframe_selection import KeyframeSelection, select_next_keyframe
from kfcore.mapping.pair_score import PairScore
from kfcore.mapping.params import LinkCheckParams
from kfcore.mapping.executor import as_executor, check_workers
from kfcore.mapping.window_scorers import make_scorer
from kfcore.matching.params import MatchParams

__all__ = [
    "WindowStep",
    "KeyframeExtraction",
    "Cancelled",
    "iter_windows",
    "extract_keyframes",
]


class Cancelled(Exception):
    """A run stopped by its cancel flag.

    Raised by :func:`kfcore.mapping.build.build_map`; the one definition
    (the workbench imports it from :mod:`kfcore`).
    """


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
    check_workers(workers)


def iter_windows(source, camera: Camera, params=None, *, window: int = 50, ratio: float = 0.5,
                 workers: int = 1, min_keypoints: int | None = None,
                 link_check: LinkCheckParams = LinkCheckParams()) -> Iterator[WindowStep]:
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
    workers : int or Executor
        Processes computing the similarities of a window (1: this process), or
        an :class:`kfcore.mapping.executor.Executor` whose worker slots do
        (a Dask cluster's workers read the frames of an image folder themselves).
    min_keypoints : int, optional
        After a break, frames with fewer keypoints than this (flat or covered
        frames that can match nothing) are skipped before the next segment
        starts. Defaults to ``params.min_matches``.
    link_check : LinkCheckParams
        The continuity check (:mod:`kfcore.mapping.continuity`): the next
        keyframe is chosen only among the frames whose fit continues the path
        from the keyframe, so every link is verified by the frames it spans.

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
        camera.check_frame_size(img.shape[1], img.shape[0], name=f"frame {idx}")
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
    executor = as_executor(workers)
    try:
        scorer = make_scorer(camera, params, executor.__enter__(), source)
    except BaseException:
        executor.__exit__(None, None, None)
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
            continuity = check_continuity([s.relative_pose for s in scores], curve,
                                          params=link_check)
            sel = select_next_keyframe(np.where(continuity.continuous, curve, 0.0), ratio=ratio,
                                       window=window if exhausted else None)
            chosen = None if sel.offset is None else indices[sel.offset]
            win = SimilarityWindow(keyframe=k, frame_indices=np.array(indices, dtype=np.int64),
                                   similarity=curve, s_max=sel.s_max, chosen_frame=chosen,
                                   reason=sel.reason,
                                   continuous=continuity.continuous if link_check.enabled
                                   else None,
                                   check=_window_check(continuity, sel)
                                   if link_check.enabled else None)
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
        try:
            scorer.close()
        finally:
            executor.__exit__(None, None, None)
            threads.__exit__(None, None, None)


def _window_check(continuity: ContinuityCheck, sel) -> str | None:
    """The verification decision of a window, in words (stored with the map)."""
    left_out = continuity.n_discontinuous
    if sel.offset is not None:
        if not left_out:
            return CHECK_VERIFIED
        return (f"{CHECK_VERIFIED}; {left_out} discontinuous fit(s) left out, the first "
                f"{continuity.why_not(continuity.first_break)}")
    if left_out:
        return (f"not verified: no fit continues the path; the first of {left_out} "
                f"discontinuous fit(s) has a {continuity.why_not(continuity.first_break)}")
    if sel.is_break:
        return "not verified: no frame of the window matches the keyframe"
    return None


# ----------------------------------------------------------------------------- whole run
def _source_length(source) -> int | None:
    try:
        n = len(source)
    except TypeError:
        return None
    return int(n) if n is not None else None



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
    link_check : LinkCheckParams
        The continuity check the windows were verified with.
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
    link_check: LinkCheckParams = LinkCheckParams()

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
                      min_keypoints: int | None = None,
                      link_check: LinkCheckParams = LinkCheckParams()) -> KeyframeExtraction:
    """Run keyframe extraction over a whole frame source.

    Parameters
    ----------
    source, camera, params, window, ratio, workers, min_keypoints, link_check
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
        bar = tqdm(total=total, unit="frame", desc="keyframes", dynamic_ncols=True)
    frame_indices, images, segments, windows, scores, links = [], [], [], [], [], []
    cancelled = False
    read = 0
    pending_link = None      # the chosen score of the previous window: the next link
    gen = iter_windows(source, camera, params, window=window, ratio=ratio, workers=workers,
                       min_keypoints=min_keypoints, link_check=link_check)
    try:
        for step in gen:
            if frame_indices:
                links.append(pending_link if step.segment == segments[-1] else None)
            frame_indices.append(step.frame_index)
            images.append(step.image)
            segments.append(step.segment)
            windows.append(step.window)
            scores.append(step.scores)
            pending_link = step.chosen_score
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
        ratio=float(ratio), link_check=link_check)
