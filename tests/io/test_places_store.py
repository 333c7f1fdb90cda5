"""The place graph in the map store (kfcore.io.places_store): round trip, atomic writes, bad groups."""

from __future__ import annotations

from dataclasses import replace
import json
import os
from pathlib import Path
import shutil

import numpy as np
import pytest
import zarr

from kfcore.io.places_store import (PLACES_GROUP, carry_places, has_places, load_places,
                                    remove_places, save_places)
from kfcore.io.store import StoreError, load_map, save_map, verify_store
from kfcore.keyframe_map import MapLink, synthetic_keyframe_map
from kfcore.mapping.places import PlaceGraph, places_from_labels, places_from_structure


def _two_rooms(k=12):
    base = synthetic_keyframe_map(k, seed=3)
    half = k // 2
    links = [MapLink(src=a, dst=b, relative_pose=np.zeros(3), n_points=40, residual_px=0.5,
                     similarity=100.0)
             for lo, hi in ((0, half), (half, k)) for a in range(lo, hi) for b in range(a + 1, hi)]
    links.append(MapLink(src=half - 1, dst=half, relative_pose=np.zeros(3), n_points=40,
                         residual_px=0.5, similarity=100.0))
    return replace(base, links=links, segments=np.zeros(k, np.int32))


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    return save_map(_two_rooms(), tmp_path_factory.mktemp("tpl") / "site.zarr")


@pytest.fixture
def store(tmp_path, template) -> Path:
    return Path(shutil.copytree(template, tmp_path / "site.zarr"))


@pytest.fixture
def graph(store) -> PlaceGraph:
    return places_from_structure(load_map(store))


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob(".*"))


def test_round_trip_keeps_the_map_readable(store, graph):
    assert load_places(store) is None and not has_places(store)
    where = save_places(store, graph)
    assert where == store / PLACES_GROUP and has_places(store)
    again = PlaceGraph.from_record(load_places(store))
    assert again.to_record() == graph.to_record()
    assert len(again) == 2 and again.adjacent("place1", "place2")
    # the rest of the store is untouched and still loads; plain zarr reads the group
    load_map(store)
    verify_store(store)
    attrs = zarr.open_group(str(store), mode="r")[PLACES_GROUP].attrs
    assert attrs["kfmap_places"] == {"schema_version": 1} and attrs["source"] == "structure"
    assert _hidden(store) == []


def test_a_second_save_replaces_the_graph_whole(store, graph):
    save_places(store, graph)
    kmap = load_map(store)
    labelled = places_from_labels(kmap, {0: "office", 11: "hall"})
    save_places(store, labelled.to_record())      # a record is accepted too
    got = PlaceGraph.from_record(load_places(store))
    assert got.source == "labels" and got.names == ["office", "hall"]
    assert _hidden(store) == []
    assert remove_places(store) is True and remove_places(store) is False
    assert load_places(store) is None


def test_a_failed_write_leaves_the_old_graph(store, graph, monkeypatch):
    save_places(store, graph)
    before = (store / PLACES_GROUP / "zarr.json").read_bytes()
    labelled = places_from_labels(load_map(store), {0: "office"})

    def broken(src, dst):
        raise OSError(28, "No space left on device", str(dst))

    monkeypatch.setattr(os, "replace", broken)
    with pytest.raises(OSError):
        save_places(store, labelled)
    monkeypatch.undo()
    assert (store / PLACES_GROUP / "zarr.json").read_bytes() == before
    assert _hidden(store) == []


def test_a_rebuilt_map_does_not_take_the_old_places(store, graph):
    save_places(store, graph)
    kmap = load_map(store)
    other = replace(kmap, frame_indices=kmap.frame_indices + 1)
    shutil.rmtree(store)
    save_map(other, store)
    shutil.copytree(store.parent / "site.zarr", store.parent / "copy.zarr")
    # the group copied into a map of other keyframes is refused, naming the reason
    (store / PLACES_GROUP).mkdir()
    (store / PLACES_GROUP / "zarr.json").write_text(json.dumps(
        {"zarr_format": 3, "node_type": "group",
         "attributes": {**graph.to_record(), "kfmap_places": {"schema_version": 1}}}))
    with pytest.raises(StoreError, match="made for another map"):
        load_places(store)
    with pytest.raises(StoreError, match="made for another map"):
        save_places(store.parent / "copy.zarr", graph)


def test_carry_places_keeps_them_only_for_the_same_keyframes(store, graph, tmp_path):
    save_places(store, graph)
    kmap = load_map(store)
    same = save_map(replace(kmap, poses=kmap.poses + 1.0), tmp_path / "same.zarr")
    data = carry_places(store, same)
    assert data == (store / PLACES_GROUP / "zarr.json").read_bytes()
    assert PlaceGraph.from_record(load_places(same)).to_record() == graph.to_record()
    assert carry_places(store, same, unless_same_as=data) == data      # unchanged: no copy
    rebuilt = save_map(replace(kmap, frame_indices=kmap.frame_indices * 2),
                       tmp_path / "rebuilt.zarr")
    assert carry_places(store, rebuilt) is None and load_places(rebuilt) is None
    (store / PLACES_GROUP / "zarr.json").write_text("garbage")
    fresh = save_map(kmap, tmp_path / "fresh.zarr")
    assert carry_places(store, fresh) is None and load_places(fresh) is None
    assert carry_places(tmp_path / "nowhere", fresh) is None


