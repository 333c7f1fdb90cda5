"""Localizing a sequence of frames on a map: :class:`LocalizationRun`, :func:`localize_frames`
(each frame independently, on ``workers`` processes or an executor's workers
(:mod:`kfcore.mapping.executor`), same result for any number) and
:func:`shortlist_recall` (how often the vote shortlist keeps the full comparison's choice).

The per-frame work is :class:`kfcore.mapping.localize.Localizer`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
import math
from typing import Callable

import numpy as np
import pandas as pd
from tqdm import tqdm

from kfcore.io.tum import write_tum
from kfcore.mapping.executor import (Executor, FrameReference, as_executor, check_workers,
                                     frame_indices_of, frame_reference, select_frames)
from kfcore.mapping.frames import (check_frames_rectified, iter_indexed_frames,
                                   single_threaded_opencv)
from kfcore.mapping.localization_evidence import AMBIGUOUS, LOCALIZED, NOT_LOCALIZED
from kfcore.mapping.localize import FrameLocalization, Localizer
from kfcore.matching.features import compute_features

__all__ = ["LocalizationRun", "localize_frames", "run_from_localizations", "ShortlistRecall",
           "shortlist_recall"]


@dataclass
class LocalizationRun:
    """The localization of a sequence of frames (each independently).

    Attributes
    ----------
    frame_index : (N,) int64
    timestamp : (N,) float64
        Seconds (from the caller; defaults to the frame index).
    localized : (N,) bool
    poses : (N, 3) float64
        NaN rows where not localized.
    keyframe : (N,) int64
        Best keyframe (-1 when nothing matched).
    similarity : (N,) float64
        Its ``S``.
    similarities : (N, K) float64
        ``S`` against every keyframe (NaN: not compared).
    n_compared : (N,) int64
        Keyframes compared per frame (full matches plus those ruled out by the bound).
    n_searches : (N,) int64
        Subblock searches run per frame (completed or abandoned part-way).
    n_full_matches : (N,) int64
        Keyframes matched to the end per frame (compared minus skipped).
    fell_back : (N,) bool
        Shortlist was not enough and every keyframe was compared.
    reasons : list of str or None
    min_similarity : float
    cancelled : bool
        The run was stopped early (``cancel`` set).
    n_full_matches, n_searches : (N,) int64 or None
    localizer_settings : dict or None
        The :class:`kfcore.mapping.params.LocalizerParams` of the localizer
        (``to_dict``; None for a localizer without them, e.g. a baseline).
    status : (N,) str or None
        ``localized`` / ``ambiguous`` / ``not_localized`` per frame
        (:mod:`kfcore.mapping.localization_evidence`).
    guess_poses : (N, 3) float64 or None
        The best keyframe's placement, also for ambiguous frames (NaN where
        not localized).
    runner_up, runner_up_similarity, similarity_ratio : (N,) or None
        The best keyframe at a different place (-1: none), its ``S``, and that
        ``S`` over the best ``S``.
    n_ceiling_points : (N,) int64 or None
        Ceiling points of the best match.
    covariance : (N, 3, 3) float64 or None
        First-order covariance of ``guess_poses`` (NaN where unknown).
    hypotheses : (N,) int64 or None
        Tracking only (:func:`kfcore.mapping.tracking.track_frames`): pose
        hypotheses alive after the frame.
    resolved_by_track : (N,) bool or None
        Tracking only: the frame matched several places on its own and the
        path decided between them.
    global_search : (N,) bool or None
        Tracking only: the frame was compared with the whole map (start, lost,
        or the periodic check for other places).
    tracker_settings : dict or None
        Tracking only: the :class:`kfcore.mapping.params.TrackerParams`.
    """

    frame_index: np.ndarray
    timestamp: np.ndarray
    localized: np.ndarray
    poses: np.ndarray
    keyframe: np.ndarray
    similarity: np.ndarray
    similarities: np.ndarray
    n_compared: np.ndarray
    fell_back: np.ndarray
    reasons: list
    min_similarity: float
    cancelled: bool = False
    n_full_matches: np.ndarray | None = None
    n_searches: np.ndarray | None = None
    localizer_settings: dict | None = None
    status: np.ndarray | None = None
    guess_poses: np.ndarray | None = None
    runner_up: np.ndarray | None = None
    runner_up_similarity: np.ndarray | None = None
    similarity_ratio: np.ndarray | None = None
    n_ceiling_points: np.ndarray | None = None
    covariance: np.ndarray | None = None
    hypotheses: np.ndarray | None = None
    resolved_by_track: np.ndarray | None = None
    global_search: np.ndarray | None = None
    tracker_settings: dict | None = None

    def __len__(self):
        return int(self.frame_index.size)

    @property
    def share_localized(self) -> float:
        return float(self.localized.mean()) if len(self) else float("nan")

    @property
    def share_ambiguous(self) -> float:
        if not len(self) or self.status is None:
            return float("nan") if not len(self) else 0.0
        return float((self.status == AMBIGUOUS).mean())

    def _emitted(self, emit_ambiguous: bool) -> tuple[np.ndarray, np.ndarray]:
        """Which frames get a pose, and the poses: the localized ones (and the ambiguous
        frames' best guesses with ``emit_ambiguous``)."""
        mask = self.localized.copy()
        poses = self.poses.copy()
        if emit_ambiguous and self.status is not None and self.guess_poses is not None:
            amb = self.status == AMBIGUOUS
            mask |= amb
            poses[amb] = self.guess_poses[amb]
        return mask, poses

    def to_frame(self, *, emit_ambiguous: bool = False):
        """A pandas DataFrame, one row per frame (the ``--csv`` output).

        ``x, y, heading`` are the pose written to the TUM file (NaN when none:
        not localized, or ambiguous without ``emit_ambiguous``); ``status`` and
        the evidence columns say how far to trust it.
        """
        n = len(self)
        mask, poses = self._emitted(emit_ambiguous)
        status = self.status if self.status is not None else np.where(
            self.localized, LOCALIZED, NOT_LOCALIZED)
        cov = self.covariance if self.covariance is not None else np.full((n, 3, 3), np.nan)

        def col(values, fill):
            return values if values is not None else np.full(n, fill)

        tracking = {} if self.hypotheses is None else {
            "hypotheses": self.hypotheses,
            "resolved_by_track": col(self.resolved_by_track, False).astype(int),
            "global_search": col(self.global_search, False).astype(int)}
        return pd.DataFrame({
            "frame_index": self.frame_index, "timestamp": self.timestamp,
            "localized": self.localized.astype(int),
            "x": np.where(mask, poses[:, 0], np.nan), "y": np.where(mask, poses[:, 1], np.nan),
            "heading": np.where(mask, poses[:, 2], np.nan), "status": status,
            "keyframe": self.keyframe,
            "similarity": self.similarity, "runner_up": col(self.runner_up, -1),
            "runner_up_similarity": col(self.runner_up_similarity, 0.0),
            "similarity_ratio": col(self.similarity_ratio, 0.0),
            "n_ceiling_points": col(self.n_ceiling_points, 0),
            "sigma_x_m": np.sqrt(cov[:, 0, 0]), "sigma_y_m": np.sqrt(cov[:, 1, 1]),
            "sigma_heading_deg": np.degrees(np.sqrt(cov[:, 2, 2])),
            "n_compared": self.n_compared, "fell_back": self.fell_back.astype(int),
            "reason": [r or "" for r in self.reasons], **tracking,
        })

    def write_tum(self, path, *, emit_ambiguous: bool = False) -> None:
        """The localized frames as a TUM trajectory (not-localized frames are left out; ambiguous
        ones too, unless ``emit_ambiguous``: then their best guess, flagged in the CSV)."""
        mask, poses = self._emitted(emit_ambiguous)
        write_tum(path, self.timestamp[mask], poses[mask])


# ----------------------------------------------------------------------------- many frames
def _localize_item(localizer: Localizer, item) -> FrameLocalization:
    """One frame's localization, where the executor runs it (``item``: index and image or file)."""
    idx, frame = item
    if isinstance(frame, FrameReference):
        frame = localizer.check_frame(frame.read(idx), name=f"frame {idx}")
    return _slim(localizer.localize(frame, frame_index=idx))


def _slim(loc: FrameLocalization) -> FrameLocalization:
    loc.match = None
    return loc


def _items(localizer, source, executor):
    """``(index, image)`` pairs, or ``(index, FrameReference)`` for workers that read the files."""
    if executor.distributed:
        ref = frame_reference(source)
        if ref is None:
            raise ValueError("a Dask scheduler's workers read the frames from files: give an "
                             "image folder (the frames of a video or in memory cannot be sent)")
        return ((i, ref) for i in frame_indices_of(source))
    return ((idx, localizer.check_frame(img, name=f"frame {idx}"))
            for idx, img in iter_indexed_frames(source))


def localize_frames(localizer: Localizer, source, *, timestamps=None, workers=1,
                    progress: Callable[[int, int | None], None] | None = None, cancel=None,
                    tqdm_bar: bool = False) -> LocalizationRun:
    """Localize every frame of a source independently.

    Parameters
    ----------
    localizer : Localizer
    source
        Frames (see :func:`kfcore.mapping.keyframes.iter_indexed_frames`), streamed.
    timestamps : callable or mapping or None
        Timestamp of a frame index (``timestamps[idx]`` / ``timestamps(idx)``);
        default: the frame index.
    workers : int or Executor
        Processes (forked, each with a copy of the localizer), or an
        :class:`kfcore.mapping.executor.Executor` (a Dask cluster's workers
        read the frames of an image folder themselves). The result is the
        same as with one.
    progress, cancel, tqdm_bar
        ``progress(done, total)`` per frame; ``cancel.is_set()`` stops early
        (``cancelled=True``; pending tasks are cancelled); a tqdm bar.

    Returns
    -------
    LocalizationRun
    """
    check_workers(workers)
    check_frames_rectified(source, localizer.kmap.camera, what="localize_frames")
    try:
        total = len(source)
    except TypeError:
        total = None
    bar = None
    if tqdm_bar:
        bar = tqdm(total=total, unit="frame", desc="localize", dynamic_ncols=True)

    out: list[FrameLocalization] = []
    cancelled = False
    try:
        with as_executor(workers) as executor:
            items = _items(localizer, source, executor)
            results = executor.map(_localize_item, items, shared=localizer, chunksize=4)
            try:
                for loc in results:
                    out.append(loc)
                    if bar is not None:
                        bar.update(1)
                    if progress is not None:
                        progress(len(out), total)
                    if cancel is not None and cancel.is_set():
                        cancelled = True
                        break
            finally:
                results.close()          # cancels what is still pending
    finally:
        if bar is not None:
            bar.close()
    if not out and not cancelled:
        raise ValueError("the frame source is empty: no frames to localize")
    return run_from_localizations(out, localizer, timestamps=timestamps, cancelled=cancelled)


def run_from_localizations(out: list, localizer, *, timestamps=None,
                           cancelled: bool = False) -> LocalizationRun:
    """A :class:`LocalizationRun` of per-frame :class:`FrameLocalization` results, in order.

    ``timestamps`` as in :func:`localize_frames`; ``localizer`` gives the map
    size, the threshold and the settings recorded.
    """
    settings = getattr(localizer, "settings", None)
    k = len(localizer.kmap)
    idx = np.array([l.frame_index for l in out], dtype=np.int64)
    if timestamps is None:
        ts = idx.astype(np.float64)
    elif callable(timestamps):
        ts = np.array([float(timestamps(int(i))) for i in idx])
    else:
        try:
            ts = np.array([float(timestamps[int(i)]) for i in idx])
        except (KeyError, IndexError):
            raise ValueError("the timestamps given do not cover every frame "
                             f"({len(idx)} frames, last index {int(idx[-1])})") from None
    poses = np.full((len(out), 3), np.nan)
    for j, l in enumerate(out):
        if l.localized:
            poses[j] = l.pose
    return LocalizationRun(
        frame_index=idx, timestamp=ts,
        localized=np.array([l.localized for l in out], dtype=bool),
        poses=poses,
        keyframe=np.array([-1 if l.keyframe is None else l.keyframe for l in out], np.int64),
        similarity=np.array([l.similarity for l in out], np.float64),
        similarities=np.stack([l.similarities for l in out]) if out else np.zeros((0, k)),
        n_compared=np.array([l.compared.size for l in out], np.int64),
        n_searches=np.array([l.n_searches for l in out], np.int64),
        n_full_matches=np.array([l.compared.size - (0 if l.skipped is None else l.skipped.size)
                                 for l in out], np.int64),
        fell_back=np.array([l.fell_back for l in out], dtype=bool),
        reasons=[l.reason for l in out], min_similarity=localizer.min_similarity,
        cancelled=cancelled,
        localizer_settings=None if settings is None else settings.to_dict(),
        status=np.array([l.status for l in out], dtype=object),
        guess_poses=np.array([np.full(3, np.nan) if l.guess_pose is None else l.guess_pose
                              for l in out], np.float64).reshape(-1, 3),
        runner_up=np.array([-1 if l.runner_up is None else l.runner_up for l in out], np.int64),
        runner_up_similarity=np.array([l.runner_up_similarity for l in out], np.float64),
        similarity_ratio=np.array([l.similarity_ratio for l in out], np.float64),
        n_ceiling_points=np.array([l.n_ceiling_points for l in out], np.int64),
        covariance=np.array([np.full((3, 3), np.nan) if l.covariance is None else l.covariance
                             for l in out], np.float64).reshape(-1, 3, 3))


@dataclass
class ShortlistRecall:
    """Does the shortlist keep the keyframe the full comparison picks?

    Attributes
    ----------
    n_frames : int
        Frames checked (those the full comparison localizes).
    n_kept : int
        Frames whose full-comparison winner is in the shortlist (or whose
        shortlisted winner has the same ``S``).
    misses : list of (frame_index, full_best, shortlisted_best)
    shortlist : int
    rank_of_best : numpy.ndarray
        Rank (0 = most votes) of the full winner among the votes, per frame.
    n_same_choice : int or None
        Frames on which the localizer as configured (shortlist, bounds,
        ``max_searches``) picks the full comparison's keyframe with the same
        ``S`` and the same pose.
    pose_difference_m : numpy.ndarray or None
        Per frame checked, the distance between the position the localizer
        as configured gives and the full comparison's (NaN where the
        configured localizer does not localize the frame).
    """

    n_frames: int
    n_kept: int
    misses: list
    shortlist: int
    rank_of_best: np.ndarray
    n_same_choice: int | None = None
    pose_difference_m: np.ndarray | None = None

    @property
    def recall(self) -> float:
        return self.n_kept / self.n_frames if self.n_frames else float("nan")


def shortlist_recall(localizer: Localizer, source, *, every: int = 1, workers: int = 1,
                     tqdm_bar: bool = False) -> ShortlistRecall:
    """Compare the shortlist against the full comparison on frames of a source.

    For every ``every``-th frame, all keyframes are matched (``workers``
    processes or an executor, as in :func:`localize_frames`); the frame counts as kept when the shortlist holds a keyframe
    whose ``S`` equals the full winner's (localized frames only).
    """
    if localizer.shortlist is None:
        raise ValueError("this localizer has no shortlist (shortlist=None)")
    items = [(i, img) for n, (i, img) in enumerate(iter_indexed_frames(source)) if n % every == 0]
    full = copy.copy(localizer)
    full.shortlist = None
    full.settings = localizer.settings.replace(shortlist=None)
    by_file = isinstance(workers, Executor) and workers.distributed   # workers read the files
    run = localize_frames(full, select_frames(source, [i for i, _ in items]) if by_file else items,
                          workers=workers, tqdm_bar=tqdm_bar)
    kept, misses, ranks, same, diffs = 0, [], [], 0, []
    for j, (idx, img) in enumerate(items):
        if not run.localized[j]:
            continue
        sims = run.similarities[j]
        best = float(run.similarity[j])
        with single_threaded_opencv():
            feats = compute_features(localizer.check_frame(img), localizer.params)
            votes = localizer.votes(feats)
            fast = localizer.localize(img, frame_index=idx, features=feats)
        same += int(fast.localized and fast.similarity == best
                    and np.array_equal(fast.pose, run.poses[j]))
        diffs.append(float(np.hypot(*(fast.pose[:2] - run.poses[j, :2])))
                     if fast.localized else math.nan)
        order = np.argsort(-votes, kind="stable")
        rank = int(np.flatnonzero(sims[order] >= best)[0])
        ranks.append(rank)
        if rank < localizer.shortlist:
            kept += 1
        else:
            short = order[:localizer.shortlist]
            misses.append((int(idx), int(run.keyframe[j]), int(short[np.nanargmax(sims[short])])))
    return ShortlistRecall(n_frames=len(ranks), n_kept=kept, misses=misses,
                           shortlist=localizer.shortlist, rank_of_best=np.array(ranks, np.int64),
                           n_same_choice=same, pose_difference_m=np.array(diffs, np.float64))
