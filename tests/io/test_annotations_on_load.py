"""Annotations validated on load: a malformed item is skipped and reported, never returned.

A shared map can hold items written by any program. The readers
(``labels``, ``decisions``, ``signs``, ``notes``, ``to_records``) return only
records the writer could have made, and ``skipped()`` / ``to_records()["skipped"]``
give ``(item path, problem)`` for the others.
"""

from __future__ import annotations

import json
from pathlib import Path
import shutil

from hypothesis import HealthCheck, given, settings, strategies as st
import pytest

from kfcore.io.annotations import ANNOTATION_KINDS, Annotations
from kfcore.io.store import save_map
from kfcore.keyframe_map import synthetic_keyframe_map

K = 12          # keyframes of the test map
XSS = "<img src=x onerror=alert(1)>"


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    return save_map(synthetic_keyframe_map(K, seed=3), tmp_path_factory.mktemp("tpl") / "m.zarr")


@pytest.fixture
def store(tmp_path, template) -> Path:
    return Path(shutil.copytree(template, tmp_path / "m.zarr"))


def put(store: Path, kind: str, folder: str, record=None, raw: bytes | None = None) -> str:
    item = store / "annotations" / kind / folder
    item.mkdir(parents=True)
    data = raw if raw is not None else json.dumps(
        {"zarr_format": 3, "node_type": "group", "attributes": record}).encode()
    (item / "zarr.json").write_bytes(data)
    return f"annotations/{kind}/{folder}"


def label(k=3, **over):
    return {"kind": "label", "id": str(k), "keyframe": k, "region": "room", "author": None,
            "created": "2026-01-01T00:00:00.000+00:00", "written": "2026-01-01T00:00:00.000+00:00",
            **over}


def note(i="note-0a", **over):
    return {"kind": "note", "id": i, "text": "t", "keyframe": None, "author": None, **over}


def sign(i="sign-0b", **over):
    return {"kind": "sign", "id": i, "name": "exit", "keyframe": None, "u": None, "v": None,
            "x": 1.0, "y": 2.0, **over}


def decision(k=4, **over):
    return {"kind": "decision", "id": str(k), "keyframe": k, "accepted": True, **over}


MALFORMED = [  # (kind, folder, record, words of the problem)
    ("notes", "note-0a", note(i=XSS), "is not a note id"),
    ("notes", XSS, note(i=XSS), "is not a note id"),
    ("notes", "note-0a", note(keyframe=XSS), "not an integer keyframe"),
    ("notes", "note-0a", note(keyframe=K), "out of range"),
    ("notes", "note-0a", note(keyframe=-1), "out of range"),
    ("notes", "note-0a", note(keyframe=True), "not an integer keyframe"),
    ("notes", "note-0a", note(keyframe=1.0), "not an integer keyframe"),
    ("notes", "note-0a", note(text=["x"]), "text"),
    ("notes", "note-0a", note(text="   "), "text"),
    ("notes", "note-0b", note(i="note-0a"), "folder name"),
    ("notes", "note-0a", note(kind="sign"), "kind"),
    ("notes", "note-0a", note(author=7), "author"),
    ("notes", "note-0a", note(created=12), "created"),
    ("labels", "3", label(keyframe=XSS), "not an integer keyframe"),
    ("labels", "3", label(id=XSS), "is not its keyframe"),
    ("labels", "99", label(k=99), "out of range"),
    ("labels", "3", label(region=None), "region"),
    ("labels", "03", label(id="03"), "is not its keyframe"),
    ("decisions", "4", decision(accepted=XSS), "accepted"),
    ("decisions", "4", decision(accepted=1), "accepted"),
    ("decisions", "4", decision(keyframe=None), "not an integer keyframe"),
    ("signs", "sign-0b", sign(i=XSS), "is not a sign id"),
    ("signs", "sign-0b", sign(name=XSS * 0), "name"),
    ("signs", "sign-0b", sign(x=XSS), "x must be a number"),
    ("signs", "sign-0b", sign(x=True), "x must be a number"),
    ("signs", "sign-0b", sign(y=None), "both"),
    ("signs", "sign-0b", sign(x=None, y=None), "no place"),
    ("signs", "sign-0b", sign(keyframe=0, u=1e9, v=0.0), "outside"),
    ("signs", "sign-0b", sign(u=1.0, v=1.0), "no keyframe"),
    ("signs", "sign-0b", sign(keyframe=XSS, u=1.0, v=1.0), "not an integer keyframe"),
    ("signs", "sign-0b", "a string, not an object", "not a JSON object"),
    ("signs", "sign-0b", None, "not a JSON object"),
]


