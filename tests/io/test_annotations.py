"""Annotations in the map store: per-item writes, validation, reload, concurrency, export."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
import shutil
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

from kfcore.io.annotations import ANNOTATION_KINDS, CSV_COLUMNS, Annotations
from kfcore.keyframe_map import synthetic_keyframe_map
from kfcore.io.store import StoreError, save_map

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    return save_map(synthetic_keyframe_map(60, seed=2), tmp_path_factory.mktemp("tpl") / "site.zarr")


@pytest.fixture
def store_path(tmp_path, template) -> Path:
    return Path(shutil.copytree(template, tmp_path / "site.zarr"))


@pytest.fixture
def ann(store_path) -> Annotations:
    return Annotations(store_path, author="alice")


def test_new_store_has_an_empty_annotations_group(store_path, ann):
    for kind in ANNOTATION_KINDS:
        meta = json.loads((store_path / "annotations" / kind / "zarr.json").read_text())
        assert meta["node_type"] == "group"
    assert ann.labels() == {} and ann.decisions() == {} and ann.signs() == [] and ann.notes() == []
    assert len(ann) == 0


def test_labels_and_decisions(ann):
    ann.set_label(3, "room 1")
    ann.set_label(np.int64(10), "  corridor 2 ")
    ann.set_label(3, "room 2")  # replaces
    assert ann.labels() == {3: "room 2", 10: "corridor 2"}
    assert ann.clear_label(3) is True and ann.clear_label(3) is False
    assert ann.labels() == {10: "corridor 2"}
    ann.set_decision(0, True)
    ann.set_decision(59, False)
    assert ann.decisions() == {0: True, 59: False}
    assert ann.clear_decision(0) is True
    assert ann.decisions() == {59: False}


def test_records_carry_author_and_times(ann):
    ann.set_label(5, "room")
    first = ann.to_records()["labels"][0]
    ann.set_label(5, "hall")
    second = ann.to_records()["labels"][0]
    assert first["author"] == second["author"] == "alice"
    assert second["created"] == first["created"] and second["written"] >= first["written"]
    assert second["written"].endswith("+00:00")
    assert Annotations(ann.path).add_note("anonymous") and \
        Annotations(ann.path).notes()[0]["author"] is None


def test_signs(ann):
    a = ann.add_sign("fire exit", keyframe=4, u=10.5, v=20)
    b = ann.add_sign("door 12", x=1.25, y=-3.5)
    c = ann.add_sign("both", keyframe=1, u=0, v=0, x=0.0, y=0.0)
    assert len({a, b, c}) == 3
    signs = {s["id"]: s for s in ann.signs()}
    assert signs[a]["keyframe"] == 4 and signs[a]["u"] == 10.5 and signs[a]["x"] is None
    assert signs[b]["keyframe"] is None and (signs[b]["x"], signs[b]["y"]) == (1.25, -3.5)
    updated = ann.update_sign(a, name="fire exit 2", x=2.0, y=2.0)
    assert updated["name"] == "fire exit 2" and updated["u"] == 10.5 and updated["x"] == 2.0
    assert {s["id"]: s for s in ann.signs()}[a]["name"] == "fire exit 2"
    ann.remove_sign(b)
    assert sorted(s["id"] for s in ann.signs()) == sorted([a, c])
    with pytest.raises(ValueError, match="no sign with id"):
        ann.remove_sign(b)
    with pytest.raises(ValueError, match="no sign with id"):
        ann.update_sign(b, name="x")
    with pytest.raises(ValueError, match="unknown sign field"):
        ann.update_sign(a, colour="red")
    with pytest.raises(ValueError, match="outside the 64x48 keyframe image"):
        ann.update_sign(a, u=1000.0)


def test_notes(ann):
    n1 = ann.add_note("lamp out")
    n2 = ann.add_note("door open", keyframe=7)
    assert [(n["id"], n["text"], n["keyframe"]) for n in ann.notes()] == \
        [(n1, "lamp out", None), (n2, "door open", 7)]
    ann.remove_note(n1)
    assert [n["id"] for n in ann.notes()] == [n2]
    with pytest.raises(ValueError, match="no note with id"):
        ann.remove_note(n1)


@pytest.mark.parametrize("call,message", [
    (lambda a: a.set_label(60, "room"), "keyframe 60 is out of range: the map has 60 keyframes"),
    (lambda a: a.set_label(-1, "room"), "out of range"),
    (lambda a: a.set_label(1.0, "room"), "integer keyframe index"),
    (lambda a: a.set_label(True, "room"), "integer keyframe index"),
    (lambda a: a.set_label(1, ""), "region must be a non-empty string"),
    (lambda a: a.set_label(1, "   "), "region must be a non-empty string"),
    (lambda a: a.set_label(1, None), "region must be a non-empty string"),
    (lambda a: a.set_decision(1, 1), "accepted must be True or False"),
    (lambda a: a.set_decision(99, True), "out of range"),
    (lambda a: a.add_sign("", x=0, y=0), "sign name must be a non-empty string"),
    (lambda a: a.add_sign("s"), "a sign needs a place"),
    (lambda a: a.add_sign("s", keyframe=1), "a sign needs a place"),
    (lambda a: a.add_sign("s", keyframe=1, u=3), "needs both u and v"),
    (lambda a: a.add_sign("s", x=3), "needs both x and y"),
    (lambda a: a.add_sign("s", u=3, v=4), "give the keyframe too"),
    (lambda a: a.add_sign("s", keyframe=1, u=float("nan"), v=4), "u must be finite"),
    (lambda a: a.add_sign("s", x=0, y=float("inf")), "y must be finite"),
    (lambda a: a.add_sign("s", x="1", y=0), "x must be a number"),
    (lambda a: a.add_sign("s", keyframe=1, u=64, v=4), "outside the 64x48 keyframe image"),
    (lambda a: a.add_sign("s", keyframe=1, u=3, v=-1), "outside"),
    (lambda a: a.add_sign("s", keyframe=70, x=0, y=0), "sign keyframe 70 is out of range"),
    (lambda a: a.add_note(""), "note text must be a non-empty string"),
    (lambda a: a.add_note("x", keyframe=60), "note keyframe 60 is out of range"),
])
def test_bad_input_is_a_clear_value_error(ann, call, message):
    with pytest.raises(ValueError, match=message):
        call(ann)
    assert len(ann) == 0  # nothing half-written


def test_ids_are_never_paths(store_path, ann):
    sid = ann.add_sign("exit", x=0, y=0)
    for bad in ("../../keyframes", "sign-../../keyframes", "note-0abc", "", None, sid + "/x"):
        with pytest.raises(ValueError, match="is not a sign id"):
            ann.remove_sign(bad)
        with pytest.raises(ValueError, match="is not a sign id"):
            ann.update_sign(bad, name="x")
    with pytest.raises(ValueError, match="is not a note id"):
        ann.remove_note("../../links")
    assert (store_path / "keyframes" / "image").is_dir() and (store_path / "links").is_dir()
    assert [s["id"] for s in ann.signs()] == [sid]


def test_not_a_map_store(tmp_path):
    with pytest.raises(StoreError, match="no such map store"):
        Annotations(tmp_path / "missing.zarr")
    (tmp_path / "plain").mkdir()
    with pytest.raises(StoreError, match="not a zarr store"):
        Annotations(tmp_path / "plain")
    save_map(synthetic_keyframe_map(2), tmp_path / "m.zarr")
    with pytest.raises(ValueError, match="author must be a non-empty string"):
        Annotations(tmp_path / "m.zarr", author="")


def test_survive_reload_and_save_over(store_path, ann):
    ann.set_label(2, "room 1")
    ann.set_decision(2, True)
    sign = ann.add_sign("exit", keyframe=2, u=5, v=6)
    note = ann.add_note("hello")
    records = ann.to_records()
    assert Annotations(store_path).to_records() == records  # a new object (a restarted server)
    save_map(synthetic_keyframe_map(60, seed=9), store_path, overwrite=True)
    again = Annotations(store_path)
    assert again.to_records() == records
    assert [s["id"] for s in again.signs()] == [sign] and [n["id"] for n in again.notes()] == [note]


def test_each_item_is_its_own_node_readable_by_plain_zarr(store_path, ann):
    import zarr

    ann.set_label(8, "corridor")
    sid = ann.add_sign("exit", x=1, y=2)
    assert (store_path / "annotations" / "labels" / "8" / "zarr.json").is_file()
    assert (store_path / "annotations" / "signs" / sid / "zarr.json").is_file()
    root = zarr.open_group(str(store_path), mode="r")
    assert dict(root["annotations/labels/8"].attrs)["region"] == "corridor"
    assert dict(root[f"annotations/signs/{sid}"].attrs)["x"] == 1.0
    # no temporary files are left behind
    assert not [p for p in (store_path / "annotations").rglob(".*")]


CONCURRENT_WRITER = textwrap.dedent("""
    import sys
    from kfcore.io.annotations import Annotations

    path, who, start = sys.argv[1], sys.argv[2], int(sys.argv[3])
    ann = Annotations(path, author=who)
    sys.stdout.write("ready\\n"); sys.stdout.flush()
    sys.stdin.readline()  # start together
    for i in range(50):
        k = start + (i % 25)
        kind = i % 4
        if kind == 0:
            ann.set_label(k, f"{who} region {i}")
        elif kind == 1:
            ann.add_sign(f"{who} sign {i}", keyframe=k, u=1.0 + i, v=2.0)
        elif kind == 2:
            ann.add_note(f"{who} note {i}", keyframe=k)
        else:
            ann.set_decision(k, i % 8 == 3)
    print("done")
