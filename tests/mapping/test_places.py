"""Rooms and corridors as places (kfcore.mapping.places, kfcore.mapping.place_votes).

Known answers:

- synthetic keyframe graphs of dense "rooms" (every pair of keyframes linked)
  joined by chains (corridors) through single links (doorways): the structure
  finds exactly the rooms and the corridors, for any sizes (hypothesis);
- a simulator run of ``kidnap-site`` (roomA, roomB, corridor; doorways
  roomA-roomB and roomA-corridor), built into a map: after naming each place
  by the true region of most of its keyframes, at least 90 % of the keyframes
  are in the place of their true region, for places found from the structure
  and for places grown from one label per region; the doorways found are the
  scene's doorways;
- the vote share of a frame is the share of its summed ``S`` on its place.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from kfcore import sim
from kfcore.keyframe_map import MapLink, synthetic_keyframe_map
from kfcore.mapping.build import build_map
from kfcore.mapping.localize import Localizer
from kfcore.mapping.localize_run import localize_frames
from kfcore.mapping.place_votes import place_of_localization, place_shares, places_of_run
from kfcore.mapping.places import (PlaceGraph, PlaceParams, places_from_labels,
                                   places_from_structure)


# ---------------------------------------------------------------------------
# synthetic graphs with a known answer
# ---------------------------------------------------------------------------
def _link(a, b, s=100.0):
    return MapLink(src=a, dst=b, relative_pose=np.zeros(3), n_points=50, residual_px=0.5,
                   similarity=s)


def _rooms_and_corridors(parts, seed=0, door_s=100.0):
    """A map whose keyframes come in ``parts`` = [("room", n) | ("corridor", n), ...], in order.

    Room keyframes are all linked to each other (S 100) and lie on a square;
    corridor keyframes are a chain (S 100) on a line; consecutive parts are
    joined by one link (the doorway, S ``door_s``). Returns ``(kmap, truth (K,) part index)``.
    """
    k = sum(n for _kind, n in parts)
    base = synthetic_keyframe_map(k, seed=seed)
    links, truth, poses = [], np.zeros(k, np.int64), np.zeros((k, 3))
    start, x0 = 0, 0.0
    for j, (kind, n) in enumerate(parts):
        idx = np.arange(start, start + n)
        truth[idx] = j
        if kind == "room":
            links += [_link(int(a), int(b)) for i, a in enumerate(idx) for b in idx[i + 1:]]
            side = int(np.ceil(np.sqrt(n)))
            poses[idx, 0] = x0 + (np.arange(n) % side) * 0.5
            poses[idx, 1] = (np.arange(n) // side) * 0.5
            x0 += side * 0.5 + 1.0
        else:
            links += [_link(int(a), int(a) + 1) for a in idx[:-1]]
            poses[idx, 0] = x0 + np.arange(n) * 0.5
            x0 += n * 0.5 + 1.0
        if start:
            links.append(_link(start - 1, start, door_s))
        start += n
    return replace(base, links=links, poses=poses, segments=np.zeros(k, np.int32)), truth


def _same_partition(groups, truth) -> bool:
    pairs = set(zip(groups.tolist(), truth.tolist()))
    return len(pairs) == len(set(groups.tolist())) == len(set(truth.tolist()))


def test_structure_finds_two_rooms_and_the_corridor_between():
    kmap, truth = _rooms_and_corridors([("room", 8), ("corridor", 6), ("room", 9)])
    graph = places_from_structure(kmap)
    assert _same_partition(graph.place_of_keyframe, truth)
    assert [p.kind for p in graph.places] == ["room", "corridor", "room"]
    assert graph.names == ["place1", "place2", "place3"]
    # the doorways are the two links between the parts, and only they
    assert [(e.a, e.b) for e in graph.edges] == [(0, 1), (1, 2)]
    assert graph.edges[0].links.tolist() == [[7, 8]]
    assert graph.edges[1].doorway.tolist() == [13, 14]
    assert graph.adjacent("place1", "place2") and graph.adjacent(2, 1)
    assert not graph.adjacent("place1", "place3")
    assert graph.adjacent("place3", "place3")
    assert graph.adjacency().sum() == 3 + 4
    assert all(c < PlaceParams().max_ncut for c in graph.cuts) and len(graph.cuts) == 2


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(6, 12), min_size=1, max_size=4), st.integers(0, 3))
def test_structure_recovers_any_chain_of_rooms(room_sizes, seed):
    parts = [("room", n) for n in room_sizes]
    kmap, truth = _rooms_and_corridors(parts, seed=seed)
    graph = places_from_structure(kmap)
    assert _same_partition(graph.place_of_keyframe, truth)
    assert len(graph.edges) == len(parts) - 1
    graph.check_map(kmap)


def test_a_long_corridor_may_be_cut_in_two_but_rooms_stay_whole():
    # the normalised cut halves a long chain first (a balanced cut of one link), then
    # takes each half from its room: places never mix a room with a corridor
    kmap, truth = _rooms_and_corridors([("room", 7), ("corridor", 10), ("room", 7)])
    graph = places_from_structure(kmap)
    pok = graph.place_of_keyframe
    assert all(len(set(truth[pok == p])) == 1 for p in range(len(graph)))
    assert len(set(pok[truth == 0])) == 1 and len(set(pok[truth == 2])) == 1
    assert [p.kind for p in graph.places] in (["room", "corridor", "room"],
                                             ["room", "corridor", "corridor", "room"])


def test_structure_keeps_map_segments_apart():
    kmap, truth = _rooms_and_corridors([("room", 6), ("room", 7)])
    kmap = replace(kmap, links=[lk for lk in kmap.links if not (lk.src == 5 and lk.dst == 6)],
                   segments=np.r_[np.zeros(6), np.ones(7)].astype(np.int32))
    graph = places_from_structure(kmap, PlaceParams(max_ncut=1e-6))  # no cut kept: only segments
    assert _same_partition(graph.place_of_keyframe, truth)
    assert graph.edges == ()


def test_max_places_and_min_place_keyframes_limit_the_splits():
    kmap, _truth = _rooms_and_corridors([("room", 6)] * 4)
    assert len(places_from_structure(kmap)) == 4
    assert len(places_from_structure(kmap, PlaceParams(max_places=2))) == 2
    assert len(places_from_structure(kmap, PlaceParams(min_place_keyframes=13))) == 1


def test_labels_spread_along_the_strongest_paths_of_the_graph():
    kmap, truth = _rooms_and_corridors([("room", 8), ("corridor", 5), ("room", 9)], door_s=50.0)
    graph = places_from_labels(kmap, {2: "office", 10: "main corridor", 20: "lab"})
    assert graph.source == "labels" and graph.names == ["office", "main corridor", "lab"]
    assert [p.kind for p in graph.places] == ["room", "corridor", "room"]
    # keyframes 8 and 12 are two links from the corridor's label and from a room's: the
    # stronger links (inside the corridor, not the doorway) decide
    assert _same_partition(graph.place_of_keyframe, truth)
    assert graph.adjacent("office", "main corridor") and not graph.adjacent("office", "lab")


def test_found_places_bound_a_label_that_is_far_from_the_doorway():
    # one label per region, the corridor's near room B: along the graph, the corridor's
    # first keyframes are nearer room A's label; the doorways found keep them in the corridor
    kmap, truth = _rooms_and_corridors([("room", 8), ("corridor", 10), ("room", 8)])
    labels = {2: "A", 16: "hall", 22: "B"}
    by_structure = places_from_labels(kmap, labels)
    assert _same_partition(by_structure.place_of_keyframe, truth)
    by_graph = places_from_labels(kmap, labels, spread="graph")
    assert by_graph.place_of(8).name == "A" and not _same_partition(by_graph.place_of_keyframe,
                                                                    truth)
    assert places_from_labels(kmap, {i: "A" for i in range(26)}).names == ["A"]


def test_labels_prefer_the_stronger_link_on_a_tie():
    kmap, _ = _rooms_and_corridors([("corridor", 3)])
    kmap = replace(kmap, links=[_link(0, 1, 50.0), _link(1, 2, 80.0)])
    graph = places_from_labels(kmap, {0: "a", 2: "b"})
    assert graph.place_of(1).name == "b"


def test_keyframes_no_label_reaches_are_unknown():
    kmap, _truth = _rooms_and_corridors([("room", 6), ("room", 7)])
    kmap = replace(kmap, links=[lk for lk in kmap.links if not (lk.src == 5 and lk.dst == 6)],
                   segments=np.r_[np.zeros(6), np.ones(7)].astype(np.int32))
    graph = places_from_labels(kmap, {0: "hall"})
    assert graph.names == ["hall", "unknown"]
    assert [p.kind for p in graph.places] == ["corridor", "unknown"]
    assert graph.places[1].keyframes.tolist() == list(range(6, 13))


def test_record_round_trip_and_the_check_of_the_map():
    kmap, _truth = _rooms_and_corridors([("room", 8), ("corridor", 6), ("room", 9)])
    graph = places_from_structure(kmap)
    again = PlaceGraph.from_record(graph.to_record())
    assert again.to_record() == graph.to_record()
    assert np.array_equal(again.place_of_keyframe, graph.place_of_keyframe)
    other = replace(kmap, frame_indices=kmap.frame_indices + 1)
    with pytest.raises(ValueError, match="not this one"):
        graph.check_map(other)
    assert "place1 <-> place2: 1 links" in graph.table()


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------
@pytest.mark.bad_input
@pytest.mark.parametrize("labels, message", [
    ({99: "room"}, "a label names keyframe 99, but the map has 23 keyframes"),
    ({-1: "room"}, "a label names keyframe -1"),
    ({"3": "room"}, "not a keyframe index"),
    ({3: ""}, "not a region name"),
    ({3: None}, "not a region name"),
    ({}, "no region labels"),
    ([(3, "room")], "must be a mapping"),
    ({3: "room", "spread": "x"}, "not a keyframe index"),
])
def test_bad_labels_are_one_line_errors(labels, message):
    kmap, _ = _rooms_and_corridors([("room", 8), ("corridor", 6), ("room", 9)])
    with pytest.raises(ValueError, match=message) as info:
        places_from_labels(kmap, labels)
    assert "\n" not in str(info.value)


@pytest.mark.bad_input
def test_an_unknown_spread_is_refused():
    kmap, _ = _rooms_and_corridors([("room", 6)])
    with pytest.raises(ValueError, match="spread must be 'structure' or 'graph', got 'magic'"):
        places_from_labels(kmap, {0: "a"}, spread="magic")


@pytest.mark.bad_input
def test_a_map_of_one_keyframe_has_no_structure_to_split():
    kmap = synthetic_keyframe_map(1)
    with pytest.raises(ValueError, match="the map has 1 keyframe: there is no keyframe graph"):
        places_from_structure(kmap)
    assert len(places_from_labels(kmap, {0: "room"})) == 1   # labelled, it is one place


@pytest.mark.bad_input
@pytest.mark.parametrize("change, message", [
    ({"place_of_keyframe": [0, 1]}, "frame_indices must be"),
    ({"places": []}, "at least one place"),
    ({"places": [{"name": "a", "kind": "lobby"}]}, "kind 'lobby'"),
    ({"places": [{"name": "a", "kind": "room"}, {"name": "a", "kind": "room"}]},
     "two places are named 'a'"),
    ({"place_of_keyframe": "0,0,0"}, "place_of_keyframe must be a list of integers"),
    ({"edges": [{"a": 0, "b": 0, "weight": 1.0, "links": [[0, 1]]}]}, "edges\\[0\\] must join"),
    ({"source": "guess"}, "source must be"),
    ({"places": [{"name": "a", "kind": "room"}, {"name": "b", "kind": "room"}]},
     "place 'b' has no keyframes"),
])
def test_a_bad_record_is_a_one_line_error(change, message):
    record = {"source": "labels", "params": {}, "cuts": [], "frame_indices": [0, 5, 9],
              "place_of_keyframe": [0, 0, 0], "places": [{"name": "a", "kind": "room"}],
              "edges": []}
    record.update(change)
    with pytest.raises(ValueError, match=message) as info:
        PlaceGraph.from_record(record)
    assert "\n" not in str(info.value)


# ---------------------------------------------------------------------------
# vote shares
# ---------------------------------------------------------------------------
def test_vote_share_is_the_share_of_summed_similarity_on_the_place():
    kmap, _ = _rooms_and_corridors([("room", 6), ("room", 5), ("room", 5)])
    graph = places_from_structure(kmap)
    k = len(kmap)
    sims = np.full((3, k), np.nan)
    sims[0, [0, 1, 12]] = [60.0, 20.0, 20.0]    # 80 % on place1
    sims[1, [13]] = [5.0]                       # only place3 compared
    place, share = places_of_run(graph, sims, np.array([0, 13, -1]),
                                 np.array(["localized", "ambiguous", "not_localized"]))
    assert place.tolist() == [0, 2, -1]
    assert share[0] == pytest.approx(0.8) and share[1] == pytest.approx(1.0)
    assert np.isnan(share[2])
    assert place_shares(graph, sims)[0].tolist() == pytest.approx([0.8, 0.0, 0.2])
    frame = SimpleNamespace(keyframe=12, similarities=sims[0], status="localized")
    p, s = place_of_localization(graph, frame)
    assert p.name == "place3" and s == pytest.approx(0.2)
    lost = SimpleNamespace(keyframe=None, similarities=np.full(k, np.nan), status="not_localized")
    assert place_of_localization(graph, lost)[0] is None


@pytest.mark.bad_input
@pytest.mark.parametrize("sims_shape, keyframe, message", [
    ((2, 5), [0, 1], "similarities must be \\(N, 16\\)"),
    ((2, 16), [0], "similarities has 2 rows but keyframe 1"),
    ((1, 16), [16], "outside -1..15"),
    ((1, 16), [0.5], "keyframe must be integers"),
])
def test_bad_run_arrays_are_refused(sims_shape, keyframe, message):
    kmap, _ = _rooms_and_corridors([("room", 6), ("room", 5), ("room", 5)])
    graph = places_from_structure(kmap)
    with pytest.raises(ValueError, match=message):
        places_of_run(graph, np.ones(sims_shape), np.array(keyframe))


# ---------------------------------------------------------------------------
# a simulator run with true regions
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def kidnap_site():
    """The kidnap-site study run, its map, the true region of every keyframe."""
    study = sim.simulate("kidnap-site", run="study")
    gt0 = study.groundtruth[["x", "y", "heading"]].to_numpy(float)[0]
    kmap = build_map(study, study.camera, workers=2, origin=gt0)
    regions = study.groundtruth["region"].to_numpy(str)[kmap.frame_indices]
    return study, kmap, regions


def _majority_accuracy(graph, regions):
    named, right = {}, 0
    for i, p in enumerate(graph.places):
        names, counts = np.unique(regions[p.keyframes], return_counts=True)
        named[i] = str(names[np.argmax(counts)])
        right += int(counts.max())
    return right / graph.n_keyframes, named


@pytest.mark.slow
def test_structure_of_a_simulated_map_finds_its_rooms(kidnap_site):
    study, kmap, regions = kidnap_site
    graph = places_from_structure(kmap)
    accuracy, named = _majority_accuracy(graph, regions)
    assert accuracy >= 0.9, (accuracy, graph.table())
    assert sorted(set(named.values())) == ["corridor", "roomA", "roomB"]
    assert len(graph) <= 4
    kinds = {named[i]: p.kind for i, p in enumerate(graph.places)}
    assert kinds["corridor"] == "corridor"
    # the doorways found join the regions the scene's doorways join
    found = {frozenset((named[e.a], named[e.b])) for e in graph.edges} - \
        {frozenset([r]) for r in named.values()}
    truth = {frozenset(d.between) for d in study.scene.doorways}
    assert found == truth, (found, truth)


@pytest.mark.slow
def test_one_label_per_room_names_the_rooms_of_a_simulated_map(kidnap_site):
    _study, kmap, regions = kidnap_site
    labels = {}
    for r in np.unique(regions):
        members = np.flatnonzero(regions == r)
        labels[int(members[len(members) // 2])] = str(r)
    graph = places_from_labels(kmap, labels)
    right = np.mean(np.array(graph.names)[graph.place_of_keyframe] == regions)
    assert right >= 0.9, graph.table()


@pytest.mark.slow
def test_the_room_of_localized_frames_with_its_share(kidnap_site):
    _study, kmap, regions = kidnap_site
    graph = places_from_labels(kmap, {int(i): str(r) for i, r in enumerate(regions)})
    other = sim.simulate("kidnap-site", run="localize")
    picks = np.linspace(0, len(other.groundtruth) - 1, 12).astype(int)
    frames = [other.render(int(i)) for i in picks]
    run = localize_frames(Localizer(kmap), frames, workers=1)
    place, share = places_of_run(graph, run.similarities, run.keyframe, run.status)
    truth = other.groundtruth["region"].to_numpy(str)[picks]
    got = np.array([graph.names[p] if p >= 0 else "" for p in place])
    assert np.mean(got == truth) >= 0.75, (got, truth)
    ok = place >= 0
    assert ((share[ok] > 0) & (share[ok] <= 1)).all()
