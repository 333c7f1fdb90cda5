"""The retrieval index of the shortlist votes (kfcore.mapping.retrieval, issue #13 part 5)."""

from __future__ import annotations

import pickle

import cv2
from hypothesis import given, settings, strategies as st
import hypothesis.extra.numpy as hnp
import numpy as np
import pytest

from kfcore.mapping import Localizer, LocalizerParams, localize_frames
from kfcore.mapping.retrieval import (IVF_MIN_DESCRIPTORS, RETRIEVAL_METHODS, VoteIndex,
                                      brute_force_neighbours, ivf_lists)
from kfcore.matching.features import compute_features
from kfcore.matching.params import MatchParams


def _numpy_votes(query, database, owners, n_keyframes, k, max_distance):
    """The definition, written out: k nearest by (Hamming distance, row), one vote per
    (query descriptor, keyframe) within max_distance."""
    dist = np.bitwise_count(query[:, None, :] ^ database[None, :, :]).sum(axis=-1)
    votes = np.zeros(n_keyframes, np.int64)
    for row in range(len(query)):
        nearest = sorted(range(len(database)), key=lambda j: (dist[row, j], j))[:k]
        for kf in {int(owners[j]) for j in nearest if dist[row, j] <= max_distance}:
            votes[kf] += 1
    return votes


@st.composite
def tied_descriptors(draw):
    """Map and query descriptors drawn from a few prototypes with few flipped bits, so
    that many distances tie (also at the k-th neighbour)."""
    n_bytes = draw(st.sampled_from([1, 4, 32]))
    protos = draw(hnp.arrays(np.uint8, (draw(st.integers(1, 4)), n_bytes)))
    n = draw(st.integers(1, 60))
    pick = draw(hnp.arrays(np.int64, n, elements=st.integers(0, len(protos) - 1)))
    flips = draw(hnp.arrays(np.uint8, (n, n_bytes), elements=st.sampled_from([0, 0, 0, 1, 128])))
    database = protos[pick] ^ flips
    nq = draw(st.integers(0, 12))
    qpick = draw(hnp.arrays(np.int64, nq, elements=st.integers(0, len(protos) - 1)))
    query = protos[qpick] ^ draw(hnp.arrays(np.uint8, (nq, n_bytes),
                                            elements=st.sampled_from([0, 0, 2])))
    n_keyframes = draw(st.integers(1, 6))
    owners = draw(hnp.arrays(np.int64, n, elements=st.integers(0, n_keyframes - 1)))
    k = draw(st.integers(1, 10))
    max_distance = draw(st.integers(0, 8 * n_bytes))
    return database, owners, n_keyframes, query, k, max_distance


@settings(max_examples=300, deadline=None)
@given(tied_descriptors())
def test_flat_index_votes_are_exactly_the_brute_force_votes(case):
    database, owners, n_keyframes, query, k, max_distance = case
    brute = VoteIndex(database, owners, n_keyframes, method="brute")
    flat = VoteIndex(database, owners, n_keyframes, method="flat")
    want = _numpy_votes(query, database, owners, n_keyframes, k, max_distance)
    got_brute = brute.votes(query, neighbours=k, max_distance=max_distance)
    got_flat = flat.votes(query, neighbours=k, max_distance=max_distance)
    np.testing.assert_array_equal(got_brute, want)
    np.testing.assert_array_equal(got_flat, want)
    assert got_flat.dtype == np.int64 and got_flat.shape == (n_keyframes,)


@settings(max_examples=100, deadline=None)
@given(tied_descriptors())
def test_flat_neighbours_are_the_brute_force_neighbours_ties_to_the_lower_row(case):
    database, owners, n_keyframes, query, k, _ = case
    flat = VoteIndex(database, owners, n_keyframes, method="flat")
    d_flat, r_flat = flat.neighbours(query, k)
    d_ref, r_ref = brute_force_neighbours(query, database, k)
    np.testing.assert_array_equal(d_flat, d_ref)
    np.testing.assert_array_equal(r_flat, r_ref)
    assert r_flat.shape == (len(query), min(k, len(database)))


