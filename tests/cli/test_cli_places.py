"""``kf places MAP.zarr [--from stored|labels|structure] [--write]``."""

from __future__ import annotations

from dataclasses import replace
import json
from pathlib import Path
import shutil

import numpy as np
import pytest

from kfcore.cli import main as kf_main
from kfcore.io.annotations import Annotations
from kfcore.io.places_store import PLACES_GROUP, load_places
from kfcore.io.store import save_map
from kfcore.keyframe_map import MapLink, synthetic_keyframe_map
from kfcore.mapping.places import PlaceGraph


def _link(a, b):
    return MapLink(src=a, dst=b, relative_pose=np.zeros(3), n_points=40, residual_px=0.5,
                   similarity=100.0)


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    """A map of two rooms of 7 keyframes (every pair linked) joined by the link 6-7."""
    base = synthetic_keyframe_map(14, seed=5)
    links = [_link(a, b) for lo in (0, 7) for a in range(lo, lo + 7) for b in range(a + 1, lo + 7)]
    kmap = replace(base, links=links + [_link(6, 7)], segments=np.zeros(14, np.int32))
    return save_map(kmap, tmp_path_factory.mktemp("places") / "site.zarr")


@pytest.fixture
def store(tmp_path, template) -> Path:
    return Path(shutil.copytree(template, tmp_path / "site.zarr"))


def _tree(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def test_structure_is_printed_and_nothing_written(store, capsys):
    before = _tree(store)
    assert kf_main(["places", str(store)]) == 0   # no labels, nothing stored: the structure
    out = capsys.readouterr().out
    assert out.startswith("places   2 (from structure) of 14 keyframes")
    assert "place1  " in out and "7 keyframes  0-6" in out and "7 keyframes  7-13" in out
    assert "place1 <-> place2: 1 links, S 100; keyframe links 6:7" in out
    assert _tree(store) == before


def test_write_then_the_stored_graph_is_the_default(store, capsys):
    assert kf_main(["places", str(store), "--from", "structure", "--min-place-keyframes", "3",
                    "--write"]) == 0
    assert f"wrote {store / PLACES_GROUP}" in capsys.readouterr().out
    graph = PlaceGraph.from_record(load_places(store))
    assert graph.params["min_place_keyframes"] == 3
    Annotations(store).set_label(0, "kitchen")           # labels do not replace a stored graph
    assert kf_main(["places", str(store), "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == graph.to_record()


def test_labels_from_the_workbench_annotations(store, capsys):
    ann = Annotations(store)
    ann.set_label(1, "kitchen")
    ann.set_label(12, "corridor A")
    assert kf_main(["places", str(store), "--write"]) == 0   # labels: the map has some
    out = capsys.readouterr().out
    assert "kitchen     room" in out and "corridor A  corridor" in out
    graph = PlaceGraph.from_record(load_places(store))
    assert graph.source == "labels" and graph.place_of(6).name == "kitchen"
    assert graph.place_of(7).name == "corridor A"


@pytest.mark.bad_input
@pytest.mark.parametrize("argv, message", [
    (["--from", "stored"], "has no stored places"),
    (["--from", "labels"], "has no region labels"),
    (["--from", "labels", "--max-ncut", "0.2"], "tune --from structure only"),
    (["--from", "stored", "--write"], "the stored graph is already there"),
    (["--max-ncut", "0"], "--max-ncut must be"),
    (["--max-ncut", "nan"], "--max-ncut must be"),
    (["--min-place-keyframes", "0"], "--min-place-keyframes must be"),
    (["--from", "rooms"], "invalid choice: 'rooms'"),
])
def test_bad_arguments_are_one_line_errors(store, capsys, argv, message):
    before = _tree(store)
    assert kf_main(["places", str(store), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("kf places: error: ") and message in err and err.count("\n") == 1
    assert _tree(store) == before


@pytest.mark.bad_input
@pytest.mark.parametrize("content, message", [
    ("{not json", "cannot open places/zarr.json (not JSON"),       # the map store's own check
    (json.dumps({"zarr_format": 3, "node_type": "group", "attributes": {"places": 3}}),
     "bad places group: no kfmap_places schema_version"),
])
def test_a_garbage_places_group_is_refused(store, capsys, content, message):
    (store / PLACES_GROUP).mkdir()
    (store / PLACES_GROUP / "zarr.json").write_text(content)
    assert kf_main(["places", str(store)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("kf places: error: ") and message in err
    assert err.count("\n") == 1


@pytest.mark.bad_input
def test_a_map_of_one_keyframe(tmp_path, capsys):
    path = save_map(synthetic_keyframe_map(1), tmp_path / "one.zarr")
    assert kf_main(["places", str(path), "--from", "structure"]) == 2
    err = capsys.readouterr().err
    assert "the map has 1 keyframe: there is no keyframe graph" in err and err.count("\n") == 1
    Annotations(path).set_label(0, "cupboard")
    assert kf_main(["places", str(path), "--write"]) == 0
    assert PlaceGraph.from_record(load_places(path)).names == ["cupboard"]


@pytest.mark.bad_input
def test_not_a_map(tmp_path, capsys):
    assert kf_main(["places", str(tmp_path / "nothing.zarr")]) == 2
    assert "no such map store" in capsys.readouterr().err


def test_kf_localize_writes_the_place_of_every_frame_when_the_map_has_places(tmp_path, capsys):
    """`kf places --write` then `kf localize --csv`: place and vote share columns per frame."""
    import pandas as pd

    sim_dir = tmp_path / "tiny"
    assert kf_main(["simulate", "tiny", "--out", str(sim_dir), "--quiet"]) == 0
    store = tmp_path / "m.zarr"
    assert kf_main(["build", str(sim_dir), "--out", str(store), "--window", "15",
                    "--no-progress"]) == 0
    assert kf_main(["places", str(store), "--from", "structure", "--min-place-keyframes", "2",
                    "--write"]) == 0
    csv = tmp_path / "per-frame.csv"
    assert kf_main(["localize", str(store), str(sim_dir), "--out", str(tmp_path / "t.tum"),
                    "--csv", str(csv), "--no-progress"]) == 0
    table = pd.read_csv(csv, keep_default_na=False)
    assert {"place", "place_share"} <= set(table.columns)
    localized = table[table["status"] == "localized"]
    assert len(localized) and (localized["place"] != "").all()
    assert ((localized["place_share"] > 0) & (localized["place_share"] <= 1)).all()
