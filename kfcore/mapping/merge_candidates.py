"""Where two keyframe maps overlap, from their images alone: prefilter, retrieval, verification, consensus.

The stages of :func:`kfcore.mapping.merge.merge_maps` that look at images
(seed 001, Hajjdiab & Laganiere: a cheap screen of overlap first, then
verification and registration):

1. **Prefilter** -- :func:`keyframe_histograms` / :func:`histogram_distances`:
   each keyframe of the map to place keeps the ``prefilter_keep`` keyframes of
   the placed maps whose gray-level histograms are nearest (Bhattacharyya
   distance), seed 001's colour-histogram comparison on gray images.
2. **Retrieval** -- :func:`candidate_pairs`: among those, the ``max_retrieved``
   its strongest ORB descriptors vote for most
   (:class:`kfcore.mapping.retrieval.VoteIndex`, the localizer's shortlist votes).
3. **Verification** -- :func:`verify_pairs`: the full match of the pair
   (:func:`kfcore.matching.match.match`); a pair is *verified* when its
   similarity ``S`` reaches the localization threshold and its rigid fit has
   the pose graph's ``min_points`` ceiling points.
4. **Consensus** -- :func:`find_placement`: every verified pair says where
   the map to place lies in the merged frame (an SE(2) transform); a placement
   is accepted only when ``min_agreeing_pairs`` pairs of *different*
   neighbouring keyframes agree on it (ORB-SLAM3 confirms a merge in three
   neighbours); of the confirmed placements the one with the largest summed
   ``S`` wins, unless another one elsewhere reaches ``ambiguity_ratio`` of it
   (identical rooms).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np

from kfcore.camera import compose, relative, wrap_angle
from kfcore.mapping.retrieval import VoteIndex
from kfcore.matching.features import compute_features
from kfcore.matching.match import match

__all__ = ["keyframe_histograms", "histogram_distances", "CandidatePair", "CrossPair",
           "candidate_pairs", "verify_pairs", "placement_of_pair", "placement_difference",
           "Placement", "find_placement", "features_cache", "VOTE_FEATURES", "VOTE_NEIGHBOURS",
           "VOTE_MAX_DISTANCE"]

#: Strongest descriptors per keyframe and Hamming limits of the retrieval votes (the pose graph's).
VOTE_FEATURES, VOTE_NEIGHBOURS, VOTE_MAX_DISTANCE = 128, 4, 64


def keyframe_histograms(images, bins: int) -> np.ndarray:
    """``(K, bins)`` float64: the normalised gray-level histogram of every keyframe image."""
    images = np.asarray(images)
    out = np.empty((len(images), bins), np.float64)
    for n, img in enumerate(images):
        h = cv2.calcHist([np.ascontiguousarray(img)], [0], None, [bins], [0, 256]).reshape(-1)
        out[n] = h / max(float(h.sum()), 1.0)
    return out


def histogram_distances(a, b) -> np.ndarray:
    """Bhattacharyya distances ``(len(a), len(b))`` between normalised histograms (0 = same)."""
    bc = np.sqrt(np.asarray(a, np.float64))[:, None, :] * np.sqrt(np.asarray(b, np.float64))[None]
    return np.sqrt(np.clip(1.0 - bc.sum(axis=2), 0.0, None))


@dataclass(frozen=True)
class CandidatePair:
    """A keyframe pair the prefilter and the retrieval chose for verification.

    ``a`` is a keyframe of a placed map, ``b`` one of the map to place, both
    ``(map index, keyframe index in that map)``; ``histogram_distance`` and
    ``votes`` are what chose it.
    """

    a: tuple
    b: tuple
    histogram_distance: float
    votes: int


@dataclass
class CrossPair:
    """A verified (or rejected) match between keyframes of two maps.

    Attributes
    ----------
    a, b : tuple of int
        ``(map index, keyframe index)`` of the placed keyframe and of the
        keyframe of the map to place.
    similarity : float
        ``S`` of the match (0 without a fit).
    n_points : int
        Ceiling points of the rigid fit.
    residual_px : float
        Its RMS residual.
    relative_pose : numpy.ndarray or None
        Pose of ``b`` in ``a``'s body frame (None without a fit).
    verified : bool
        ``S`` and the points reach the thresholds.
    note : str
        Why it was rejected, or how it was used.
    placement : numpy.ndarray or None
        The SE(2) transform from ``b``'s map frame into the merged frame that
        this pair implies (:func:`placement_of_pair`).
    """

    a: tuple
    b: tuple
    similarity: float
    n_points: int
    residual_px: float
    relative_pose: np.ndarray | None
    verified: bool
    note: str
    placement: np.ndarray | None = None


def candidate_pairs(new_map: int, new_images, new_features, new_mask, placed, *, histograms,
                    prefilter_keep: int, max_retrieved: int) -> list[CandidatePair]:
    """The pairs to verify between the keyframes of map ``new_map`` and the placed keyframes.

    Parameters
    ----------
    new_map : int
        Index of the map to place.
    new_images : sequence of (H, W) uint8
        Its keyframe images (only the length is used).
    new_features : callable
        ``n -> Features`` of its keyframe ``n``.
    new_mask : (K,) bool
        Its keyframes that may be used (those in its map's own frame).
    placed : list of (map index, keyframe index, Features callable)
        The keyframes of the placed maps that may be used.
    histograms : dict
        ``(map index, keyframe index) -> histogram``.
    prefilter_keep, max_retrieved : int
        Keyframes kept per new keyframe by the histograms, then by the votes.
    """
    if not placed:
        return []
    keys = [(m, n) for m, n, _f in placed]
    h_placed = np.stack([histograms[key] for key in keys])
    descs, owners = [], []
    for row, (_m, _n, feats_of) in enumerate(placed):
        feats = feats_of()
        if feats.descriptors is None or not len(feats) or feats.descriptors.dtype != np.uint8:
            continue
        keep = np.sort(np.argsort(-feats.response, kind="stable")[:VOTE_FEATURES])
        descs.append(feats.descriptors[keep])
        owners.append(np.full(len(keep), row, np.int32))
    index = (VoteIndex(np.ascontiguousarray(np.vstack(descs)), np.concatenate(owners), len(keys),
                       method="flat") if descs else None)
    out = []
    for n in range(len(new_images)):
        if not new_mask[n]:
            continue
        dist = histogram_distances(histograms[(new_map, n)][None], h_placed)[0]
        near = np.argsort(dist, kind="stable")[:prefilter_keep]
        feats = new_features(n)
        votes = np.zeros(len(keys), np.int64)
        if index is not None and feats.descriptors is not None and len(feats) \
                and feats.descriptors.dtype == np.uint8:
            keep = np.sort(np.argsort(-feats.response, kind="stable")[:VOTE_FEATURES])
            votes = index.votes(feats.descriptors[keep], neighbours=VOTE_NEIGHBOURS,
                                max_distance=VOTE_MAX_DISTANCE)
        order = near[np.argsort(-votes[near], kind="stable")][:max_retrieved]
        for row in order:
            if index is not None and votes[row] <= 0:
                continue
            out.append(CandidatePair(a=keys[int(row)], b=(new_map, n),
                                     histogram_distance=float(dist[row]), votes=int(votes[row])))
    return out


def _match_one(state, item):
    """One pair's ``match`` summary, where the executor runs it (``state``: images, features...)."""
    images, feats, camera, params = state
    a, b = item
    res = match(images[a], images[b], camera, params, features_a=feats[a], features_b=feats[b])
    if res.relative_pose is None or res.fit is None:
        return None
    return (float(res.similarity), int(res.fit.n_points),
            float(res.fit.residual_px) if math.isfinite(res.fit.residual_px) else 0.0,
            np.asarray(res.relative_pose, np.float64))


def verify_pairs(pairs, image_of, features_of, camera, match_params, *, min_similarity: float,
                 min_points: int, executor=None) -> list[CrossPair]:
    """Match every candidate pair in full and say whether it is verified.

    Parameters
    ----------
    pairs : sequence of CandidatePair
    image_of, features_of : callable
        ``(map index, keyframe index) -> image`` / ``-> Features``.
    camera : Camera
    match_params : kfcore.MatchParams
    min_similarity : float
        Threshold on ``S`` (the localizer's).
    min_points : int
        Fewest ceiling points of the fit.
    executor : kfcore.mapping.executor.Executor, optional
        Runs the matches (local processes or a Dask cluster; the images and
        features of the pairs are its ``shared`` object); ``None``: in this
        process. The result is the same.
    """
    items = [(p.a, p.b) for p in pairs]
    keys = sorted({key for item in items for key in item})
    state = ({key: image_of(key) for key in keys}, {key: features_of(key) for key in keys},
             camera, match_params)
    if executor is None or len(items) < 8:
        outcomes = [_match_one(state, item) for item in items]
    else:
        outcomes = list(executor.map(_match_one, items, shared=state, chunksize=8))
    out = []
    for pair, res in zip(pairs, outcomes):
        if res is None:
            out.append(CrossPair(pair.a, pair.b, 0.0, 0, 0.0, None, False, "no rigid fit"))
            continue
        s, n_points, residual, rel = res
        if s < min_similarity:
            note = f"S = {s:.1f} is below the localization threshold {min_similarity:g}"
        elif n_points < min_points:
            note = f"{n_points} ceiling points, fewer than {min_points}"
        else:
            note = "verified: S and ceiling points reach the thresholds"
        out.append(CrossPair(pair.a, pair.b, s, n_points, residual, rel,
                             note.startswith("verified"), note))
    return out


def placement_of_pair(pose_a, pose_b, relative_pose) -> np.ndarray:
    """The transform ``T`` with ``compose(T, pose_b) == compose(pose_a, relative_pose)``.

    ``pose_a`` is in the merged frame, ``pose_b`` in its own map's frame:
    ``T`` takes that map's frame into the merged frame.
    """
    target = compose(pose_a, relative_pose)
    return compose(target, relative(pose_b, np.zeros(3)))


def placement_difference(t_1, t_2, at_pose) -> tuple[float, float]:
    """``(metres, degrees)`` between where two transforms put the pose ``at_pose``."""
    p1, p2 = compose(t_1, at_pose), compose(t_2, at_pose)
    return (math.hypot(p1[0] - p2[0], p1[1] - p2[1]),
            abs(math.degrees(float(wrap_angle(p1[2] - p2[2])))))


@dataclass
class Placement:
    """The outcome of :func:`find_placement` for one map.

    Attributes
    ----------
    transform : numpy.ndarray or None
        The SE(2) transform of the map's frame into the merged frame (None:
        not placed).
    agreeing : list of CrossPair
        The verified pairs that agree with it (the links that place the map).
    n_keyframes : int
        Distinct keyframes of the map among them.
    reason : str
        Why it was (not) placed.
    """

    transform: np.ndarray | None
    agreeing: list
    n_keyframes: int
    reason: str


def _support(verified, k, own_pose, *, neighbour_m, confirm_m, confirm_deg):
    """The pairs that agree with pair ``k``'s placement and whose keyframe neighbours its own."""
    pk = verified[k]
    out = []
    for q in verified:
        if math.hypot(*(own_pose(q.b)[:2] - own_pose(pk.b)[:2])) > neighbour_m:
            continue
        d, a = placement_difference(pk.placement, q.placement, own_pose(pk.b))
        if d <= confirm_m and a <= confirm_deg:
            out.append(q)
    return out


def find_placement(pairs, own_pose, *, min_agreeing_pairs: int, neighbour_m: float,
                   confirm_m: float, confirm_deg: float, separation_m: float,
                   separation_deg: float, ambiguity_ratio: float) -> Placement:
    """The placement most verified pairs of neighbouring keyframes agree on, if it is confirmed.

    Parameters
    ----------
    pairs : list of CrossPair
        The verified pairs of one map to place, with their ``placement``.
    own_pose : callable
        ``(map index, keyframe index) -> pose`` in that map's own frame.
    min_agreeing_pairs : int
        Fewest agreeing pairs, of as many distinct keyframes of the map.
    neighbour_m : float
        Two keyframes of the map are neighbours within this distance (metres, in its frame).
    confirm_m, confirm_deg : float
        Two placements agree when they put a keyframe this close.
    separation_m, separation_deg : float
        A second confirmed placement farther than this from the best ...
    ambiguity_ratio : float
        ... confirmed too and with at least this share of the best one's summed
        ``S`` (over its agreeing pairs) makes the map ambiguous (not placed):
        the rule of the map's own anchors. A ceiling texture that repeats (a
        tiled corridor) confirms such aliases by a few weak pairs; the true
        placement has more, and stronger ones (its lamps match too).
    """
    verified = [p for p in pairs if p.verified and p.placement is not None]
    if not verified:
        return Placement(None, [], 0, f"no verified keyframe pair ({len(pairs)} compared)")
    groups = []
    for k in range(len(verified)):
        support = _support(verified, k, own_pose, neighbour_m=neighbour_m, confirm_m=confirm_m,
                           confirm_deg=confirm_deg)
        distinct = min(len({q.b for q in support}), len({q.a for q in support}))
        groups.append((distinct, sum(q.similarity for q in support), k, support))
    confirmed = sorted((g for g in groups if g[0] >= min_agreeing_pairs),
                       key=lambda g: (-g[1], -g[0], g[2]))
    if not confirmed:
        distinct, _s, _k, support = max(groups, key=lambda g: (g[0], g[1]))
        return Placement(None, support, distinct,
                         f"not confirmed: at most {distinct} neighbouring keyframe pair(s) agree "
                         f"on a placement ({len(verified)} verified pair(s)); "
                         f"{min_agreeing_pairs} are needed")
    distinct, s_best, best_k, support = confirmed[0]
    best = verified[best_k]
    for other_distinct, s_other, k, _sup in confirmed[1:]:
        if s_other < ambiguity_ratio * s_best:
            break
        d, a = placement_difference(best.placement, verified[k].placement, own_pose(best.b))
        if d > separation_m or a > separation_deg:
            return Placement(None, support, distinct,
                             f"ambiguous: {other_distinct} pairs confirm another placement "
                             f"{d:.1f} m / {a:.0f} deg away with {s_other / s_best:.2f} of the "
                             f"best's summed S ({distinct} pairs)")
    return Placement(np.asarray(best.placement, np.float64).copy(), support, distinct,
                     f"placed: {distinct} neighbouring keyframe pairs agree "
                     f"({len(support)} pairs, {len(verified)} verified)")


def features_cache(images_of, match_params):
    """A ``(map, keyframe) -> Features`` function computing each keyframe's features once."""
    cache = {}

    def features_of(key):
        if key not in cache:
            cache[key] = compute_features(images_of(key), match_params)
        return cache[key]

    features_of.cache = cache
    return features_of
