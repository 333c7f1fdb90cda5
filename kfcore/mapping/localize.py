"""Localization of single frames on a keyframe map (Fig. 11 of the paper).

Every frame is localized on its own, with no state from earlier frames (so a
kidnapped robot is found again on its first frame after landing):

1. the frame's features are computed once;
2. a *shortlist* of keyframes is chosen by a cheap global test (optional,
   see below), or every keyframe is compared;
3. the frame is matched with each compared keyframe (:func:`kfcore.match`,
   keyframe = A, frame = B); the keyframe with the highest similarity ``S``
   (eq. 23) wins;
4. below ``min_similarity`` the frame is *not localized*: no pose, never a
   guess. Otherwise its pose is the winner's global pose composed with the
   relative pose of the match (:func:`kfcore.camera.compose`).

Shortlist
---------
``shortlist=N`` compares only the ``N`` keyframes that receive the most votes
from the frame's ORB descriptors: each of the frame's (``vote_features``
strongest) descriptors votes once for every keyframe among its
``vote_neighbours`` nearest keyframe descriptors within ``vote_max_distance``
bits (one brute-force Hamming search against the stacked descriptors of the
keyframes, their ``vote_features`` strongest each). When the best ``S`` of the
shortlist is below ``min_similarity`` the remaining keyframes are compared
too, so the shortlist never turns a localizable frame into "not localized".
:func:`shortlist_recall` measures whether the shortlist ever drops the
keyframe the full comparison picks.

Staged comparison within the shortlist
--------------------------------------
1. The cheap stages of every shortlisted keyframe run first
   (:func:`kfcore.matching.match.align_match`: descriptor matches, ceiling points,
   rigid fit).
2. The keyframes are then taken in decreasing number of ceiling points (of
   the cheap figures, the best predictor of ``S``, so that a high ``S`` is
   found early). Each has an upper bound of its ``S``: before its overlap is
   extracted, the grid blocks that may lie inside the overlap; after it, the
   blocks to search (``N_k`` counts a subset of them and ``r <= 1``); during
   its subblock search, the blocks matched so far plus those left. As soon as
   the bound falls below the best ``S`` found, the keyframe cannot win and
   its remaining stages are skipped (its search is abandoned part-way). This
   is exact: the winner and its ``S`` are those of matching every
   shortlisted keyframe in full.
3. ``max_searches=M`` (the default, 3) also stops after ``M`` subblock
   searches (abandoned ones included) once the best ``S`` reaches
   ``min_similarity``: the winner is then the best of the ``M`` keyframes with
   the most ceiling points that were not ruled out, no longer always the best
   of the whole shortlist. On the demo buildings it picks the same keyframe
   as the exact comparison on about nine frames in ten, and the other times a
   keyframe whose pose differs by well under a centimetre (README, "Speed");
   ``max_searches=None`` keeps the exact best of the shortlist.

``skip_by_bound=False`` turns steps 2 and 3 off (every shortlisted keyframe is
matched in full); without a shortlist every keyframe is matched in full, the
reference the shortlist is measured against.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import multiprocessing as mp
import signal
from typing import Callable

import cv2
import numpy as np

from kfcore.camera import Camera, compose
from kfcore.keyframe_map import KeyframeMap
from kfcore.mapping.keyframes import as_gray_uint8, iter_indexed_frames, single_threaded_opencv

__all__ = [
    "DEFAULT_MIN_SIMILARITY",
    "FrameLocalization",
    "LocalizationRun",
    "Localizer",
    "localize_frames",
    "shortlist_recall",
    "ShortlistRecall",
    "params_of_map",
]

#: Default similarity below which a frame is "not localized" (S = N_k * r).
DEFAULT_MIN_SIMILARITY = 10.0


def params_of_map(kmap: KeyframeMap):
    """The :class:`kfcore.MatchParams` a map was built with (defaults if absent)."""
    from kfcore.matching.params import MatchParams

    data = (kmap.params or {}).get("match")
    return MatchParams.from_dict(dict(data)) if data else MatchParams()


@dataclass
class FrameLocalization:
    """The localization of one frame.

    Attributes
    ----------
    frame_index : int
    localized : bool
        ``S`` of the best keyframe >= the threshold.
    pose : numpy.ndarray or None
        Global ``(x, y, heading)`` (m, m, rad); ``None`` when not localized.
    keyframe : int or None
        Best keyframe (highest ``S``), also when below the threshold.
    similarity : float
        Its ``S`` (0 when nothing matched).
    relative_pose : numpy.ndarray or None
        Pose of the frame in the best keyframe's body frame.
    similarities : numpy.ndarray, (K,)
        ``S`` against every keyframe; NaN for keyframes not compared.
    compared : numpy.ndarray
        Indices of the keyframes compared (shortlist first), including the
        ``skipped`` ones (compared through their upper bound of ``S``).
    votes : numpy.ndarray or None
        Shortlist votes of every keyframe (None without a shortlist).
    reason : str or None
        Why not localized.
    fell_back : bool
        The shortlist was not enough and every keyframe was compared.
    match : MatchResult or None
        The full match with the best keyframe (only with ``keep_match=True``).
    skipped : numpy.ndarray or None
        Keyframes whose cheap stages ran but whose subblock search was skipped
        or abandoned because their upper bound of ``S`` fell below the best
        ``S`` already found (they cannot win), or because ``max_searches`` was
        reached; their ``similarities`` entry is NaN.
    upper_bounds : numpy.ndarray, (K,) or None
        The tightest bound of ``S`` known per keyframe (NaN where the cheap
        stages did not run; None when every compared keyframe was matched in
        full).
    n_searches : int
        Subblock searches run (completed or abandoned part-way).
    """

    frame_index: int
    localized: bool
    pose: np.ndarray | None
    keyframe: int | None
    similarity: float
    relative_pose: np.ndarray | None
    similarities: np.ndarray
    compared: np.ndarray
    votes: np.ndarray | None = None
    reason: str | None = None
    fell_back: bool = False
    match: object | None = None
    skipped: np.ndarray | None = None
    upper_bounds: np.ndarray | None = None
    n_searches: int = 0


class Localizer:
    """Localizes frames on one keyframe map.

    Parameters
    ----------
    kmap : KeyframeMap
    params : kfcore.MatchParams, optional
        Defaults to the parameters the map was built with.
    min_similarity : float
        Threshold on ``S`` below which a frame is not localized.
    shortlist : int or None
        Keyframes compared per frame (``None``: all).
    vote_features : int
        Strongest descriptors of each frame / keyframe used for the votes.
    vote_neighbours : int
        Nearest keyframe descriptors each frame descriptor votes for.
    vote_max_distance : int
        Largest Hamming distance (bits) of a vote.
    skip_by_bound : bool
        With the shortlist (without one every keyframe is matched in full):
        the staged comparison of the module docstring, which skips or abandons
        keyframes whose upper bound of ``S`` falls below the best ``S`` found.
        Exact: the winner and its ``S`` are those of matching every compared
        keyframe in full.
    max_searches : int or None
        With ``skip_by_bound``: at most this many subblock searches per frame
        once the best ``S`` reaches ``min_similarity`` (see the module
        docstring); None: no limit (the exact best of the shortlist).
    """

    def __init__(self, kmap: KeyframeMap, params=None, *,
                 min_similarity: float = DEFAULT_MIN_SIMILARITY, shortlist: int | None = 8,
                 vote_features: int = 128, vote_neighbours: int = 4,
                 vote_max_distance: int = 64, skip_by_bound: bool = True,
                 max_searches: int | None = 3):
        from kfcore.matching.features import compute_features

        if not isinstance(kmap, KeyframeMap):
            raise ValueError(f"Localizer needs a KeyframeMap, got {type(kmap).__name__}")
        kmap.validate()
        if not (isinstance(min_similarity, (int, float)) and math.isfinite(min_similarity)
                and min_similarity >= 0):
            raise ValueError(f"min_similarity must be a finite number >= 0, got {min_similarity!r}")
        if shortlist is not None and (isinstance(shortlist, bool)
                                      or not isinstance(shortlist, (int, np.integer))
                                      or shortlist < 1):
            raise ValueError(f"shortlist must be a positive integer or None, got {shortlist!r}")
        if max_searches is not None and (isinstance(max_searches, bool)
                                         or not isinstance(max_searches, (int, np.integer))
                                         or max_searches < 1):
            raise ValueError("max_searches must be a positive integer or None (no limit), "
                             f"got {max_searches!r}")
        for name, value in (("vote_features", vote_features),
                            ("vote_neighbours", vote_neighbours)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        self.kmap = kmap
        self.camera: Camera = kmap.camera
        self.params = params_of_map(kmap) if params is None else params
        self.min_similarity = float(min_similarity)
        self.vote_features = int(vote_features)
        self.vote_neighbours = int(vote_neighbours)
        self.vote_max_distance = int(vote_max_distance)
        self.skip_by_bound = bool(skip_by_bound)
        self.max_searches = None if max_searches is None else int(max_searches)
        with single_threaded_opencv():
            self.features = [compute_features(img, self.params) for img in kmap.images]
        k = len(kmap)
        self.shortlist = None if shortlist is None or shortlist >= k else int(shortlist)
        self._index_desc = None
        if self.shortlist is not None:
            if self.params.feature_type != "orb":
                raise ValueError("the descriptor-vote shortlist needs ORB features "
                                 f"(the map uses {self.params.feature_type}); use shortlist=None")
            descs, owners = [], []
            for i, f in enumerate(self.features):
                d = self._strongest(f)
                if d is not None:
                    descs.append(d)
                    owners.append(np.full(len(d), i, np.int32))
            if descs:
                self._index_desc = np.ascontiguousarray(np.vstack(descs))
                self._index_owner = np.concatenate(owners)
                self._matcher = cv2.BFMatcher(cv2.NORM_HAMMING)

    def __len__(self):
        return len(self.kmap)

    def _strongest(self, feats):
        n = len(feats)
        if n == 0 or feats.descriptors is None:
            return None
        if n <= self.vote_features:
            return feats.descriptors
        keep = np.argsort(-feats.response, kind="stable")[:self.vote_features]
        return feats.descriptors[np.sort(keep)]

    def votes(self, features) -> np.ndarray:
        """Shortlist votes of every keyframe for a frame's features."""
        k = len(self.kmap)
        votes = np.zeros(k, np.int64)
        if self._index_desc is None:
            return votes
        q = self._strongest(features)
        if q is None:
            return votes
        kn = min(self.vote_neighbours, len(self._index_desc))
        # the knnMatch search as arrays (cv2.batchDistance: same neighbours, same ties)
        dist, nidx = cv2.batchDistance(np.ascontiguousarray(q), self._index_desc, cv2.CV_32S,
                                       normType=cv2.NORM_HAMMING, K=kn)
        ok = (nidx >= 0) & (dist <= self.vote_max_distance)
        owner = np.where(ok, self._index_owner[np.maximum(nidx, 0)], -1)
        owner.sort(axis=1)
        # one vote per (descriptor, keyframe): the first of each run of equal owners
        first = np.ones(owner.shape, dtype=bool)
        first[:, 1:] = owner[:, 1:] != owner[:, :-1]
        first &= owner >= 0
        votes += np.bincount(owner[first], minlength=k)[:k]
        return votes

    def check_frame(self, image, *, name: str = "frame") -> np.ndarray:
        img = as_gray_uint8(image, name=name)
        if img.shape != (self.camera.height, self.camera.width):
            raise ValueError(f"{name} is {img.shape[1]}x{img.shape[0]} but the map's camera is "
                             f"{self.camera.width}x{self.camera.height}: these frames were not "
                             "taken with the camera of this map")
        return img

    def localize(self, image, *, frame_index: int = 0, features=None,
                 keep_match: bool = False, shortlist: bool = True) -> FrameLocalization:
        """Localize one frame (see the module docstring).

        Parameters
        ----------
        image : array_like
            The frame (gray or colour, the map camera's size).
        frame_index : int
            Recorded in the result.
        features : Features, optional
            Precomputed features of ``image``.
        keep_match : bool
            Keep the full :class:`MatchResult` with the best keyframe.
        shortlist : bool
            Use the shortlist (when the localizer has one).
        """
        with single_threaded_opencv():
            return self._localize(image, frame_index=frame_index, features=features,
                                  keep_match=keep_match, shortlist=shortlist)

    def _localize(self, image, *, frame_index, features, keep_match, shortlist):
        from kfcore.matching.features import compute_features
        from kfcore.matching.match import align_match, complete_match, match, prepare_overlap

        img = self.check_frame(image, name=f"frame {frame_index}")
        feats = compute_features(img, self.params) if features is None else features
        k = len(self.kmap)
        sims = np.full(k, np.nan)
        results = {}
        votes = None
        if shortlist and self.shortlist is not None:
            votes = self.votes(feats)
            order = np.argsort(-votes, kind="stable")
            first = order[:self.shortlist]
        else:
            order = np.arange(k)
            first = order

        bounds = np.full(k, np.nan)
        skipped: list[int] = []
        searches = [0]
        order_seen: list[int] = []
        # the bound is used with the shortlist only: without one, every keyframe is matched
        # in full (the reference the shortlist is measured against)
        use_bound = self.skip_by_bound and votes is not None

        def run(indices):
            if not use_bound:
                for i in indices:
                    res = match(self.kmap.images[i], img, self.camera, self.params,
                                features_a=self.features[i], features_b=feats)
                    searches[0] += res.blocks is not None
                    sims[i] = float(res.similarity)
                    results[int(i)] = res
                    order_seen.append(int(i))
                return
            # the cheap stages first (descriptor matches, ceiling points, rigid fit), then the
            # keyframes in decreasing number of ceiling points (the cheap figure that best
            # predicts S, so a high best S is found early); a keyframe whose upper bound of S
            # falls below the best S found cannot win: its overlap stage or its subblock
            # search is skipped, or abandoned part-way (complete_match's must_reach)
            aligned = []
            for i in indices:
                prep = align_match(None, None, self.camera, self.params,
                                   features_a=self.features[i], features_b=feats)
                aligned.append((int(i), prep))
            aligned.sort(key=lambda item: -item[1].result.n_ceiling_points)   # stable: votes
            searches_before = searches[0]          # the limit counts this run's searches
            for i, prep in aligned:
                best_so_far = np.nanmax(sims) if results else -np.inf
                if self.max_searches is not None \
                        and searches[0] - searches_before >= self.max_searches \
                        and best_so_far >= self.min_similarity:
                    skipped.append(i)
                    order_seen.append(i)
                    continue
                bounds[i] = prep.upper_bound            # before the overlap: blocks inside
                if bounds[i] * (1.0 + 1e-9) < best_so_far:
                    skipped.append(i)
                    order_seen.append(i)
                    continue
                prepare_overlap(prep)
                bounds[i] = prep.upper_bound            # blocks to search
                if bounds[i] * (1.0 + 1e-9) < best_so_far:
                    skipped.append(i)
                    order_seen.append(i)
                    continue
                res = complete_match(prep, must_reach=best_so_far if best_so_far > 0 else None)
                searches[0] += 1
                order_seen.append(i)
                if res is None:                         # abandoned: S < best_so_far
                    bounds[i] = prep.upper_bound
                    skipped.append(i)
                    continue
                sims[i] = float(res.similarity)
                results[i] = res

        run(first)
        fell_back = False
        if np.nanmax(sims) < self.min_similarity and len(first) < k:
            run(order[len(first):])
            fell_back = True
        compared = np.array(order_seen, dtype=np.int64)
        ub = bounds if use_bound else None
        best = int(np.nanargmax(sims))
        s = float(sims[best])
        res = results[best]
        rel = None if res.relative_pose is None else np.asarray(res.relative_pose, np.float64)
        if s >= self.min_similarity and s > 0 and rel is not None:
            pose = compose(self.kmap.poses[best], rel)
            return FrameLocalization(frame_index=int(frame_index), localized=True, pose=pose,
                                     keyframe=best, similarity=s, relative_pose=rel,
                                     similarities=sims, compared=compared, votes=votes,
                                     fell_back=fell_back, match=res if keep_match else None,
                                     skipped=np.array(skipped, np.int64), upper_bounds=ub,
                                 n_searches=searches[0])
        if s <= 0:
            reason = f"no keyframe matches (best: {res.reason or 'S = 0'})"
        else:
            reason = (f"best similarity S = {s:.1f} (keyframe {best}) is below the threshold "
                      f"{self.min_similarity:g}")
        return FrameLocalization(frame_index=int(frame_index), localized=False, pose=None,
                                 keyframe=best if s > 0 else None, similarity=s,
                                 relative_pose=rel, similarities=sims, compared=compared,
                                 votes=votes, reason=reason, fell_back=fell_back,
                                 match=res if keep_match else None,
                                 skipped=np.array(skipped, np.int64), upper_bounds=ub,
                                 n_searches=searches[0])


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

    def __len__(self):
        return int(self.frame_index.size)

    @property
    def share_localized(self) -> float:
        return float(self.localized.mean()) if len(self) else float("nan")

    def to_frame(self):
        """A pandas DataFrame, one row per frame (the ``--csv`` output)."""
        import pandas as pd

        return pd.DataFrame({
            "frame_index": self.frame_index, "timestamp": self.timestamp,
            "localized": self.localized.astype(int), "x": self.poses[:, 0],
            "y": self.poses[:, 1], "heading": self.poses[:, 2], "keyframe": self.keyframe,
            "similarity": self.similarity, "n_compared": self.n_compared,
            "fell_back": self.fell_back.astype(int),
            "reason": [r or "" for r in self.reasons],
        })

    def write_tum(self, path) -> None:
        """The localized frames as a TUM trajectory (not-localized frames are left out)."""
        from kfcore.evaluation.evaluate import write_tum

        m = self.localized
        write_tum(path, self.timestamp[m], self.poses[m])


