"""Localization on a map of the `tiny` preset, against the simulator's ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from kfcore.io import read_tum
from kfcore.mapping import Localizer, localize_frames, shortlist_recall


@pytest.fixture(scope="module")
def setup(tiny_map_and_runs):
    kmap, _study, other = tiny_map_and_runs
    picks = list(range(0, len(other), 7))
    frames = [(i, other.render(i)) for i in picks]
    truth = other.groundtruth[["x", "y", "heading"]].to_numpy(float)[picks]
    return kmap, frames, truth


def test_every_frame_localized_within_5_cm(setup):
    kmap, frames, truth = setup
    loc = Localizer(kmap, shortlist=None)
    for (i, img), t in zip(frames, truth):
        r = loc.localize(img, frame_index=i)
        assert r.localized and r.reason is None
        assert np.hypot(*(r.pose[:2] - t[:2])) < 0.05
        dh = (r.pose[2] - t[2] + np.pi) % (2 * np.pi) - np.pi
        assert abs(np.degrees(dh)) < 1.0
        # the chosen keyframe is the most similar one; every keyframe was compared
        assert r.keyframe == int(np.nanargmax(r.similarities))
        assert np.isfinite(r.similarities).all() and r.compared.size == len(kmap)


def test_unrelated_frames_are_not_localized(setup):
    from skimage import data
    import cv2

    kmap, frames, _ = setup
    loc = Localizer(kmap)
    flat = np.full((240, 320), 90, np.uint8)
    other = cv2.resize(data.camera(), (320, 240))
    for img in (flat, other):
        r = loc.localize(img)
        assert not r.localized and r.pose is None and r.reason
        assert r.similarity < loc.min_similarity
        assert r.fell_back or loc.shortlist is None       # the whole map was searched
        assert r.compared.size == len(kmap)


def test_threshold_decides(setup):
    kmap, frames, _ = setup
    i, img = frames[0]
    s = Localizer(kmap, shortlist=None).localize(img).similarity
    strict = Localizer(kmap, shortlist=None, min_similarity=s + 1).localize(img)
    assert not strict.localized and strict.pose is None and "below the threshold" in strict.reason


def test_shortlist_keeps_the_full_winner(setup):
    kmap, frames, _ = setup
    full = Localizer(kmap, shortlist=None)
    short = Localizer(kmap, shortlist=2)
    assert short.shortlist == 2 < len(kmap)
    for i, img in frames:
        a, b = full.localize(img), short.localize(img)
        assert a.keyframe == b.keyframe
        np.testing.assert_array_equal(a.pose, b.pose)
        assert b.votes is not None and b.compared.size in (2, len(kmap))
    rec = shortlist_recall(short, frames)
    assert rec.n_frames == len(frames) and rec.recall == 1.0 and not rec.misses


def test_localize_frames_parallel_equals_serial(setup, tmp_path):
    kmap, frames, truth = setup
    loc = Localizer(kmap, shortlist=3)
    a = localize_frames(loc, frames, timestamps=lambda i: i / 3.0, workers=1)
    b = localize_frames(loc, frames, timestamps=lambda i: i / 3.0, workers=2)
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.similarity, b.similarity)
    np.testing.assert_array_equal(a.keyframe, b.keyframe)
    assert a.share_localized == 1.0
    np.testing.assert_allclose(a.timestamp, [i / 3.0 for i, _ in frames])
    a.write_tum(tmp_path / "t.tum")
    tr = read_tum(tmp_path / "t.tum")
    np.testing.assert_allclose(tr.poses[:, :2], truth[:, :2], atol=0.05)
    df = a.to_frame()
    assert list(df.columns[:4]) == ["frame_index", "timestamp", "localized", "x"]
    assert len(df) == len(frames)


def test_cancel_and_progress(setup):
    kmap, frames, _ = setup
    seen = []

    class Flag:
        def is_set(self):
            return len(seen) >= 2

    r = localize_frames(Localizer(kmap), frames, progress=lambda d, t: seen.append((d, t)),
                        cancel=Flag())
    assert r.cancelled and len(r) == 2 and seen[-1] == (2, len(frames))


def test_bad_inputs(setup):
    kmap, frames, _ = setup
    loc = Localizer(kmap)
    with pytest.raises(ValueError, match="160 x 120 pixels but the map's camera is 320 x 240"):
        loc.localize(np.zeros((120, 160), np.uint8))
    with pytest.raises(ValueError, match="min_similarity"):
        Localizer(kmap, min_similarity=float("nan"))
    with pytest.raises(ValueError, match="shortlist"):
        Localizer(kmap, shortlist=0)
    with pytest.raises(ValueError, match="empty"):
        localize_frames(loc, [])
    with pytest.raises(ValueError, match="workers"):
        localize_frames(loc, frames, workers=0)
