"""Tracking follows the place graph (issue 13, part 4): moves between rooms must follow it.

On the twin-mini building of ``test_tracking`` (two identical rooms on a
corridor, a map of true keyframe poses), with a place graph made from the
simulator's regions: the true graph (each room joined to the corridor), and a
cut graph where room B is joined to nothing. A hypothesis in room B then
compares only room B's keyframes, so the walk out into the corridor is not a
move of that hypothesis: the corridor is found again by the global search.
"""

from __future__ import annotations

import numpy as np
import pytest

from kfcore import sim
from kfcore.mapping.localize import Localizer
from kfcore.mapping.params import TrackerParams
from kfcore.mapping.places import Place, PlaceEdge, PlaceGraph
from kfcore.mapping.tracking import _Tracker, track_frames
from kfcore.matching.features import compute_features

from test_tracking import _errors, _frames, _truth, twin_mini_map

NAMES = ("roomA", "roomB", "corridor")


def _graph(kmap, regions, joined):
    """A place graph of the keyframes' true regions; ``joined``: the (name, name) edges."""
    place_of = np.array([NAMES.index(r) for r in regions], np.int64)
    places = tuple(Place(n, "corridor" if n == "corridor" else "room",
                         np.flatnonzero(place_of == i)) for i, n in enumerate(NAMES))
    edges = []
    xy = np.asarray(kmap.poses)[:, :2]
    for a, b in joined:
        ia, ib = sorted((NAMES.index(a), NAMES.index(b)))
        ka, kb = places[ia].keyframes, places[ib].keyframes
        d = np.hypot(*(xy[ka][:, None, :] - xy[kb][None, :, :]).transpose(2, 0, 1))
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)       # the link at the doorway
        edges.append(PlaceEdge(ia, ib, np.array([[ka[i], kb[j]]], np.int64), 1.0))
    return PlaceGraph(places=places, edges=tuple(sorted(edges, key=lambda e: (e.a, e.b))),
                      place_of_keyframe=place_of,
                      frame_indices=np.asarray(kmap.frame_indices, np.int64), source="labels")


@pytest.fixture(scope="module")
def twin(tmp_path_factory):
    scene, study, kmap = twin_mini_map(tmp_path_factory.mktemp("twin-mini-places"))
    regions = study.groundtruth["region"].to_numpy()[np.asarray(kmap.frame_indices)]
    true_graph = _graph(kmap, regions, [("roomA", "corridor"), ("roomB", "corridor")])
    cut_graph = _graph(kmap, regions, [("roomA", "corridor")])
    run = sim.simulate(scene, run="localize")
    return kmap, Localizer(kmap), true_graph, cut_graph, run


def test_a_hypothesis_compares_only_keyframes_of_places_it_can_reach(twin):
    kmap, loc, true_graph, cut_graph, run = twin
    tracker = _Tracker(loc, TrackerParams(), cut_graph)
    room_b = NAMES.index("roomB")
    # a frame in the corridor just outside room B's doorway, the hypothesis last in room B
    regions = run.groundtruth["region"].to_numpy()
    truth = _truth(run)
    i = int(np.flatnonzero(regions == "corridor")[0])
    last = truth[i - 1]
    img = run.render(i)
    feats = compute_features(loc.check_frame(img), loc.params)
    placed = tracker.explain(last, 0.0, i, 1.0 / 3.0, img, feats, place=room_b)
    reachable = set(np.flatnonzero(cut_graph.place_of_keyframe == room_b).tolist())
    if placed is not None:
        assert set(placed.compared.tolist()) <= reachable
        assert cut_graph.place_of_keyframe[placed.keyframe] == room_b
    # the same frame with the true graph may use the corridor's keyframes
    open_tracker = _Tracker(loc, TrackerParams(), true_graph)
    placed_open = open_tracker.explain(last, 0.0, i, 1.0 / 3.0, img, feats, place=room_b)
    assert placed_open is not None
    compared = set(placed_open.compared.tolist())
    corridor = set(np.flatnonzero(true_graph.place_of_keyframe == NAMES.index("corridor")))
    assert compared & corridor, "the corridor's keyframes are reachable from room B"


def test_tracking_with_the_place_graph_keeps_its_figures(twin):
    kmap, loc, true_graph, cut_graph, run = twin
    frames = _frames(run)
    truth = _truth(run)
    stamps = run.groundtruth["timestamp"].to_numpy()
    tracked = track_frames(loc, frames, timestamps=stamps, places=true_graph)
    assert tracked.place_graph_used
    err = _errors(tracked, truth)
    assert tracked.localized.mean() >= 0.9
    assert not (err[tracked.localized] > 0.5).any(), err[tracked.localized].max()
    # every move between consecutive placed frames follows the graph
    adj = true_graph.adjacency()
    kf = tracked.keyframe
    placed = np.flatnonzero(tracked.localized)
    for a, b in zip(placed[:-1], placed[1:]):
        pa, pb = true_graph.place_of_keyframe[kf[a]], true_graph.place_of_keyframe[kf[b]]
        assert adj[pa, pb], (a, b, NAMES[pa], NAMES[pb])


def _moves(run, graph):
    """(place, place) of consecutive placed frames of the same tracked hypothesis."""
    kf, track = run.keyframe, run.track
    placed = np.flatnonzero(run.localized)
    return [(graph.place_of_keyframe[kf[a]], graph.place_of_keyframe[kf[b]])
            for a, b in zip(placed[:-1], placed[1:]) if b == a + 1 and track[a] == track[b]]


def test_a_move_the_graph_does_not_allow_is_not_a_move_of_one_hypothesis(twin):
    kmap, loc, true_graph, cut_graph, run = twin
    frames = _frames(run)
    stamps = run.groundtruth["timestamp"].to_numpy()
    room_b, corridor = NAMES.index("roomB"), NAMES.index("corridor")
    open_run = track_frames(loc, frames, timestamps=stamps, places=true_graph)
    cut_run = track_frames(loc, frames, timestamps=stamps, places=cut_graph)
    # the walk out of room B into the corridor is one hypothesis's move on the true graph
    assert (room_b, corridor) in _moves(open_run, true_graph)
    # on the cut graph no hypothesis makes it (room B's keyframes, which see the corridor
    # through the doorway, may still place those frames); nothing is placed wrongly
    moves = _moves(cut_run, cut_graph)
    assert all(cut_graph.adjacency()[a, b] for a, b in moves)
    assert (room_b, corridor) not in moves
    err = _errors(cut_run, _truth(run))
    assert cut_run.localized.mean() >= 0.5
    assert not (err[cut_run.localized] > 0.5).any(), err[cut_run.localized].max()


def test_a_place_graph_of_another_map_is_refused(twin):
    kmap, loc, true_graph, _, run = twin
    other = PlaceGraph(places=(Place("all", "room", np.arange(3)),), edges=(),
                       place_of_keyframe=np.zeros(3, np.int64),
                       frame_indices=np.arange(3, dtype=np.int64), source="labels")
    with pytest.raises(ValueError, match="not this one"):
        track_frames(loc, _frames(run)[:3], places=other)
    with pytest.raises(ValueError, match="places must be a PlaceGraph"):
        track_frames(loc, _frames(run)[:3], places={"a": 1})