def _write_group(store: Path, doc) -> None:
    group = store / PLACES_GROUP
    group.mkdir(exist_ok=True)
    data = doc if isinstance(doc, bytes) else json.dumps(doc).encode()
    (group / "zarr.json").write_bytes(data)


def _doc(graph, **changes):
    attrs = {**graph.to_record(), "kfmap_places": {"schema_version": 1}}
    for key, value in changes.items():
        if value is None:
            attrs.pop(key)
        else:
            attrs[key] = value
    return {"zarr_format": 3, "node_type": "group", "attributes": attrs}


GARBAGE = {
    "not JSON": (lambda g: b"\x00garbage{", "is not JSON"),
    "an array": (lambda g: {**_doc(g), "node_type": "array"}, "not zarr 3 group metadata"),
    "zarr v2": (lambda g: {"zarr_format": 2}, "not zarr 3 group metadata"),
    "attributes a list": (lambda g: {"zarr_format": 3, "node_type": "group", "attributes": [1]},
                          "attributes are not a mapping"),
    "no schema": (lambda g: _doc(g, kfmap_places=None), "no kfmap_places schema_version"),
    "newer schema": (lambda g: _doc(g, kfmap_places={"schema_version": 9}),
                     "newer than this software reads"),
    "no edges": (lambda g: _doc(g, edges=None), "missing edges"),
    "short place_of_keyframe": (lambda g: _doc(g, place_of_keyframe=[0, 1]),
                                "place_of_keyframe has 2 values but the map has 12 keyframes"),
    "text place_of_keyframe": (lambda g: _doc(g, place_of_keyframe="0" * 12),
                               "place_of_keyframe is not a list of integers"),
    "place out of range": (lambda g: _doc(g, place_of_keyframe=[7] * 12),
                           "place_of_keyframe holds a value outside 0..1"),
    "place without a name": (lambda g: _doc(g, places=[{"kind": "room"}, {"name": "b"}]),
                             "places\\[0\\] is not a {name, kind} record"),
    "no places": (lambda g: _doc(g, places=[]), "places is not a non-empty list"),
    "edges a dict": (lambda g: _doc(g, edges={"a": 0}), "edges is not a list of records"),
}


@pytest.mark.bad_input
@pytest.mark.parametrize("case", sorted(GARBAGE))
def test_a_places_group_with_garbage_is_a_one_line_error(store, graph, case):
    make, message = GARBAGE[case]
    _write_group(store, make(graph))
    with pytest.raises(StoreError, match=message) as info:
        load_places(store)
    assert "\n" not in str(info.value) and str(store) in str(info.value)


@pytest.mark.bad_input
def test_a_record_that_passes_the_store_but_not_the_graph_is_a_value_error(store, graph):
    # the store checks types and sizes; the graph checks the edges against the places
    bad = _doc(graph, edges=[{"a": 0, "b": 1, "weight": 1.0, "links": [[0, 1]]}])
    _write_group(store, bad)
    record = load_places(store)
    with pytest.raises(ValueError, match="edges\\[0\\] has a link whose keyframes are not in"):
        PlaceGraph.from_record(record)


@pytest.mark.bad_input
def test_a_places_group_that_is_a_file_or_a_link_is_refused(store, graph, tmp_path):
    (store / PLACES_GROUP).write_text("x")
    with pytest.raises(StoreError, match="places is not a folder"):
        save_places(store, graph)
    (store / PLACES_GROUP).unlink()
    target = tmp_path / "elsewhere"
    target.mkdir()
    (store / PLACES_GROUP).symlink_to(target)
    with pytest.raises(StoreError, match="symbolic link"):
        load_places(store)
    with pytest.raises(StoreError, match="not a folder"):
        save_places(store, graph)
    assert list(target.iterdir()) == []


@pytest.mark.bad_input
@pytest.mark.parametrize("what", ["a list", "a string"])
def test_saving_something_else_than_a_graph_is_refused(store, what):
    with pytest.raises(ValueError, match="save_places needs a PlaceGraph"):
        save_places(store, [1, 2] if what == "a list" else "graph")
    assert not has_places(store)


@pytest.mark.bad_input
def test_saving_into_something_else_than_a_map_store_is_refused(tmp_path, graph):
    with pytest.raises(StoreError, match="no such map store"):
        save_places(tmp_path / "nothing.zarr", graph)
    assert not (tmp_path / "nothing.zarr").exists()


def test_save_map_keeps_the_place_graph_of_the_same_keyframes_and_drops_a_stale_one(tmp_path):
    """Re-saving a map (same keyframes) keeps places/; a map with other keyframes drops it."""
    from dataclasses import replace as _replace

    from kfcore.io import has_places, load_places, save_map, save_places
    from kfcore.keyframe_map import synthetic_keyframe_map
    from kfcore.mapping import places_from_structure

    kmap = synthetic_keyframe_map(12, seed=5)
    path = save_map(kmap, tmp_path / "m.zarr")
    graph = places_from_structure(kmap)
    save_places(path, graph)
    before = load_places(path)
    save_map(_replace(kmap, poses=kmap.poses + 0.5), path, overwrite=True)
    assert has_places(path) and load_places(path) == before
    save_map(_replace(kmap, frame_indices=kmap.frame_indices * 3), path, overwrite=True)
    assert not has_places(path)