def test_known_votes():
    zero = np.zeros(4, np.uint8)
    one_bit = np.array([1, 0, 0, 0], np.uint8)
    far = np.full(4, 255, np.uint8)
    database = np.stack([zero, zero, one_bit, far])      # keyframe 0 twice, 1, 2
    owners = np.array([0, 0, 1, 2])
    query = np.stack([zero, far])
    for method in RETRIEVAL_METHODS:
        index = VoteIndex(database, owners, 4, method=method)
        # k = 3: zero -> rows 0, 1 (keyframe 0, one vote), 2 (keyframe 1); far -> 3, then
        # the one-bit row (31 bits) and a zero row (32 bits)
        np.testing.assert_array_equal(index.votes(query, neighbours=3, max_distance=32),
                                      [2, 2, 1, 0], err_msg=method)
        # within 1 bit: no vote of `far` for the others
        np.testing.assert_array_equal(index.votes(query, neighbours=3, max_distance=1),
                                      [1, 1, 1, 0], err_msg=method)
        # k = 1: the tie of rows 0 and 1 goes to row 0; 0 bits: exact copies only
        np.testing.assert_array_equal(index.votes(query, neighbours=1, max_distance=0),
                                      [1, 0, 1, 0], err_msg=method)
        # more neighbours than descriptors: all of them
        np.testing.assert_array_equal(index.votes(query, neighbours=50, max_distance=256),
                                      [2, 2, 2, 0], err_msg=method)
        # an empty query votes for nobody
        np.testing.assert_array_equal(index.votes(query[:0], neighbours=3, max_distance=64),
                                      [0, 0, 0, 0], err_msg=method)


def _clustered(n_keyframes=40, per_keyframe=128, seed=0):
    """Each keyframe's descriptors are random; a frame seen from keyframe j shows
    noisy copies (8 of 256 bits flipped) of half of them."""
    rng = np.random.default_rng(seed)
    database = rng.integers(0, 256, (n_keyframes * per_keyframe, 32), dtype=np.uint8)
    owners = np.repeat(np.arange(n_keyframes), per_keyframe)

    def frame_of(j):
        rows = database[owners == j][::2]
        bits = np.unpackbits(rows, axis=1)
        for r in bits:
            r[rng.choice(256, 8, replace=False)] ^= 1
        return np.packbits(bits, axis=1)
    return database, owners, frame_of


@pytest.mark.parametrize("method", ["ivf", "hnsw"])
def test_approximate_indexes_find_the_keyframe_a_frame_was_seen_from(method):
    database, owners, frame_of = _clustered()
    assert len(database) >= IVF_MIN_DESCRIPTORS
    index = VoteIndex(database, owners, 40, method=method)
    assert index.index_kind == method
    if method == "ivf":
        assert index.n_lists == ivf_lists(len(database)) == round(np.sqrt(len(database)))
    exact = VoteIndex(database, owners, 40, method="flat")
    for j in (0, 17, 39):
        q = frame_of(j)
        votes = index.votes(q, neighbours=4, max_distance=64)
        want = exact.votes(q, neighbours=4, max_distance=64)
        assert want[j] == len(q) and np.argmax(votes) == j
        # random descriptors are ~128 bits apart: only the true neighbour is within 64 bits
        assert votes[j] >= 0.9 * len(q) and votes.sum() == votes[j]


def test_ivf_over_few_descriptors_is_the_exact_flat_index():
    database, owners, frame_of = _clustered(n_keyframes=5)
    assert len(database) < IVF_MIN_DESCRIPTORS
    ivf = VoteIndex(database, owners, 5, method="ivf")
    assert ivf.index_kind == "flat" and ivf.n_lists is None
    q = frame_of(3)
    np.testing.assert_array_equal(ivf.votes(q, neighbours=4, max_distance=100),
                                  VoteIndex(database, owners, 5, method="brute")
                                  .votes(q, neighbours=4, max_distance=100))


@pytest.mark.parametrize("method", RETRIEVAL_METHODS)
def test_an_index_survives_pickling(method):
    database, owners, frame_of = _clustered()
    index = VoteIndex(database, owners, 40, method=method)
    again = pickle.loads(pickle.dumps(index))
    q = frame_of(5)
    np.testing.assert_array_equal(again.votes(q, neighbours=4, max_distance=64),
                                  index.votes(q, neighbours=4, max_distance=64))


def test_flat_votes_equal_brute_force_votes_on_real_ceilings(real_pairs_dir):
    """Real ORB descriptors (many near ties): each image's votes against the other five."""
    feats = [compute_features(cv2.imread(str(real_pairs_dir / f"pg{i}.png"), cv2.IMREAD_GRAYSCALE),
                              MatchParams()) for i in range(1, 7)]
    for q in range(6):
        others = [j for j in range(6) if j != q]
        database = np.vstack([feats[j].descriptors for j in others])
        owners = np.concatenate([np.full(len(feats[j].descriptors), n) for n, j in
                                 enumerate(others)])
        query = feats[q].descriptors
        for k, max_distance in ((1, 30), (4, 64), (9, 256)):
            want = VoteIndex(database, owners, 5, method="brute").votes(
                query, neighbours=k, max_distance=max_distance)
            got = VoteIndex(database, owners, 5, method="flat").votes(
                query, neighbours=k, max_distance=max_distance)
            np.testing.assert_array_equal(got, want)
            # every descriptor votes at least once within 256 bits, at most k times
            assert max_distance < 256 or len(query) <= want.sum() <= min(k, 5) * len(query)