# ----------------------------------------------------------------------------- many frames
_WORKER_LOCALIZER: Localizer | None = None


def _pool_init(localizer):  # pragma: no cover - child process
    global _WORKER_LOCALIZER
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)
    _WORKER_LOCALIZER = localizer


def _pool_localize(item):  # pragma: no cover - child process
    idx, img = item
    return _slim(_WORKER_LOCALIZER.localize(img, frame_index=idx))


def _slim(loc: FrameLocalization) -> FrameLocalization:
    loc.match = None
    return loc


def localize_frames(localizer: Localizer, source, *, timestamps=None, workers: int = 1,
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
    workers : int
        Processes (forked, each with a copy of the localizer). The result is
        the same as with one.
    progress, cancel, tqdm_bar
        ``progress(done, total)`` per frame; ``cancel.is_set()`` stops early
        (``cancelled=True``); a tqdm bar.

    Returns
    -------
    LocalizationRun
    """
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    try:
        total = len(source)
    except TypeError:
        total = None
    bar = None
    if tqdm_bar:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="frame", desc="localize", dynamic_ncols=True)

    def frames():
        for idx, img in iter_indexed_frames(source):
            yield idx, localizer.check_frame(img, name=f"frame {idx}")

    out: list[FrameLocalization] = []
    cancelled = False
    pool = None
    try:
        if workers == 1:
            it = (_slim(localizer.localize(img, frame_index=idx)) for idx, img in frames())
        else:
            pool = mp.get_context("fork").Pool(workers, initializer=_pool_init,
                                               initargs=(localizer,))
            it = pool.imap(_pool_localize, frames(), chunksize=4)
        for loc in it:
            out.append(loc)
            if bar is not None:
                bar.update(1)
            if progress is not None:
                progress(len(out), total)
            if cancel is not None and cancel.is_set():
                cancelled = True
                break
    finally:
        if pool is not None:
            pool.terminate()
            pool.join()
        if bar is not None:
            bar.close()
    if not out and not cancelled:
        raise ValueError("the frame source is empty: no frames to localize")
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
        cancelled=cancelled)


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
    processes); the frame counts as kept when the shortlist holds a keyframe
    whose ``S`` equals the full winner's (localized frames only).
    """
    import copy

    if localizer.shortlist is None:
        raise ValueError("this localizer has no shortlist (shortlist=None)")
    from kfcore.matching.features import compute_features

    items = [(i, img) for n, (i, img) in enumerate(iter_indexed_frames(source)) if n % every == 0]
    full = copy.copy(localizer)
    full.shortlist = None
    run = localize_frames(full, items, workers=workers, tqdm_bar=tqdm_bar)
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
