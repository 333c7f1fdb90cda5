"""Places of a merged map: its sessions' frame indices each start again (issue #11 loose end 1).

A merged map's keyframes keep their own video's frame indices, so they increase only
within a session. ``kf places`` (structure and labels, printed and written, then read
back as the stored graph) works on such a map, the stored graph is still tied to its
map (a map of other keyframes refuses it), and an old single-session record still reads.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from kfcore.cli import main as kf_main
from kfcore.io.annotations import Annotations
from kfcore.io.places_store import load_places
from kfcore.io.store import save_map
from kfcore.keyframe_map import MapLink, synthetic_keyframe_map
from kfcore.mapping.places import PlaceGraph, places_from_labels, places_from_structure


def _link(a, b):
    return MapLink(src=a, dst=b, relative_pose=np.zeros(3), n_points=40, residual_px=0.5,
                   similarity=100.0, kind="chain" if b == a + 1 else "closure")


def two_session_map():
    """Two sessions of 7 keyframes, each from frame 0 of its own video, joined by 6-7."""
    base = synthetic_keyframe_map(14, seed=5)
    links = [_link(a, b) for lo in (0, 7) for a in range(lo, lo + 7) for b in range(a + 1, lo + 7)]
    fi = base.frame_indices[:7]
    info = [{"session": s, "source": f"robot{s}.zarr", "placement": {"status": status}}
            for s, status in ((0, "reference"), (1, "placed"))]
    kmap = replace(base, frame_indices=np.concatenate([fi, fi]), links=links + [_link(6, 7)],
                   segments=np.zeros(14, np.int32), sessions=np.repeat([0, 1], 7),
                   session_info=info)
    return kmap.validate()


def test_the_places_of_a_merged_map_are_found_and_checked_against_it():
    kmap = two_session_map()
    assert (np.diff(kmap.frame_indices) < 0).any()      # frame indices start again
    graph = places_from_structure(kmap)
    graph.check_map(kmap)
    assert [p.keyframes.tolist() for p in graph.places] == [list(range(7)), list(range(7, 14))]
    labelled = places_from_labels(kmap, {0: "room a", 13: "room b"})
    labelled.check_map(kmap)
    back = PlaceGraph.from_record(graph.to_record())
    back.check_map(kmap)
    other = replace(kmap, frame_indices=kmap.frame_indices[::-1].copy(),
                    sessions=None, session_info=[])
    with pytest.raises(ValueError, match="not this one"):
        back.check_map(other)


@pytest.mark.bad_input
def test_negative_frame_indices_are_still_refused():
    record = places_from_structure(two_session_map()).to_record()
    record["frame_indices"][3] = -1
    with pytest.raises(ValueError, match="non-negative"):
        PlaceGraph.from_record(record)


def test_kf_places_writes_and_reads_the_places_of_a_merged_map(tmp_path, capsys):
    store = save_map(two_session_map(), tmp_path / "merged.zarr")
    assert kf_main(["places", str(store)]) == 0
    assert capsys.readouterr().out.startswith("places   2 (from structure) of 14 keyframes")
    assert kf_main(["places", str(store), "--write"]) == 0
    graph = PlaceGraph.from_record(load_places(store))
    assert graph.n_keyframes == 14
    capsys.readouterr()
    assert kf_main(["places", str(store)]) == 0           # the stored graph, read back
    assert "(from structure) of 14 keyframes" in capsys.readouterr().out
    Annotations(store).set_label(0, "room a")
    assert kf_main(["places", str(store), "--from", "labels"]) == 0


def test_an_old_single_session_place_store_still_reads(tmp_path):
    kmap = synthetic_keyframe_map(12, seed=2)
    store = save_map(kmap, tmp_path / "old.zarr")
    assert kf_main(["places", str(store), "--write"]) == 0
    graph = PlaceGraph.from_record(load_places(Path(store)))
    graph.check_map(kmap)
