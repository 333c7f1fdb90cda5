"""The Panel views, headless: build their Bokeh models, drive widgets, read the page text."""

from __future__ import annotations

import dataclasses
import re

import panel as pn
import pytest

from kfcore import Annotations, MatchParams
from workbench import app as app_module
from workbench.app import build_app
from workbench.frames import open_source
from workbench.state import AnnotationState, MapState

from workbench.views import (AnnotationPanel, KeyframeStepper, MapsPanel, PairInspector,
                             Workbench)


@pytest.fixture
def workbench(session, demo):
    info = open_source(demo.localize)
    return Workbench(session=session, localize_frames=info.frames,
                     localize_groundtruth=info.groundtruth)


def _S(html: str) -> float:
    return float(re.search(r"S = ([0-9.]+)", html).group(1))


def test_every_view_renders(workbench):
    for view in (workbench.pair, workbench.stepper, workbench.map_view, workbench.curves,
                 workbench.annotations, workbench.maps_panel, workbench):
        root = pn.panel(view).get_root()
        assert root is not None


def test_pair_inspector_follows_widgets(workbench):
    pi: PairInspector = workbench.pair
    s0 = _S(pi.summary.object)
    assert s0 == pytest.approx(workbench.pair_state.result.similarity, abs=0.05)
    pi.frame_b.value = 20
    assert workbench.session.frame_b == 20
    assert "B = frame 20" in pi.summary.object
    s1 = _S(pi.summary.object)
    assert s1 != s0
    pi.param_widgets["block_shape"].value = (8, 8)
    assert workbench.session.match_params.block_shape == (8, 8)
    assert "8x8 px" in pi.details.object
    pi.param_widgets["search_radius"].value = 4
    assert workbench.session.match_params.search_radius == 4
    # a state change shows in the widgets too
    workbench.session.set_match_param("block_shape", (12, 12))
    assert pi.param_widgets["block_shape"].value == (12, 12)


def test_pair_inspector_widgets_are_matchparams_fields(workbench):
    pi = workbench.pair
    names = [f.name for f in dataclasses.fields(MatchParams)]
    assert list(pi.param_widgets) == names
    for name, widget in pi.param_widgets.items():
        assert widget.value == getattr(workbench.session.match_params, name), name
        assert widget.description                       # MatchParams' doc as the tooltip
    assert list(pi.param_widgets["feature_type"].options.values()) == ["orb", "sift"]
    assert pi.param_widgets["ratio"].start == 0.0 and pi.param_widgets["ratio"].end == 1.0


def test_pair_inspector_search_radius_zero_is_a_radius(workbench):
    pi = workbench.pair
    pi.param_widgets["search_radius"].value = 0
    assert workbench.session.match_params.search_radius == 0
    assert "SAD radius" in pi.details.object and "exhaustive" not in pi.details.object
    pi.param_widgets["search_radius"].value = None      # an empty box: the exhaustive search
    assert workbench.session.match_params.search_radius is None
    assert "exhaustive" in pi.details.object


def test_pair_inspector_bad_value_shows_a_message(workbench):
    pi = workbench.pair
    pi.param_widgets["ratio"].value = 0.0                # the engine refuses ratio 0
    assert "ratio" in pi.message.object
    assert workbench.session.match_params.ratio == 0.8
    assert pi.param_widgets["ratio"].value == 0.8        # the widget shows the kept value
    pi.param_widgets["block_shape"].value = (1, 1)       # too small a block
    assert "block_shape" in pi.message.object
    assert workbench.session.match_params.block_shape == (16, 16)
    assert pi.param_widgets["block_shape"].value == (16, 16)
    pi.param_widgets["ratio"].value = 0.7                # a good value clears the message
    assert workbench.session.match_params.ratio == 0.7
    assert "ratio" not in pi.message.object


def test_stepper_buttons(workbench):
    ks: KeyframeStepper = workbench.stepper
    assert "Press" in ks.status.object
    ks.forward_button.clicks += 1
    assert "keyframe 0</b> = frame <b>0" in ks.status.object
    tick = ks.tick
    ks.forward_button.clicks += 1
    assert ks.tick > tick
    nxt = workbench.stepper_state.current.frame_index
    assert f"= frame <b>{nxt}</b>" in ks.status.object and nxt > 0
    ks.back_button.clicks += 1
    assert "keyframe 0</b>" in ks.status.object


def test_maps_panel_bad_path_message_keeps_the_map(workbench):
    mp: MapsPanel = workbench.maps_panel
    before = workbench.maps.kmap
    mp.open_path.value = "/no/such/map.zarr"
    mp.open_button.clicks += 1
    assert "cannot open /no/such/map.zarr" in mp.message.object
    assert "kf-map-error" in mp.message.object
    assert workbench.maps.kmap is before


