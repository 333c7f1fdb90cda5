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
bits (one Hamming nearest-neighbour search against the stacked descriptors of
the keyframes, their ``vote_features`` strongest each, in the ``retrieval``
index of :mod:`kfcore.mapping.retrieval`: exhaustive by default). When the best ``S`` of the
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

These settings are one :class:`kfcore.mapping.params.LocalizerParams`; a
:class:`LocalizationRun` records the one it was made with.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from kfcore.camera import Camera, compose
from kfcore.keyframe_map import KeyframeMap
from kfcore.mapping.frames import as_gray_uint8, single_threaded_opencv
from kfcore.mapping.localization_evidence import (AMBIGUOUS, LOCALIZED, NOT_LOCALIZED,
                                                  STATUSES, different_place, global_covariance,
                                                  relative_pose_covariance)
from kfcore.mapping.params import LocalizerParams
from kfcore.mapping.retrieval import VoteIndex
from kfcore.matching.batch_matches import match_features_many
from kfcore.matching.features import compute_features
from kfcore.matching.match import align_match, complete_match, match, prepare_overlap
from kfcore.matching.params import MatchParams

__all__ = ["FrameLocalization", "Localizer", "params_of_map", "keyframe_scale_of_map"]

#: The fields of LocalizerParams, also accepted as keywords by Localizer.
_SETTING_NAMES = tuple(f.name for f in fields(LocalizerParams))


def keyframe_scale_of_map(kmap: KeyframeMap) -> np.ndarray | None:
    """The metric scale of every keyframe of a map built with wheel odometry (None otherwise)."""
    scale = ((kmap.provenance or {}).get("odometry") or {}).get("keyframe_scale")
    if scale is None:
        return None
    scale = np.asarray(scale, np.float64)
    if scale.shape != (len(kmap),) or not np.isfinite(scale).all() or (scale <= 0).any():
        raise ValueError(f"the map's provenance odometry keyframe_scale must be {len(kmap)} "
                         "positive numbers, one per keyframe")
    return scale


def params_of_map(kmap: KeyframeMap):
    """The :class:`kfcore.MatchParams` a map was built with (defaults if absent)."""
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
    status : str
        ``"localized"``, ``"ambiguous"`` or ``"not_localized"``
        (:mod:`kfcore.mapping.localization_evidence`); ``localized`` is
        ``status == "localized"``.
    guess_pose : numpy.ndarray or None
        The best keyframe's placement of the frame, also when it is ambiguous
        (``pose`` is None then); None when not localized.
    runner_up : int or None
        The keyframe with the highest ``S`` among those that place the frame
        at a different place (None when none matched).
    runner_up_similarity : float
        Its ``S`` (0 when none; a lower bound when its search stopped once it
        reached ``ambiguity_ratio`` of the best).
    runner_up_pose : numpy.ndarray or None
        Where it places the frame.
    similarity_ratio : float
        ``runner_up_similarity / similarity`` (0 when no other place matched).
    n_ceiling_points : int
        Ceiling points of the best match.
    covariance : numpy.ndarray, (3, 3) or None
        First-order covariance of ``guess_pose`` (m^2, rad^2) from the rigid
        fit's ceiling points, in the map frame; the keyframe's own
        uncertainty is not included.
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
    status: str | None = None
    guess_pose: np.ndarray | None = None
    runner_up: int | None = None
    runner_up_similarity: float = 0.0
    runner_up_pose: np.ndarray | None = None
    similarity_ratio: float = 0.0
    n_ceiling_points: int = 0
    covariance: np.ndarray | None = None

    def __post_init__(self):
        if self.status is None:     # a localizer without the place check (e.g. a baseline)
            self.status = LOCALIZED if self.localized else NOT_LOCALIZED
        if self.status not in STATUSES:
            raise ValueError(f"FrameLocalization.status must be one of {STATUSES}, "
                             f"got {self.status!r}")
        if self.guess_pose is None and self.localized:
            self.guess_pose = self.pose


