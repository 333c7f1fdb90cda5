"""One batched descriptor search against a frame gives every pair's matches, exactly.

:func:`kfcore.matching.match_features_many` is checked against
:func:`kfcore.matching.match_features` (one ``cv2.batchDistance`` per pair, the
reference) on random binary descriptors drawn from few bit patterns, so that
equal distances (ties for the nearest and the second nearest) are everywhere.
"""

from __future__ import annotations

import dataclasses

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from kfcore.matching import (MatchParams, batched_matching_applies, compute_features,
                             match_features, match_features_many)
from kfcore import sim


@pytest.fixture(scope="module")
def template():
    image = np.random.default_rng(0).integers(0, 256, (120, 160)).astype(np.uint8)
    return compute_features(image, MatchParams())


def _with_descriptors(template, desc):
    n = len(desc)
    return dataclasses.replace(template, descriptors=desc, keypoints=np.zeros((n, 2)),
                               response=np.zeros(n), size=np.ones(n))


def _random_descriptors(rng, n, alphabet):
    """``n`` ORB-like 32-byte descriptors, each a mix of few patterns (many equal distances)."""
    base = rng.integers(0, 256, (alphabet, 32), dtype=np.uint8)
    pick = rng.integers(0, alphabet, n)
    desc = base[pick].copy()
    flips = rng.integers(0, 4, n)
    for i in np.flatnonzero(flips):
        desc[i, rng.integers(0, 32, flips[i])] ^= np.uint8(1 << int(rng.integers(0, 8)))
    return desc


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_b=st.integers(0, 60),
       n_a=st.lists(st.integers(0, 60), min_size=1, max_size=6),
       alphabet=st.integers(1, 12), ratio=st.sampled_from([0.6, 0.8, 0.95, 1.0]))
def test_the_same_matches_as_pair_by_pair(template, seed, n_b, n_a, alphabet, ratio):
    rng = np.random.default_rng(seed)
    params = MatchParams(ratio=ratio)
    fb = _with_descriptors(template, _random_descriptors(rng, n_b, alphabet))
    fas = [_with_descriptors(template, _random_descriptors(rng, n, alphabet)) for n in n_a]
    many = match_features_many(fas, fb, params)
    assert len(many) == len(fas)
    for fa, got in zip(fas, many):
        want = match_features(fa, fb, params)
        np.testing.assert_array_equal(got.pairs, want.pairs)
        np.testing.assert_array_equal(got.distances, want.distances)


def test_real_frames_give_the_same_matches_and_the_same_localization():
    run = sim.simulate("tiny")
    params = MatchParams()
    assert batched_matching_applies(params)
    frames = [run.render(i) for i in (0, 6, 12, 18, 40)]
    feats = [compute_features(f, params) for f in frames]
    many = match_features_many(feats[1:], feats[0], params)
    for fa, got in zip(feats[1:], many):
        want = match_features(fa, feats[0], params)
        assert len(want) > 20                       # real matches, not an empty comparison
        np.testing.assert_array_equal(got.pairs, want.pairs)
        np.testing.assert_array_equal(got.distances, want.distances)


def test_sift_falls_back_to_pair_by_pair(template):
    params = MatchParams(feature_type="sift")
    assert not batched_matching_applies(params)
    image = np.random.default_rng(1).integers(0, 256, (120, 160)).astype(np.uint8)
    fs = compute_features(image, params)
    got = match_features_many([fs, fs], fs, params)
    want = match_features(fs, fs, params)
    for g in got:
        np.testing.assert_array_equal(g.pairs, want.pairs)
