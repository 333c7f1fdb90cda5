"""The fast localization paths give the answers of the plain ones (tiny preset)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from kfcore.matching.features import compute_features
from kfcore.mapping import Localizer, localize_frames, shortlist_recall


@pytest.fixture(scope="module")
def setup(tiny_map_and_runs):
    kmap, _study, other = tiny_map_and_runs
    frames = [(i, other.render(i)) for i in range(0, len(other), 5)]
    return kmap, frames


def _reference_votes(loc, feats):
    """The former per-row loop over BFMatcher.knnMatch results."""
    votes = np.zeros(len(loc.kmap), np.int64)
    q = loc._strongest(feats)
    knn = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(
        np.ascontiguousarray(q), loc._index_desc,
        k=min(loc.vote_neighbours, len(loc._index_desc)))
    for row in knn:
        for o in {loc._index_owner[m.trainIdx] for m in row if m.distance <= loc.vote_max_distance}:
            votes[o] += 1
    return votes


def test_array_votes_equal_the_loop(setup):
    kmap, frames = setup
    for neighbours, max_dist in ((4, 64), (1, 40), (7, 90)):
        loc = Localizer(kmap, shortlist=2, vote_neighbours=neighbours,
                        vote_max_distance=max_dist)
        for _, img in frames:
            feats = compute_features(img, loc.params)
            np.testing.assert_array_equal(loc.votes(feats), _reference_votes(loc, feats))


def test_bound_skipping_is_exact(setup):
    kmap, frames = setup
    shorts = sorted({1, 2, len(kmap) - 1})
    assert len(kmap) >= 3
    for short in shorts:
        fast = Localizer(kmap, shortlist=short, max_searches=None)
        assert fast.shortlist == short
        plain = Localizer(kmap, shortlist=short, skip_by_bound=False)
        for i, img in frames:
            a, b = fast.localize(img, frame_index=i), plain.localize(img, frame_index=i)
            assert a.keyframe == b.keyframe and a.similarity == b.similarity
            assert a.localized == b.localized
            np.testing.assert_array_equal(a.pose, b.pose)
            assert b.skipped.size == 0 and b.upper_bounds is None
            # a skipped keyframe could not have won: its bound is below the best S
            assert np.all(a.upper_bounds[a.skipped] < a.similarity)
            assert np.isnan(a.similarities[a.skipped]).all()
            full = np.setdiff1d(a.compared, a.skipped)
            np.testing.assert_array_equal(a.similarities[full], b.similarities[full])
            assert np.all(a.similarities[full] <= a.upper_bounds[full])
            assert sorted(a.compared.tolist()) == sorted(b.compared.tolist())


def test_run_counts_full_matches_and_recall_checks_the_choice(setup):
    kmap, frames = setup
    loc = Localizer(kmap, shortlist=2)
    run = localize_frames(loc, frames)
    assert np.all(run.n_full_matches <= run.n_compared)
    assert np.all(run.n_full_matches >= 1)
    rec = shortlist_recall(loc, frames)
    assert rec.n_same_choice == rec.n_kept == rec.n_frames == len(frames)


@pytest.fixture(scope="module")
def dense(tiny_map_and_runs):
    """A map with a keyframe every 7 study frames (12 keyframes that overlap a lot), so the
    shortlist, the bounds and the search limit all have work to do."""
    from kfcore.mapping.baselines import every_k_map

    _kmap, study, other = tiny_map_and_runs
    kmap = every_k_map(study, study.camera, n_keyframes=12)
    frames = [(i, other.render(i)) for i in range(0, len(other), 4)]
    return kmap, frames


def test_staged_comparison_is_exact_on_a_dense_map(dense):
    kmap, frames = dense
    for short in (4, 8, 11):
        staged = Localizer(kmap, shortlist=short, max_searches=None)
        plain = Localizer(kmap, shortlist=short, skip_by_bound=False)
        n_skipped = 0
        for i, img in frames:
            a, b = staged.localize(img, frame_index=i), plain.localize(img, frame_index=i)
            assert a.keyframe == b.keyframe and a.similarity == b.similarity
            np.testing.assert_array_equal(a.pose, b.pose)
            assert np.all(a.upper_bounds[a.skipped] < a.similarity)
            assert a.n_searches <= b.n_searches <= len(b.compared)
            n_skipped += a.skipped.size
        assert n_skipped > 0        # the bounds did rule keyframes out


def test_search_limit_caps_the_work_and_stays_close(dense):
    kmap, frames = dense
    exact = Localizer(kmap, shortlist=8, max_searches=None)
    for limit in (1, 2):
        capped = Localizer(kmap, shortlist=8, max_searches=limit)
        run = localize_frames(capped, frames)
        ref = localize_frames(exact, frames)
        assert run.localized.all() and ref.localized.all()
        assert np.all(run.n_searches <= limit)
        assert np.all(run.similarity <= ref.similarity)
        assert np.all(run.n_searches <= ref.n_searches)
        # a different keyframe, but the same place
        assert np.nanmax(np.hypot(*(run.poses[:, :2] - ref.poses[:, :2]).T)) < 0.02
    rec = shortlist_recall(Localizer(kmap, shortlist=8, max_searches=1), frames)
    assert rec.n_same_choice <= rec.n_kept
    assert rec.pose_difference_m.shape == (rec.n_frames,)
    assert np.nanmax(rec.pose_difference_m) < 0.02


def test_localizer_option_errors(dense):
    kmap, _ = dense
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="max_searches"):
            Localizer(kmap, max_searches=bad)
    with pytest.raises(ValueError, match="vote_features"):
        Localizer(kmap, vote_features=0)