# ----------------------------------------------------------------------------- the localizer
@pytest.fixture(scope="module")
def tiny_setup(tiny_map_and_runs):
    kmap, _study, other = tiny_map_and_runs
    frames = [(i, other.render(i)) for i in range(0, len(other), 6)]
    return kmap, frames


def test_localizer_default_retrieval_gives_the_brute_force_answers(tiny_setup):
    kmap, frames = tiny_setup
    assert LocalizerParams().retrieval == "flat"
    flat = Localizer(kmap, shortlist=2)
    brute = Localizer(kmap, shortlist=2, retrieval="brute")
    assert flat._vote_index.index_kind == "flat" and brute._vote_index.index_kind == "brute"
    for i, img in frames:
        feats = compute_features(img, flat.params)
        np.testing.assert_array_equal(flat.votes(feats), brute.votes(feats))
        a = flat.localize(img, frame_index=i, features=feats)
        b = brute.localize(img, frame_index=i, features=feats)
        assert (a.keyframe, a.similarity, a.status) == (b.keyframe, b.similarity, b.status)
        np.testing.assert_array_equal(a.compared, b.compared)


def test_localizer_records_its_retrieval_and_forked_workers_agree(tiny_setup):
    kmap, frames = tiny_setup
    loc = Localizer(kmap, shortlist=2, retrieval="hnsw")
    serial = localize_frames(loc, frames, workers=1)
    forked = localize_frames(loc, frames, workers=2)
    assert serial.localizer_settings["retrieval"] == "hnsw"
    np.testing.assert_array_equal(serial.keyframe, forked.keyframe)
    np.testing.assert_array_equal(serial.similarity, forked.similarity)


def test_no_shortlist_builds_no_index(tiny_setup):
    kmap, _ = tiny_setup
    assert Localizer(kmap, shortlist=None)._vote_index is None


# ----------------------------------------------------------------------------- bad input
_DB = np.zeros((3, 32), np.uint8)
_OWN = np.array([0, 1, 1])


@pytest.mark.bad_input
@pytest.mark.parametrize("args, words", [
    ((np.zeros((0, 32), np.uint8), np.zeros(0, np.int64), 2), "no descriptors"),
    ((_DB.astype(np.float32), _OWN, 2), "dtype float32"),
    ((_DB.astype(np.int8), _OWN, 2), "dtype int8"),
    ((_DB[0], _OWN, 2), "2-D"),
    ((_DB, _OWN[:2], 2), "one keyframe index per descriptor"),
    ((_DB, _OWN.astype(float), 2), "one keyframe index per descriptor"),
    ((_DB, _OWN, 1), "owners must lie in [0, 1)"),
], ids=["empty", "float32", "int8", "1-D", "owners-short", "owners-float", "owners-range"])
def test_bad_map_descriptors_are_refused_in_one_line(args, words):
    with pytest.raises(ValueError) as err:
        VoteIndex(*args)
    assert words in str(err.value) and "\n" not in str(err.value)


@pytest.mark.bad_input
def test_an_unknown_method_is_refused():
    with pytest.raises(ValueError, match="retrieval must be one of brute, flat, ivf, hnsw"):
        VoteIndex(_DB, _OWN, 2, method="lsh")
    with pytest.raises(ValueError, match="LocalizerParams.retrieval"):
        LocalizerParams(retrieval="lsh")


@pytest.mark.bad_input
@pytest.mark.parametrize("query, k, words", [
    (np.zeros((2, 32), np.float64), 4, "dtype float64"),
    (np.zeros((2, 16), np.uint8), 4, "16 bytes per descriptor, the index 32"),
    (np.zeros(32, np.uint8), 4, "2-D"),
    (np.zeros((2, 32), np.uint8), 0, "integer >= 1"),
    (np.zeros((2, 32), np.uint8), 2.5, "integer >= 1"),
], ids=["float-query", "narrow-query", "1-D-query", "k-0", "k-float"])
@pytest.mark.parametrize("method", ["brute", "flat"])
def test_a_bad_query_is_refused_in_one_line(method, query, k, words):
    index = VoteIndex(_DB, _OWN, 2, method=method)
    with pytest.raises(ValueError) as err:
        index.votes(query, neighbours=k, max_distance=64)
    assert words in str(err.value) and "\n" not in str(err.value)
