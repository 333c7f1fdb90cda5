"""A merged map's sessions in the workbench (issue #11, part 5): state, stored decision, figure, view.

On a real merge (the `tiny` demo's study map and its localize run's map, built in a
frame of its own: tests/workbench/merged_map.py): the rows name each session's source
and the cross-map links that placed it; accept / reject, triggered on the state, is
stored per session in the map store, seen again when the map is opened anew and by
``kf info``; a rejected session is drawn hollow and red, its links dashed red.
"""

from __future__ import annotations

from pathlib import Path
import shutil
import sys

import holoviews as hv
import numpy as np
import panel as pn
import pytest

from kfcore import Annotations, load_map
from kfcore.cli import main as kf_main
from workbench.state import AnnotationState, MapState, Session, SessionsState, session_rows
from workbench.state.map_health import map_trust
from workbench.state.sessions import REJECTED_COLOR, SESSION_COLORS
from workbench.trust_plots import trust_map_plot
from workbench.views import MapView

sys.path.insert(0, str(Path(__file__).resolve().parent))
from merged_map import SOURCES, make_merged_map  # noqa: E402


@pytest.fixture(scope="module")
def merged_template(demo, tmp_path_factory) -> Path:
    return make_merged_map(demo, tmp_path_factory.mktemp("merged"))


@pytest.fixture
def merged(merged_template, tmp_path) -> Path:
    """A private copy of the merged map (the tests write decisions into it)."""
    return Path(shutil.copytree(merged_template, tmp_path / "merged.zarr"))


def _state(path):
    maps = MapState()
    assert maps.open(path), maps.message
    ann = AnnotationState(maps)
    return maps, ann, SessionsState(maps, ann)


def _style(element) -> dict:
    return hv.Store.lookup_options("bokeh", element, "style").kwargs


def test_rows_name_the_sources_and_the_links_that_placed_each_session(merged):
    kmap = load_map(merged)
    rows = session_rows(kmap)
    assert [r.source for r in rows] == list(SOURCES)
    assert [r.status for r in rows] == ["reference", "placed"]
    ses = kmap.session_of_keyframe
    for r in rows:
        np.testing.assert_array_equal(r.keyframes, np.flatnonzero(ses == r.session))
    assert rows[0].cross_links == () and rows[1].cross_links
    placement = kmap.session_info[1]["placement"]
    assert len(rows[1].cross_links) == placement["n_pairs"] >= 3
    for j in rows[1].cross_links:      # each joins a keyframe of each session, a merge's link
        link = kmap.links[j]
        assert {int(ses[link.src]), int(ses[link.dst])} == {0, 1}
        assert link.verified and link.note.startswith("merge:")
    assert [r.color for r in rows] == list(SESSION_COLORS[:2])
    assert [r.verdict for r in rows] == ["", "not reviewed"]
    assert session_rows(load_map(merged).__class__(**{**kmap.__dict__, "sessions": None,
                                                      "session_info": []})) == []


def test_reject_is_stored_seen_on_reopening_and_by_kf_info(merged, capsys):
    maps, ann, st = _state(merged)
    assert st.merged and st.session == 1 and st.rows[1].decision is None
    ann.author = "ann"
    st.note = "the corridor does not look like this"
    st.param.trigger("reject")
    assert st.ok, st.message
    assert st.rows[1].rejected and st.rows[1].verdict == "REJECTED"
    assert st.rows[1].note == "the corridor does not look like this"
    assert "placement REJECTED" in st.rows[1].label
    stored = Annotations(merged).placement_decisions()
    assert list(stored) == [1]
    assert stored[1]["accepted"] is False and stored[1]["author"] == "ann"
    assert stored[1]["source"] == SOURCES[1] and stored[1]["note"].startswith("the corridor")
    # a new workbench on the same store sees it
    _maps, _ann, again = _state(merged)
    assert again.rows[1].rejected and again.rows[1].author == "ann"
    assert kf_main(["info", str(merged)]) == 0
    out = capsys.readouterr().out
    assert (f"session 1: {SOURCES[1]}, placed, {len(st.rows[1].keyframes)} keyframes" in out
            and "placement REJECTED by the annotator ann (the corridor" in out), out
    # accept replaces it (the first decision's time is kept), clear removes it
    created = stored[1]["created"]
    st.note = ""
    st.param.trigger("accept")
    assert st.ok and st.rows[1].decision is True and st.rows[1].note is None
    assert Annotations(merged).placement_decisions()[1]["created"] == created
    st.param.trigger("clear")
    assert st.ok and st.rows[1].decision is None
    assert Annotations(merged).placement_decisions() == {}


def test_the_reference_and_an_unknown_session_are_refused_and_nothing_is_written(merged):
    _maps, _ann, st = _state(merged)
    before = sorted(p.name for p in (merged / "annotations" / "placements").iterdir())
    st.session = 0
    st.param.trigger("accept")
    assert not st.ok and "session 0 is the reference" in st.message, st.message
    st.session = 7
    st.param.trigger("reject")
    assert not st.ok and "no session 7" in st.message
    assert sorted(p.name for p in (merged / "annotations" / "placements").iterdir()) == before
    assert all(r.decision is None for r in st.rows)