""")


def test_two_processes_annotating_at_once_lose_nothing(tmp_path, store_path):
    script = tmp_path / "writer.py"
    script.write_text(CONCURRENT_WRITER)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    procs = [subprocess.Popen([sys.executable, str(script), str(store_path), who, str(start)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=env)
             for who, start in (("alice", 0), ("bob", 30))]
    for p in procs:
        assert p.stdout.readline().strip() == "ready", p.stderr.read()
    for p in procs:
        p.stdin.write("go\n")
        p.stdin.flush()
    for p in procs:
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0 and out.strip() == "done", err
    ann = Annotations(store_path)
    # per writer: 13 labels (i = 0, 4, ... 48 on 13 distinct keyframes), 12 signs, 12 notes,
    # 13 decisions -> 50 items each
    expected_labels = {start + (i % 25): f"{who} region {i}"
                       for who, start in (("alice", 0), ("bob", 30)) for i in range(0, 50, 4)}
    assert ann.labels() == expected_labels
    signs = ann.signs()
    notes = ann.notes()
    assert sorted(s["name"] for s in signs) == sorted(
        f"{who} sign {i}" for who in ("alice", "bob") for i in range(1, 50, 4))
    assert sorted(n["text"] for n in notes) == sorted(
        f"{who} note {i}" for who in ("alice", "bob") for i in range(2, 50, 4))
    assert len(ann.decisions()) == 2 * len(range(3, 50, 4))
    assert {s["author"] for s in signs} == {"alice", "bob"}
    assert len(ann) == 2 * (13 + 12 + 12 + 13)


def test_a_reader_never_sees_half_an_item(ann):
    """One thread rewrites a label 100 times with a long text; another reads all the while."""
    stop = threading.Event()
    seen, errors = set(), []

    def reader():
        while not stop.is_set():
            try:
                seen.update(ann.labels().values())
            except Exception as exc:  # a torn read would show here
                errors.append(exc)

    t = threading.Thread(target=reader)
    t.start()
    texts = [f"region {i} " + "x" * 4000 for i in range(100)]
    try:
        for text in texts:
            ann.set_label(0, text)
    finally:
        stop.set()
        t.join()
    assert errors == []
    assert seen <= {t.strip() for t in texts} and seen
    assert ann.labels() == {0: texts[-1].strip()}


def test_export_json_and_csv(tmp_path, ann):
    ann.set_label(1, "room, with comma")
    ann.set_decision(1, False)
    sid = ann.add_sign("exit", keyframe=1, u=3, v=4, x=0.5, y=0.25)
    nid = ann.add_note('line one\nline "two"')
    data = json.loads(ann.export_json(tmp_path / "ann.json").read_text())
    assert data == ann.to_records()
    assert [s["id"] for s in data["signs"]] == [sid]
    with open(ann.export_csv(tmp_path / "ann.csv"), newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0].keys()) == CSV_COLUMNS
    by_kind = {r["kind"]: r for r in rows}
    assert set(by_kind) == {"label", "decision", "sign", "note"} and len(rows) == 4
    assert by_kind["label"]["region"] == "room, with comma" and by_kind["label"]["keyframe"] == "1"
    assert by_kind["decision"]["accepted"] == "False"
    assert (by_kind["sign"]["id"], float(by_kind["sign"]["u"]), float(by_kind["sign"]["y"])) == \
        (sid, 3.0, 0.25)
    assert by_kind["note"]["id"] == nid and by_kind["note"]["text"] == 'line one\nline "two"'
    assert by_kind["note"]["keyframe"] == "" and by_kind["note"]["author"] == "alice"


NOTE_WRITER = textwrap.dedent("""
    import sys, time
    from kfcore.io.annotations import Annotations

    ann = Annotations(sys.argv[1], author="workbench")
    sys.stdout.write("ready\\n"); sys.stdout.flush()
    sys.stdin.readline()
    for i in range(60):
        ann.add_note(f"note {i}")
        if i % 3 == 0:
            ann.set_label(i % 60, f"label {i}")
        time.sleep(0.01)
    print("done")
""")


def test_annotating_while_another_process_saves_the_map_loses_nothing(tmp_path, store_path):
    """A real race: one process writes items while this one saves the map over itself three times."""
    script = tmp_path / "notes.py"
    script.write_text(NOTE_WRITER)
    proc = subprocess.Popen([sys.executable, str(script), str(store_path)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
    proc.stdin.write("go\n")
    proc.stdin.flush()
    saves = overlapping = 0
    while proc.poll() is None or saves < 3:
        overlapping += proc.poll() is None
        save_map(synthetic_keyframe_map(60, seed=saves), store_path, overwrite=True)
        saves += 1
    assert overlapping >= 1  # at least one save ran while the other process was writing
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0 and out.strip() == "done", err
    ann = Annotations(store_path)
    assert sorted(n["text"] for n in ann.notes()) == sorted(f"note {i}" for i in range(60))
    assert ann.labels() == {i: f"label {i}" for i in range(0, 60, 3)}
    assert not [p for p in store_path.parent.iterdir() if p.name.startswith(".")]