@pytest.mark.bad_input
@pytest.mark.parametrize("kind,folder,record,words", MALFORMED)
def test_a_malformed_item_is_skipped_and_reported(store, kind, folder, record, words):
    ann = Annotations(store)
    ann.set_label(0, "kept")                          # a valid item of every kind stays
    ann.set_decision(1, False)
    ann.add_sign("kept", x=0.0, y=0.0)
    ann.add_note("kept")
    where = put(store, kind, folder, record)
    skipped = ann.skipped()
    assert [p for p, _ in skipped] == [where]
    problem = skipped[0][1]
    assert words in problem and "\n" not in problem and len(problem) < 200, problem
    records = ann.to_records()
    assert records["skipped"] == skipped
    assert ann.labels() == {0: "kept"} and ann.decisions() == {1: False}
    assert [s["name"] for s in ann.signs()] == ["kept"]
    assert [n["text"] for n in ann.notes()] == ["kept"]
    assert json.loads(json.dumps(records))["skipped"] == [list(s) for s in skipped]


@pytest.mark.bad_input
@pytest.mark.parametrize("raw,words", [(b"{not json", "not a JSON document"),
                                       (b"\xff\xfe", "not a JSON document"),
                                       (b"[1, 2]", "not a JSON object"),
                                       (b'{"attributes": 5}', "not a JSON object")])
def test_an_unreadable_item_is_skipped_and_reported(store, raw, words):
    ann = Annotations(store)
    where = put(store, "notes", "note-0c", raw=raw)
    assert ann.notes() == []
    assert [(p, words in why) for p, why in ann.skipped()] == [(where, True)]


def test_what_the_writer_writes_loads_without_problems(store):
    ann = Annotations(store, author="bob")
    for k in range(K):
        ann.set_label(k, f"room {k}")
        ann.set_decision(k, k % 2 == 0)
    ann.add_sign("a", keyframe=K - 1, u=-0.5, v=0.0)
    ann.add_sign("b", x=-3.0, y=1e6)
    ann.add_note("n", keyframe=0)
    ann.add_note("m")
    assert ann.skipped() == [] and ann.to_records()["skipped"] == []
    assert len(ann.labels()) == K and len(ann.signs()) == 2 and len(ann.notes()) == 2


# anything a program could put in a record's fields
junk = st.recursive(st.none() | st.booleans() | st.integers(-5, 2 * K) | st.floats()
                    | st.text(max_size=8) | st.sampled_from([XSS, "note-0a", "sign-0b", "3"]),
                    lambda inner: st.lists(inner, max_size=2)
                    | st.dictionaries(st.text(max_size=3), inner, max_size=2), max_leaves=4)
def placement(s=1, **over):
    return {"kind": "placement", "id": str(s), "session": s, "accepted": False, "note": None,
            "source": "b.zarr", **over}


# (the test map has one session: a placement decision on it is always skipped; a merged map's
# decisions: tests/io/test_placement_decisions.py)
BUILDERS = {"labels": label, "decisions": decision, "signs": sign, "notes": note,
            "placements": placement}
FIELDS = {"labels": ["kind", "id", "keyframe", "region", "author", "created"],
          "decisions": ["kind", "id", "keyframe", "accepted"],
          "signs": ["kind", "id", "name", "keyframe", "u", "v", "x", "y"],
          "notes": ["kind", "id", "text", "keyframe", "author"],
          "placements": ["kind", "id", "session", "accepted", "note", "source"]}


@st.composite
def items(draw):
    kind = draw(st.sampled_from(ANNOTATION_KINDS))
    record = BUILDERS[kind]()
    for field in draw(st.lists(st.sampled_from(FIELDS[kind]), max_size=3, unique=True)):
        record[field] = draw(junk)
    folder = record["id"] if isinstance(record.get("id"), str) and "/" not in record["id"] \
        and record["id"] not in ("", ".", "..") and not record["id"].startswith(".") \
        else "x-folder"
    return kind, folder, record


@settings(max_examples=150, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(item=items())
def test_every_item_is_returned_valid_or_skipped(store, item):
    kind, folder, record = item
    for kind_dir in (store / "annotations" / k for k in ANNOTATION_KINDS):  # one item at a time
        for old in (kind_dir.iterdir() if kind_dir.is_dir() else ()):
            if old.is_dir():
                shutil.rmtree(old)
    ann = Annotations(store)
    put(store, kind, folder, record)
    records = ann.to_records()                     # never raises
    returned, skipped = records[kind], records["skipped"]
    assert len(returned) + len(skipped) == 1
    if returned:
        # what a reader gets is what the writer makes: writing it again gives the same values
        r = returned[0]
        assert r == record
        fresh = Annotations(store)
        if kind == "labels":
            fresh.set_label(r["keyframe"], r["region"])
            assert fresh.labels()[r["keyframe"]] == r["region"].strip()
        elif kind == "decisions":
            fresh.set_decision(r["keyframe"], r["accepted"])
        elif kind == "signs":
            fresh.add_sign(r["name"], keyframe=r["keyframe"], u=r["u"], v=r["v"], x=r["x"],
                           y=r["y"])
        elif kind == "placements":
            fresh.set_placement_decision(r["session"], r["accepted"], note=r["note"])
        else:
            fresh.add_note(r["text"], keyframe=r["keyframe"])
    else:
        assert skipped[0][0] == f"annotations/{kind}/{folder}" and skipped[0][1]