class Localizer:
    """Localizes frames on one keyframe map.

    Parameters
    ----------
    kmap : KeyframeMap
    params : kfcore.MatchParams, optional
        Defaults to the parameters the map was built with.
    settings : LocalizerParams
        Threshold, shortlist, votes, staged comparison and search limit (see
        :class:`kfcore.mapping.params.LocalizerParams` and the module docstring).
    **overrides
        Fields of :class:`LocalizerParams` (``min_similarity``, ``shortlist``,
        ``vote_features``, ``vote_neighbours``, ``vote_max_distance``,
        ``retrieval``, ``skip_by_bound``, ``max_searches``) given as keywords replace those of
        ``settings``: ``Localizer(kmap, shortlist=None)`` is
        ``Localizer(kmap, settings=LocalizerParams(shortlist=None))``.

    Attributes
    ----------
    settings : LocalizerParams
        The settings in use; ``min_similarity``, ``vote_features``,
        ``vote_neighbours``, ``vote_max_distance``, ``skip_by_bound`` and
        ``max_searches`` read them.
    shortlist : int or None
        The shortlist in effect: ``settings.shortlist``, or None when that
        holds every keyframe of the map.
    """

    def __init__(self, kmap: KeyframeMap, params=None, *,
                 settings: LocalizerParams = LocalizerParams(), **overrides):
        if not isinstance(kmap, KeyframeMap):
            raise ValueError(f"Localizer needs a KeyframeMap, got {type(kmap).__name__}")
        if not isinstance(settings, LocalizerParams):
            raise ValueError(f"settings must be a LocalizerParams, got {type(settings).__name__}")
        unknown = sorted(set(overrides) - set(_SETTING_NAMES))
        if unknown:
            raise TypeError("Localizer() got unexpected keyword argument(s): "
                            f"{', '.join(unknown)}")
        kmap.validate()
        self.settings = settings.replace(**overrides) if overrides else settings
        self.kmap = kmap
        self.keyframe_scale = keyframe_scale_of_map(kmap)
        self.camera: Camera = kmap.camera
        self.params = params_of_map(kmap) if params is None else params
        with single_threaded_opencv():
            self.features = [compute_features(img, self.params) for img in kmap.images]
        k = len(kmap)
        shortlist = self.settings.shortlist
        self.shortlist = None if shortlist is None or shortlist >= k else shortlist
        self._index_desc = None
        self._vote_index = None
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
                self._vote_index = VoteIndex(self._index_desc, self._index_owner, k,
                                             method=self.settings.retrieval)

    # the settings, read where the localization uses them
    @property
    def min_similarity(self) -> float:
        return self.settings.min_similarity

    @property
    def vote_features(self) -> int:
        return self.settings.vote_features

    @property
    def vote_neighbours(self) -> int:
        return self.settings.vote_neighbours

    @property
    def vote_max_distance(self) -> int:
        return self.settings.vote_max_distance

    @property
    def skip_by_bound(self) -> bool:
        return self.settings.skip_by_bound

    @property
    def max_searches(self) -> int | None:
        return self.settings.max_searches

    def __len__(self):
        return len(self.kmap)

    def place_of(self, keyframe: int, relative_pose) -> np.ndarray:
        """Where keyframe ``keyframe``'s match puts the frame: its pose composed with the
        relative pose, whose translation is scaled by the keyframe's metric scale (a map
        built with wheel odometry measures one per place; 1 otherwise)."""
        rel = np.asarray(relative_pose, np.float64)
        if self.keyframe_scale is not None:
            rel = rel.copy()
            rel[:2] *= self.keyframe_scale[int(keyframe)]
        return compose(self.kmap.poses[int(keyframe)], rel)

    def _strongest(self, feats):
        n = len(feats)
        if n == 0 or feats.descriptors is None:
            return None
        if n <= self.vote_features:
            return feats.descriptors
        keep = np.argsort(-feats.response, kind="stable")[:self.vote_features]
        return feats.descriptors[np.sort(keep)]

    def votes(self, features) -> np.ndarray:
        """Shortlist votes of every keyframe for a frame's features.

        Each of the frame's ``vote_features`` strongest descriptors votes once
        for every keyframe among its ``vote_neighbours`` nearest keyframe
        descriptors within ``vote_max_distance`` bits, found by the
        ``settings.retrieval`` index (:class:`kfcore.mapping.retrieval.VoteIndex`).
        """
        k = len(self.kmap)
        if self._vote_index is None:
            return np.zeros(k, np.int64)
        q = self._strongest(features)
        if q is None:
            return np.zeros(k, np.int64)
        return self._vote_index.votes(q, neighbours=self.vote_neighbours,
                                      max_distance=self.vote_max_distance)

    def check_frame(self, image, *, name: str = "frame") -> np.ndarray:
        img = as_gray_uint8(image, name=name)
        self.camera.check_frame_size(img.shape[1], img.shape[0], name=name,
                                     whose="the map's camera")
        return img

    def localize(self, image, *, frame_index: int = 0, features=None,
                 keep_match: bool = False, shortlist: bool = True,
                 candidates=None) -> FrameLocalization:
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
        candidates : sequence of int, optional
            Compare only these keyframes (in this order, staged as a shortlist;
            no votes, no fall-back to the other keyframes): a tracker that knows
            roughly where the frame is (:mod:`kfcore.mapping.tracking`). The
            ambiguity check then sees only these keyframes too.
        """
        if candidates is not None:
            candidates = self._check_candidates(candidates)
        with single_threaded_opencv():
            return self._localize(image, frame_index=frame_index, features=features,
                                  keep_match=keep_match, shortlist=shortlist,
                                  candidates=candidates)

    def _check_candidates(self, candidates) -> np.ndarray:
        """The ``candidates`` of :meth:`localize` as unique keyframe indices (one-line errors)."""
        try:
            arr = np.asarray(candidates)
        except (TypeError, ValueError):
            arr = np.asarray([None])
        if arr.ndim != 1 or arr.size == 0 or not (np.issubdtype(arr.dtype, np.integer)
                                                  and arr.dtype != np.bool_):
            raise ValueError("candidates must be a non-empty sequence of keyframe indices, "
                             f"got {candidates!r}")
        k = len(self.kmap)
        if arr.min() < 0 or arr.max() >= k:
            raise ValueError(f"candidates must be keyframe indices 0..{k - 1} of this map, "
                             f"got {int(arr.min()) if arr.min() < 0 else int(arr.max())}")
        if np.unique(arr).size != arr.size:
            raise ValueError("candidates must not repeat a keyframe")
        return arr.astype(np.int64)

    def _localize(self, image, *, frame_index, features, keep_match, shortlist,
                  candidates=None):
        img = self.check_frame(image, name=f"frame {frame_index}")
        feats = compute_features(img, self.params) if features is None else features
        k = len(self.kmap)
        sims = np.full(k, np.nan)
        results = {}
        votes = None
        if candidates is not None:
            order = candidates
            first = order
        elif shortlist and self.shortlist is not None:
            votes = self.votes(feats)
            order = np.argsort(-votes, kind="stable")
            first = order[:self.shortlist]
        else:
            order = np.arange(k)
            first = order

        bounds = np.full(k, np.nan)
        preps = {}
        skipped: list[int] = []
        searches = [0]
        order_seen: list[int] = []
        # the bound is used with the shortlist only: without one, every keyframe is matched
        # in full (the reference the shortlist is measured against)
        use_bound = self.skip_by_bound and (votes is not None or candidates is not None)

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
            # the descriptor matches of every keyframe with the frame in one search (the
            # same matches as pair by pair: kfcore.matching.batch_matches)
            many = match_features_many([self.features[i] for i in indices], feats, self.params)
            for i, fm in zip(indices, many):
                prep = align_match(None, None, self.camera, self.params,
                                   features_a=self.features[i], features_b=feats, matches=fm)
                aligned.append((int(i), prep))
                preps[int(i)] = prep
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
        if np.nanmax(sims) < self.min_similarity and len(first) < k and candidates is None:
            run(order[len(first):])
            fell_back = True
        best = int(np.nanargmax(sims))
        s = float(sims[best])
        res = results[best]
        rel = None if res.relative_pose is None else np.asarray(res.relative_pose, np.float64)
        reached = s >= self.min_similarity and s > 0 and rel is not None
        guess = self.place_of(best, rel) if reached else None
        other = (self._other_place(best, s, guess, img, feats, sims, results, preps, order_seen,
                                   skipped, bounds, searches)
                 if reached and self.settings.ambiguity_ratio is not None else None)
        compared = np.array(order_seen, dtype=np.int64)
        ub = bounds if use_bound else None
        evidence = dict(n_ceiling_points=int(res.n_ceiling_points))
        if other is not None:
            evidence.update(runner_up=other[0], runner_up_similarity=other[1],
                            runner_up_pose=other[2], similarity_ratio=other[1] / s)
        common = dict(frame_index=int(frame_index), similarity=s, relative_pose=rel,
                      similarities=sims, compared=compared, votes=votes, fell_back=fell_back,
                      match=res if keep_match else None, skipped=np.array(sorted(set(skipped)),
                                                                          np.int64),
                      upper_bounds=ub, n_searches=searches[0], **evidence)
        if reached:
            cov = global_covariance(relative_pose_covariance(res), self.kmap.poses[best])
            ambiguous = other is not None and other[1] >= self.settings.ambiguity_ratio * s
            if ambiguous:
                reason = (f"ambiguous: keyframe {other[0]} places the frame elsewhere with "
                          f"S = {other[1]:.1f}, {other[1] / s:.2f} of the best S = {s:.1f} "
                          f"(keyframe {best})")
                return FrameLocalization(localized=False, pose=None, keyframe=best, reason=reason,
                                         status=AMBIGUOUS, guess_pose=guess, covariance=cov,
                                         **common)
            return FrameLocalization(localized=True, pose=guess, keyframe=best, status=LOCALIZED,
                                     guess_pose=guess, covariance=cov, **common)
        if s <= 0:
            reason = f"no keyframe matches (best: {res.reason or 'S = 0'})"
        else:
            reason = (f"best similarity S = {s:.1f} (keyframe {best}) is below the threshold "
                      f"{self.min_similarity:g}")
        return FrameLocalization(localized=False, pose=None, keyframe=best if s > 0 else None,
                                 reason=reason, status=NOT_LOCALIZED, **common)

    def _other_place(self, best, s_best, guess, img, feats, sims, results, preps, order_seen,
                     skipped, bounds, searches):
        """The best keyframe that places the frame at a different place than ``guess``.

        Every compared keyframe whose own fit places the frame farther than the
        place separation from ``guess`` is a candidate; one whose ``S`` is not
        known yet (skipped or abandoned: it could not beat the best) is searched
        until its ``S`` is known to be below ``ambiguity_ratio`` of the best.

        Returns
        -------
        (keyframe, S, pose) or None
        """
        need = self.settings.ambiguity_ratio * s_best
        sep = dict(separation_m=self.settings.place_separation_m,
                   separation_deg=self.settings.place_separation_deg)
        found = None
        for i in dict.fromkeys(order_seen):
            if i == best:
                continue
            if i in results:
                res_i = results[i]
            elif i in preps:
                res_i = preps[i].result
            else:
                continue
            if res_i.relative_pose is None:
                continue
            place = self.place_of(i, res_i.relative_pose)
            if not different_place(place, guess, **sep):
                continue
            if i not in results:
                prep = preps[i]
                if prep.upper_bound * (1.0 + 1e-9) < max(need, found[1] if found else 0.0):
                    continue
                prepare_overlap(prep)
                bounds[i] = prep.upper_bound
                if prep.upper_bound * (1.0 + 1e-9) < max(need, found[1] if found else 0.0):
                    continue
                done = complete_match(prep, must_reach=max(need, found[1] if found else 0.0))
                searches[0] += 1
                if done is None:
                    bounds[i] = prep.upper_bound
                    continue
                results[i] = done
                sims[i] = float(done.similarity)
                if i in skipped:
                    skipped.remove(i)
                if done.relative_pose is None:
                    continue
                place = self.place_of(i, done.relative_pose)
                if not different_place(place, guess, **sep):
                    continue
            s_i = float(sims[i])
            if s_i > 0 and (found is None or s_i > found[1]):
                found = (int(i), s_i, place)
        return found
