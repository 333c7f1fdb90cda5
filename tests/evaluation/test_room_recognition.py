"""Room recognition rate (kfcore.evaluation.places): hand-counted answers and an oracle."""

from __future__ import annotations

from dataclasses import replace

from hypothesis import given, settings, strategies as st
import numpy as np
import pandas as pd
import pytest

from kfcore.evaluation.places import (keyframe_regions_from_frames, place_regions,
                                      room_recognition)
from kfcore.keyframe_map import MapLink, synthetic_keyframe_map
from kfcore.mapping.places import places_from_labels, places_from_structure


def _link(a, b):
    return MapLink(src=a, dst=b, relative_pose=np.zeros(3), n_points=40, residual_px=0.5,
                   similarity=100.0)


def _three_rooms():
    """Keyframes 0-5, 6-11, 12-17: three rooms (every pair linked) in a row."""
    base = synthetic_keyframe_map(18, seed=1)
    links = [_link(a, b) for lo in (0, 6, 12) for a in range(lo, lo + 6) for b in range(a + 1, lo + 6)]
    return replace(base, links=links + [_link(5, 6), _link(11, 12)],
                   segments=np.zeros(18, np.int32))


KF_REGIONS = np.array(["A"] * 6 + ["B"] * 5 + ["A"] + ["C"] * 6, dtype=object)  # keyframe 11: A


def test_place_regions_are_named_by_majority():
    graph = places_from_structure(_three_rooms())
    assert graph.place_of_keyframe.tolist() == [0] * 6 + [1] * 6 + [2] * 6
    assert place_regions(graph, KF_REGIONS) == ["A", "B", "C"]
    outside = KF_REGIONS.copy()
    outside[12:] = ""
    assert place_regions(graph, outside)[2] == ""


def test_rates_counted_by_hand():
    graph = places_from_structure(_three_rooms())
    # frames:      0    1    2    3    4    5    6    7    8    9
    keyframe = np.array([0, 2, 7, 11, 13, 13, 3, -1, 8, 15])
    truth = np.array(["A", "A", "B", "B", "C", "C", "B", "C", "B", ""], dtype=object)
    status = np.array(["localized"] * 6 + ["ambiguous", "not_localized", "not_localized",
                                            "localized"])
    kidnapped = np.array([0, 0, 0, 0, 0, 2, 0, 0, 0, 0])       # frame 5 carried: not counted
    sims = np.full((10, 18), np.nan)
    sims[np.arange(10), np.clip(keyframe, 0, None)] = 100.0
    sims[0, 6] = 100.0                                          # frame 0: half on place B
    rec = room_recognition(graph, KF_REGIONS, keyframe, truth, similarities=sims, status=status,
                           kidnapped=kidnapped)
    # counted: frames 0-4, 6, 7, 8 (5 carried, 9 outside every region)
    assert rec.n_frames == 8
    # reported: A, A, B, B(place of 11 = B), C, A(wrong), -, - ; right: 0, 1, 2, 3, 4
    assert rec.reported_region.tolist() == ["A", "A", "B", "B", "C", "A", "", ""]
    assert rec.n_correct == 5 and rec.n_with_place == 6
    assert rec.frame_rate == pytest.approx(5 / 8)
    assert rec.rate_given_place == pytest.approx(5 / 6)
    # per region: A 2/2, B 2/4 (frames 2, 3 right; 6, 8 wrong), C 1/2
    assert rec.per_region == {"A": {"frames": 2, "correct": 2, "rate": 1.0},
                              "B": {"frames": 4, "correct": 2, "rate": 0.5},
                              "C": {"frames": 2, "correct": 1, "rate": 0.5}}
    assert rec.rate == pytest.approx((1.0 + 0.5 + 0.5) / 3)
    # the best keyframe's own region: 0 A ok, 2 A ok, 7 B ok, 11 A (frame in B) wrong, 13 C ok,
    # 3 A wrong, -1 wrong, 8 B ok
    assert rec.keyframe_rate == pytest.approx(5 / 8)
    assert rec.chance == pytest.approx(4 / 8)
    assert rec.share[0] == pytest.approx(0.5) and rec.share[1] == pytest.approx(1.0)
    assert rec.mean_share_wrong == pytest.approx(1.0)
    assert set(rec.as_dict()) >= {"rate", "frame_rate", "keyframe_rate", "chance", "per_region"}
    # shares: frame 0 0.5, frames 1-4 and 6 1.0 (right, right, right, right, wrong), 7-8 none
    assert rec.with_share(0.9) == (pytest.approx(5 / 8), pytest.approx(4 / 5))
    assert rec.with_share(0.4) == (pytest.approx(6 / 8), pytest.approx(5 / 6))
    assert rec.as_dict()["share_0.9"] == {"coverage": 5 / 8, "rate": 4 / 5}


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, 17), min_size=1, max_size=30))
def test_labels_on_every_keyframe_reach_the_keyframe_bound(keyframes):
    """Oracle: with every keyframe labelled with its true region, a frame is recognised
    exactly when its best keyframe lies in its true region."""
    kmap = _three_rooms()
    graph = places_from_labels(kmap, {i: str(r) for i, r in enumerate(KF_REGIONS)})
    rng = np.random.default_rng(len(keyframes))
    truth = rng.choice(["A", "B", "C"], size=len(keyframes)).astype(object)
    rec = room_recognition(graph, KF_REGIONS, np.array(keyframes), truth)
    assert rec.frame_rate == pytest.approx(rec.keyframe_rate)
    assert rec.frame_rate == pytest.approx(np.mean(KF_REGIONS[keyframes] == truth))


def test_keyframe_regions_come_from_the_study_table():
    frames = pd.DataFrame({"index": [0, 1, 2, 3], "region": ["a", "a", "b", "c"]})
    assert keyframe_regions_from_frames([0, 2, 3], frames).tolist() == ["a", "b", "c"]


@pytest.mark.bad_input
@pytest.mark.parametrize("frames, message", [
    (pd.DataFrame({"index": [0, 1]}), "needs the columns index and region"),
    (pd.DataFrame({"index": [0, 1], "region": ["a", "b"]}), "source frames are not in the frames"),
])
def test_a_frames_table_of_another_run_is_refused(frames, message):
    with pytest.raises(ValueError, match=message):
        keyframe_regions_from_frames([0, 5], frames)


@pytest.mark.bad_input
def test_arrays_of_different_lengths_are_refused():
    graph = places_from_structure(_three_rooms())
    with pytest.raises(ValueError, match="true_region has 1 values but keyframe 2"):
        room_recognition(graph, KF_REGIONS, np.array([0, 1]), np.array(["A"]))
    with pytest.raises(ValueError, match="one region per keyframe"):
        room_recognition(graph, KF_REGIONS[:3], np.array([0]), np.array(["A"]))
