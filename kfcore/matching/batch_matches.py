"""Descriptor matches of several frames A against one frame B, in one search.

The localizer matches a frame (B) with every keyframe of its shortlist (A).
:func:`kfcore.matching.features.match_features` finds, for every descriptor of
A, its two nearest descriptors of B (ratio test); B is the same for all the
keyframes, so one exhaustive k = 2 search of B with the descriptors of every
keyframe stacked gives every pair's neighbours at once. faiss's
``IndexBinaryFlat`` does that search with its popcount kernels, about 2.5x
faster than one ``cv2.batchDistance`` call per keyframe (``bench/bench_match.py``).

Exactness: the two nearest distances of a descriptor are those of any
exhaustive search. Which of two equally near descriptors of B a search names
first (the tie order of faiss and OpenCV may differ) never matters: a match
passes the ratio test only when ``d0 < ratio * d1``, i.e. when its nearest
neighbour is strictly nearer than the second, so unique. The matches are
those of :func:`match_features`, pair for pair (``tests/matching/test_batch_matches.py``
checks it on random descriptors full of ties).
"""

from __future__ import annotations

import numpy as np

from kfcore.matching.features import (FeatureMatches, Features, _ratio_test_int,
                                      match_features)
from kfcore.matching.params import MatchParams

try:
    import faiss
except ImportError:        # faiss-cpu is a dependency; the per-pair search still works without it
    faiss = None

__all__ = ["match_features_many", "batched_matching_applies"]


def batched_matching_applies(params: MatchParams) -> bool:
    """Whether :func:`match_features_many` searches in one batch for these settings
    (binary ORB descriptors, ratio test, faiss installed); else it matches pair by pair."""
    return faiss is not None and params.feature_type == "orb" and params.matcher == "ratio"


def match_features_many(features_a: list[Features], features_b: Features,
                        params: MatchParams | None = None) -> list[FeatureMatches]:
    """``[match_features(a, features_b, params) for a in features_a]``, in one search.

    Parameters
    ----------
    features_a : list of Features
        The frames A (e.g. keyframes), each with the feature type of B.
    features_b : Features
        The frame B all of them are matched to.
    params : MatchParams, optional
        ``matcher`` and ``ratio`` are used.

    Returns
    -------
    list of FeatureMatches
        The matches of each A with B, equal to :func:`match_features`'s.
    """
    params = MatchParams() if params is None else params
    if not batched_matching_applies(params) or features_b.feature_type != "orb" \
            or any(fa.feature_type != "orb" for fa in features_a):
        return [match_features(fa, features_b, params) for fa in features_a]
    db = np.ascontiguousarray(features_b.descriptors, np.uint8)
    counts = [len(fa.descriptors) for fa in features_a]
    out: list[FeatureMatches | None] = [None] * len(features_a)
    if db.shape[0] < 2:
        return [match_features(fa, features_b, params) for fa in features_a]
    query = [fa.descriptors for fa, n in zip(features_a, counts) if n]
    if query:
        faiss.omp_set_num_threads(1)     # the localizer's processes are forked (see retrieval)
        index = faiss.IndexBinaryFlat(db.shape[1] * 8)
        index.add(db)
        dist, nidx = index.search(np.ascontiguousarray(np.vstack(query), np.uint8), 2)
        dist = dist.astype(np.int32, copy=False)
        nidx = nidx.astype(np.int32, copy=False)
    start = 0
    for i, n in enumerate(counts):
        if n == 0:
            out[i] = FeatureMatches(np.zeros((0, 2), np.int64), np.zeros(0))
            continue
        pairs, d = _ratio_test_int(dist[start:start + n], nidx[start:start + n], params.ratio,
                                   db.shape[0])
        out[i] = FeatureMatches(pairs=pairs, distances=d)
        start += n
    return out