def test_a_map_of_one_session_has_no_rows(demo):
    maps = MapState()
    assert maps.open(demo.map_path)
    st = SessionsState(maps, AnnotationState(maps))
    assert st.rows == [] and not st.merged
    st.param.trigger("reject")
    assert not st.ok and "one session" in st.message


def test_the_figure_colours_keyframes_by_session_and_draws_the_placing_links(merged):
    maps, ann, st = _state(merged)
    kmap = maps.kmap
    el = trust_map_plot(kmap.poses, map_trust(kmap), segments=kmap.segments,
                        sessions=st.rows, links=kmap.links)
    points = {e.label: e for e in el if isinstance(e, hv.Points) and "keyframe" in e.vdims}
    assert set(points) == {r.label for r in st.rows}, set(points)
    for r in st.rows:
        assert SOURCES[r.session] in r.label
        assert list(points[r.label].dimension_values("keyframe")) == list(r.keyframes)
        assert _style(points[r.label])["color"] == r.color
    cross = [e for e in el if isinstance(e, hv.Segments) and e.label.startswith("cross-map")]
    assert [e.label for e in cross] == [f"cross-map links, session 1 placed "
                                        f"({len(st.rows[1].cross_links)})"]
    assert _style(cross[0])["line_dash"] == "dotted"
    assert len(cross[0]) == len(st.rows[1].cross_links)
    # the cross-map links are not drawn a second time as loop closures
    assert not [e for e in el if e.label.startswith("loop closures")]
    hv.render(el)
    st.session = 1
    st.param.trigger("reject")
    el = trust_map_plot(kmap.poses, map_trust(kmap), segments=kmap.segments,
                        sessions=st.rows, links=kmap.links)
    rejected = [e for e in el if isinstance(e, hv.Points) and "REJECTED" in e.label]
    assert len(rejected) == 1 and SOURCES[1] in rejected[0].label
    style = _style(rejected[0])
    assert style["fill_alpha"] == 0.0 and style["line_color"] == REJECTED_COLOR
    links = [e for e in el if isinstance(e, hv.Segments) and "REJECTED placement" in e.label]
    assert _style(links[0])["color"] == REJECTED_COLOR and _style(links[0])["line_dash"] == \
        "dashed"
    hv.render(el)


def test_the_map_view_shows_the_legend_and_its_buttons_decide(merged):
    session = Session.from_map(merged)
    view = MapView.from_session(session)
    assert pn.panel(view).get_root() is not None
    panel = view.sessions_panel
    assert panel._layout.visible
    legend = panel.legend.object
    for source in SOURCES:
        assert source in legend
    assert "not reviewed" in legend
    view.keyframe_select.value = int(view.sessions.rows[1].keyframes[0])
    assert f"session 1: {SOURCES[1]}" in view.info.object
    panel.session_input.value = 1
    panel.note_input.value = "wrong room"
    panel.reject_button.clicks += 1
    assert "REJECTED" in panel.legend.object and "wrong room" in panel.legend.object
    assert "placement of session 1 rejected" in panel.status.object
    assert Annotations(merged).placement_decisions()[1]["accepted"] is False
    # the figure follows: the rejected session is drawn as such
    assert any("REJECTED" in e.label for e in view.map_pane.object)


def test_a_session_left_out_is_listed_without_keyframes_and_cannot_be_decided(tmp_path):
    from dataclasses import replace

    from kfcore import save_map
    from kfcore.keyframe_map import synthetic_keyframe_map

    info = [{"session": s, "source": src, "placement": {"status": status, "reason": why}}
            for s, src, status, why in ((0, "a.zarr", "reference", "the reference"),
                                        (1, "b.zarr", "placed", "3 pairs agree"),
                                        (2, "c.zarr", "left out", "not confirmed"))]
    kmap = replace(synthetic_keyframe_map(8, seed=1), sessions=np.repeat([0, 1], 4),
                   session_info=info)
    path = save_map(kmap, tmp_path / "m.zarr")
    _maps, _ann, st = _state(path)
    assert [(r.source, r.status, len(r.keyframes), r.decidable) for r in st.rows] == [
        ("a.zarr", "reference", 4, False), ("b.zarr", "placed", 4, True),
        ("c.zarr", "left out", 0, False)]
    st.session = 2
    st.param.trigger("reject")
    assert not st.ok and "session 2 is left out" in st.message
    el = trust_map_plot(kmap.poses, map_trust(kmap), segments=kmap.segments, sessions=st.rows,
                        links=kmap.links)
    labels = {e.label for e in el if isinstance(e, hv.Points)}
    assert not any("c.zarr" in lab for lab in labels)       # no keyframes: nothing drawn
    assert {r.label for r in st.rows[:2]} <= labels