def test_annotation_panel_writes_through(session, map_copy):
    m = MapState()
    m.open(map_copy)
    ap = AnnotationPanel(state=AnnotationState(m), refresh_ms=0)
    ap.keyframe_input.value = 1
    ap.label_input.value = "room 2"
    ap.label_button.clicks += 1
    assert Annotations(map_copy).labels() == {1: "room 2"}
    assert "room 2" in ap.table.object
    ap.sign_name.value = "exit"
    ap._on_kf_tap(x=12.0, y=34.0)                      # a click on the keyframe image
    ap._on_mosaic_tap(x=1.0, y=2.0)                    # a click on the mosaic
    signs = Annotations(map_copy).signs()
    assert {(s["keyframe"], s["u"], s["v"]) for s in signs if s["u"] is not None} == {
        (1, 12.0, 34.0)}
    assert {(s["x"], s["y"]) for s in signs if s["x"] is not None} == {(1.0, 2.0)}
    ap.accept_button.clicks += 1
    assert Annotations(map_copy).decisions() == {1: True}
    csv = ap._export_csv().getvalue()
    assert "room 2" in csv and "exit" in csv


def test_similarity_curves_text(workbench, demo_map):
    sc = workbench.curves
    sc.frame.value = 5
    assert "frame <b>5</b>" in sc.text.object
    assert "best keyframe" in sc.text.object
    assert workbench.localization.similarities.shape == (len(demo_map),)


def test_app_with_a_bad_map_opens_the_demo_with_the_message(monkeypatch, demo):
    monkeypatch.setattr(app_module, "ensure_demo", lambda preset=None: demo)
    wb = app_module.build_app("/no/such/map.zarr")
    assert wb.banner.visible and "cannot open /no/such/map.zarr" in wb.banner.object
    assert wb.maps.kmap is not None and "cannot open" in wb.maps.message
    assert wb.maps.path == str(demo.map_path)


def test_app_on_a_map(demo):
    wb = build_app(str(demo.map_path))
    assert not wb.banner.visible
    assert wb.maps.path == str(demo.map_path)


def test_map_view_click_selects_the_nearest_keyframe(workbench, demo_map):
    mv = workbench.map_view
    k = len(demo_map) - 1
    x, y = demo_map.poses[k, :2]
    mv._on_tap(x=float(x) + 0.05, y=float(y) - 0.05)   # what a click on the map sends
    assert mv.selected == k
    assert f"keyframe {k}</b>" in mv.info.object
    assert "link" in mv.info.object and "points" in mv.info.object
    mv._on_tap(x=float(x) + 50.0, y=float(y))          # far from every keyframe: ignored
    assert mv.selected == k


def test_stepper_run_to_end_from_the_page(workbench, demo_map):
    ks = workbench.stepper
    ks.run_button.clicks += 1
    workbench.stepper_state._thread.join()
    ks._refresh()                                      # what the page's poller does
    assert "done" in ks.status.object
    assert ks.progress.value == 100 and ks.cancel_button.disabled
    assert workbench.stepper_state.all_keyframes == [int(k) for k in demo_map.frame_indices]


def test_pick_frame_a_from_the_keyframe_list(workbench, demo_map):
    pi = workbench.pair
    opts = pi.keyframe_pick.options
    assert len(opts) == len(demo_map) + 1                 # "-" and one per keyframe
    f = int(demo_map.frame_indices[-1])
    pi.keyframe_pick.value = f
    assert workbench.session.frame_a == f and pi.frame_a.value == f
    assert f"A = frame {f}" in pi.summary.object


def test_maps_panel_builds_a_map(workbench, demo, tmp_path):
    mp = workbench.maps_panel
    out = tmp_path / "from-the-page.zarr"
    mp.build_source.value = str(demo.study)
    mp.build_out.value = str(out)
    mp.build_button.clicks += 1
    workbench.maps._thread.join()
    mp._refresh()
    assert "built" in mp.message.object and out.exists()
    assert workbench.maps.path == str(out)
    assert str(out.name) in workbench.header.object


def test_views_have_a_short_text_representation(workbench):
    """A bare view at the end of a notebook cell must not print its state's arrays."""
    for view in (workbench.pair, workbench.stepper, workbench.map_view, workbench.curves,
                 workbench.annotations, workbench.maps_panel, workbench):
        text = repr(view)
        assert len(text) < 200 and type(view).__name__ in text
