"""Placement decisions (accept / reject where a merge placed a session), stored per session.

On a synthetic merged map of three sessions (the reference, one placed, one left out):
the writer stores a decision only on the placed session, atomically and one item per
session; the reader returns exactly what the writer makes, skips (and reports) any
other item, among them a decision whose session is now another map's (merged again);
``save_map`` carries the decisions over, CSV and JSON exports hold them.
"""

from __future__ import annotations

import csv
from dataclasses import replace
import json
from pathlib import Path
import shutil

import numpy as np
import pytest

from kfcore.io.annotations import CSV_COLUMNS, Annotations
from kfcore.io.store import load_map, save_map
from kfcore.keyframe_map import synthetic_keyframe_map

K = 10


def _record(s, source, status):
    return {"session": s, "source": source, "map": source, "n_keyframes": 5,
            "placement": {"map_index": s, "source": source, "status": status, "reason": status}}


def merged_map(sources=("a.zarr", "b.zarr", "c.zarr")):
    base = synthetic_keyframe_map(K, seed=4)
    return replace(base, sessions=np.array([0] * 5 + [1] * 5, np.int32),
                   session_info=[_record(0, sources[0], "reference"),
                                 _record(1, sources[1], "placed"),
                                 _record(2, sources[2], "left out")])


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    return save_map(merged_map(), tmp_path_factory.mktemp("ses") / "m.zarr")


@pytest.fixture
def store(tmp_path, template) -> Path:
    return Path(shutil.copytree(template, tmp_path / "m.zarr"))


def _put(store, folder, record):
    item = store / "annotations" / "placements" / folder
    item.mkdir(parents=True)
    (item / "zarr.json").write_text(json.dumps({"zarr_format": 3, "node_type": "group",
                                                "attributes": record}))
    return f"annotations/placements/{folder}"


def test_a_decision_is_stored_per_session_and_read_back(store):
    ann = Annotations(store, author="eve")
    rec = ann.set_placement_decision(1, False, note="  looks shifted  ")
    assert rec["kind"] == "placement" and rec["id"] == "1" and rec["source"] == "b.zarr"
    assert (store / "annotations" / "placements" / "1" / "zarr.json").is_file()
    back = Annotations(store).placement_decisions()
    assert list(back) == [1] and back[1]["accepted"] is False
    assert back[1]["note"] == "looks shifted" and back[1]["author"] == "eve"
    assert Annotations(store).to_records()["placements"] == [back[1]]
    assert Annotations(store).skipped() == []
    ann.set_placement_decision(np.int64(1), True)
    assert Annotations(store).placement_decisions()[1]["accepted"] is True
    assert ann.clear_placement_decision(1) and not ann.clear_placement_decision(1)
    assert Annotations(store).placement_decisions() == {}


@pytest.mark.bad_input
@pytest.mark.parametrize("session, accepted, note, words", [
    (0, False, None, "session 0 is the reference"),
    (2, False, None, "session 2 is left out"),
    (3, True, None, "out of range: the map has 3 sessions"),
    (-1, True, None, "out of range"),
    (True, True, None, "not an integer session"),
    ("1", True, None, "not an integer session"),
    (1, 1, None, "accepted must be True or False"),
    (1, True, "   ", "placement note must be a non-empty string"),
])
def test_a_bad_decision_is_refused_and_nothing_written(store, session, accepted, note, words):
    ann = Annotations(store)
    with pytest.raises(ValueError, match=words) as info:
        ann.set_placement_decision(session, accepted, note=note)
    assert "\n" not in str(info.value)
    assert [p.name for p in (store / "annotations" / "placements").iterdir()
            if p.is_dir()] == []


def test_a_map_of_one_session_has_no_placement_to_decide(tmp_path):
    path = save_map(synthetic_keyframe_map(4), tmp_path / "one.zarr")
    with pytest.raises(ValueError, match="one session"):
        Annotations(path).set_placement_decision(0, True)


def _decision(s=1, **over):
    return {"kind": "placement", "id": str(s), "session": s, "accepted": False, "note": None,
            "source": "b.zarr", "author": None, "created": "2026-01-01T00:00:00.000+00:00",
            **over}


@pytest.mark.bad_input
@pytest.mark.parametrize("folder, record, words", [
    ("0", _decision(0, source="a.zarr"), "is the reference"),
    ("2", _decision(2, source="c.zarr"), "left out"),
    ("9", _decision(9), "out of range"),
    ("1", _decision(source="elsewhere.zarr"), "merged again"),
    ("1", _decision(accepted="no"), "accepted"),
    ("1", _decision(note=""), "note"),
    ("1", _decision(id="01"), "not its session"),
    ("1", _decision(session="1"), "not an integer session"),
    ("x", _decision(), "folder name"),
    ("1", _decision(kind="decision"), "kind"),
])
def test_a_malformed_decision_is_skipped_and_reported(store, folder, record, words):
    ann = Annotations(store)
    where = _put(store, folder, record)
    skipped = ann.skipped()
    assert [p for p, _ in skipped] == [where] and words in skipped[0][1], skipped
    assert ann.placement_decisions() == {}
    assert ann.to_records()["skipped"] == skipped


def test_a_decision_of_an_earlier_merge_counts_when_the_map_is_merged_again(tmp_path):
    kmap = merged_map()
    info = [dict(r) for r in kmap.session_info]
    # merged again as the reference: session 1 is now "reference", placed by the earlier merge
    info[1]["earlier_placements"] = [info[1]["placement"]]
    info[1]["placement"] = {"status": "reference"}
    path = save_map(replace(kmap, session_info=info), tmp_path / "again.zarr")
    Annotations(path).set_placement_decision(1, False)
    assert Annotations(path).placement_decisions()[1]["accepted"] is False


def test_save_map_and_the_exports_carry_the_decisions(store, tmp_path):
    Annotations(store, author="eve").set_placement_decision(1, False, note="no")
    copy = save_map(load_map(store), tmp_path / "copy.zarr")
    assert Annotations(copy).placement_decisions() == {}      # a new map has none
    save_map(load_map(store), store, overwrite=True)          # the map saved again keeps them
    assert Annotations(store).placement_decisions()[1]["note"] == "no"
    rows = list(csv.DictReader(Annotations(store).export_csv(tmp_path / "a.csv").open()))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert [(r["kind"], r["session"], r["accepted"], r["note"], r["source"]) for r in rows] == \
        [("placement", "1", "False", "no", "b.zarr")]
    doc = json.loads(Annotations(store).export_json(tmp_path / "a.json").read_text())
    assert [d["session"] for d in doc["placements"]] == [1]
