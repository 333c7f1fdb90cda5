"""AnnotationState: every change written to the store at once, two sessions lose nothing."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from kfcore import Annotations
from workbench.state import AnnotationState, MapState


@pytest.fixture
def ann(map_copy):
    m = MapState()
    assert m.open(map_copy), m.message
    return AnnotationState(m)


def test_each_action_is_in_the_store_at_once(ann, map_copy):
    ann.set_label(1, "room 1")
    ann.set_decision(2, False)
    sid = ann.add_sign("fire exit", keyframe=0, u=100.0, v=50.0)
    ann.add_sign("door", x=1.5, y=2.0)
    ann.add_note("lamp flickers", keyframe=1)
    assert ann.ok, ann.message
    fresh = Annotations(map_copy)                 # what a reload / restart reads
    assert fresh.labels() == {1: "room 1"}
    assert fresh.decisions() == {2: False}
    names = {s["name"] for s in fresh.signs()}
    assert names == {"fire exit", "door"}
    assert [n["text"] for n in fresh.notes()] == ["lamp flickers"]
    assert isinstance(sid, str) and any(s["id"] == sid for s in ann.signs)
    assert ann.labels == {1: "room 1"}            # the state shows what the store holds


def test_clearing_a_label_and_removing_items(ann, map_copy):
    ann.set_label(0, "corridor")
    ann.set_label(0, "  ")                       # empty label clears it
    assert ann.labels == {}
    sid = ann.add_sign("x", keyframe=0, u=1.0, v=2.0)
    ann.remove_sign(sid)
    assert ann.signs == [] and Annotations(map_copy).signs() == []


def test_bad_input_is_a_message_not_an_exception(ann):
    assert ann.set_label(99, "room") is None      # keyframe out of range
    assert not ann.ok and "99" in ann.message
    assert ann.add_sign("", keyframe=0, u=1.0, v=1.0) is None
    assert not ann.ok
    assert ann.add_sign("s", x=float("nan"), y=1.0) is None
    assert not ann.ok


def test_two_sessions_lose_nothing(map_copy):
    m1, m2 = MapState(), MapState()
    m1.open(map_copy)
    m2.open(map_copy)
    a1, a2 = AnnotationState(m1), AnnotationState(m2)
    for i in range(5):
        a1.add_sign(f"one-{i}", x=float(i), y=0.0)
        a2.add_sign(f"two-{i}", x=float(i), y=1.0)
    a1.set_label(0, "from one")
    a2.set_label(1, "from two")
    a1.refresh()
    names = {s["name"] for s in a1.signs}
    assert names == {f"one-{i}" for i in range(5)} | {f"two-{i}" for i in range(5)}
    assert a1.labels == {0: "from one", 1: "from two"} == a2.labels


def test_export_csv_and_json(ann, tmp_path):
    ann.set_label(0, "room 2")
    ann.add_note("hello")
    j = ann.export(tmp_path / "a.json")
    c = ann.export(tmp_path / "a.csv")
    data = json.loads(j.read_text())
    assert "room 2" in json.dumps(data)
    table = pd.read_csv(c)
    assert "kind" in table.columns and len(table) == 2
    assert ann.export(tmp_path / "a.txt") is None and ".csv" in ann.message


def test_no_map_open():
    a = AnnotationState(MapState())
    assert a.set_label(0, "x") is None and "open a map" in a.message


def test_author_is_recorded(map_copy):
    m = MapState()
    m.open(map_copy)
    a = AnnotationState(m, author="alice")
    a.add_note("checked the corridor")
    a.author = "bob"
    a.add_note("checked the rooms")
    by = {n["text"]: n["author"] for n in Annotations(map_copy).notes()}
    assert by == {"checked the corridor": "alice", "checked the rooms": "bob"}
