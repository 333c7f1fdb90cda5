"""The map's trust in the workbench (issue #9): links by verdict, ellipses, anchoring, health summary.

The maps are made by hand: :func:`kfcore.keyframe_map.synthetic_keyframe_map`
with the fields of the map-trust contract (``MapLink.kind / verified / note``,
``KeyframeMap.covariances``, ``provenance["health"]``) set as attributes, so
these tests hold for maps of today (without the fields) and of tomorrow.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import holoviews as hv
from hypothesis import given, settings, strategies as st
import numpy as np
import panel as pn
import pytest

from kfcore.keyframe_map import MapLink, synthetic_keyframe_map
from workbench.state import MapState
from kfcore.mapping import map_health
from workbench.state import map_health as map_health_module
from workbench.state.map_health import (dict_health_lines, ellipse_scale, health_lines, map_trust,
                                        window_check)
from workbench.trust_plots import TRUST_COLORS, ellipse_paths, segment_panels, trust_map_plot
from workbench.views.keyframe_stepper import check_html
from workbench.views.map_view import MapView

HEALTH = {"one_piece": False, "warning": "segment 1 is not anchored: its poses are not the map's",
          "segments": [{"segment": 0, "keyframes": 6, "anchored": True, "anchored_to": None,
                        "similarity": 0.0},
                       {"segment": 1, "keyframes": 4, "anchored": False, "anchored_to": None,
                        "similarity": 0.0}],
          "links": {"verified": 7, "rejected": 1, "reasons": {"discontinuous": 1}},
          "closures": {"accepted": 1, "rejected": 2, "reasons": {"gate": 1, "heading flip": 1}},
          "max_sigma_m": 0.12, "assumed_ceiling_height_m": 2.8}


def trusted_map():
    """10 keyframes in 2 segments; link 2->3 rejected; one closure accepted, two rejected;
    covariances growing along the chain; the health summary of HEALTH."""
    kmap = synthetic_keyframe_map(10, n_segments=2, seed=3)
    for ln in kmap.links:
        ln.kind, ln.verified, ln.note = "chain", True, None
    bad = next(ln for ln in kmap.links if (ln.src, ln.dst) == (2, 3))
    bad.verified, bad.note = False, "discontinuous: a jump of 2.7 m"
    for (src, dst), ok, note in (((0, 4), True, None), ((1, 5), False, "gate"),
                                 ((0, 3), False, "heading flip")):
        ln = MapLink(src=src, dst=dst, relative_pose=np.zeros(3), n_points=30, residual_px=0.5,
                     similarity=40.0)
        ln.kind, ln.verified, ln.note = "closure", ok, note
        kmap.links.append(ln)
    kmap.covariances = np.stack([np.diag([(0.001 * (k + 1)) ** 2, (0.0005 * (k + 1)) ** 2,
                                          1e-6]) for k in range(len(kmap))])
    kmap.provenance["health"] = dict(HEALTH)
    return kmap


def test_links_sorted_by_kind_and_verdict():
    trust = map_trust(trusted_map())
    assert [(ln.src, ln.dst) for ln in trust.select("chain", False)] == [(2, 3)]
    assert trust.select("chain", False)[0].note == "discontinuous: a jump of 2.7 m"
    assert [(ln.src, ln.dst) for ln in trust.select("closure", True)] == [(0, 4)]
    assert {(ln.src, ln.dst) for ln in trust.select("closure", False)} == {(1, 5), (0, 3)}
    assert trust.unanchored == {1} and trust.covariances.shape == (10, 3, 3)


def test_a_map_of_today_reads_as_all_verified():
    kmap = synthetic_keyframe_map(6, seed=1)
    extra = MapLink(src=0, dst=3, relative_pose=np.zeros(3), n_points=30, residual_px=0.5,
                    similarity=40.0)                     # a closure of today: no kind field
    kmap.links.append(extra)
    trust = map_trust(kmap)
    assert all(ln.verified for ln in trust.links) and trust.covariances is None
    assert [(ln.src, ln.dst) for ln in trust.select("closure", True)] == [(0, 3)]
    assert len(trust.select("chain", True)) == 5
    lines = [ln.text for ln in dict_health_lines(kmap)]      # no stored summary
    assert lines == ["no health summary recorded in this map (built before map trust was "
                     "recorded)", "links: 5 verified, 0 rejected",
                     "loop closures: 1 accepted, 0 rejected"]


def test_the_page_shows_the_engines_lines_the_warning_first():
    """The same summary as kf info / kf build (kfcore.mapping.map_health(kmap).lines())."""
    kmap = trusted_map()
    engine = map_health(kmap).lines()
    lines = health_lines(kmap)
    assert lines[0].level == "warning" and lines[0].text.startswith("WARNING: the map is not "
                                                                     "one verified piece")
    assert [ln.text for ln in lines] == [lines[0].text] + [t for t in engine
                                                           if t != lines[0].text]
    assert sorted(ln.text for ln in lines) == sorted(engine)
    levels = {ln.text.strip(): ln.level for ln in lines}
    assert any(lv == "bad" and "NOT anchored" in t for t, lv in levels.items())
    one_piece = synthetic_keyframe_map(5, seed=1)
    assert all(ln.level != "warning" for ln in health_lines(one_piece))


def test_the_stored_summary_when_the_engine_cannot_read_the_map(monkeypatch):
    def refuse(kmap):
        raise AttributeError("no windows")

    monkeypatch.setattr(map_health_module, "map_health", refuse)
    kmap = trusted_map()
    assert health_lines(kmap) == dict_health_lines(kmap)
    assert map_trust(kmap).unanchored == {1}             # from the stored dict


def test_health_summary_one_line_per_item_warning_first():
    lines = dict_health_lines(trusted_map())
    assert lines[0].level == "warning"
    assert lines[0].text == "warning: segment 1 is not anchored: its poses are not the map's"
    texts = [ln.text for ln in lines]
    assert texts[1:] == [
        "the map is NOT one piece: some segments are not anchored",
        "segment 0: 6 keyframes, the reference",
        "segment 1: 4 keyframes, NOT anchored (its poses are in its own frame, not the map's)",
        "links: 7 verified, 1 rejected (discontinuous: 1)",
        "loop closures: 1 accepted, 2 rejected (gate: 1, heading flip: 1)",
        "largest position uncertainty: sigma 0.120 m",
        "assumed ceiling height: 2.80 m"]
    assert [ln.level for ln in lines[1:4]] == ["bad", "info", "bad"]


@pytest.mark.bad_input
def test_a_malformed_health_summary_gives_lines_not_an_exception():
    kmap = trusted_map()
    kmap.provenance["health"] = {"warning": None, "segments": "oops", "links": [1, 2],
                                 "max_sigma_m": "a lot", "assumed_ceiling_height_m": None,
                                 "extra": 3}
    kmap.covariances = [[1, 2], [3]]                    # not (K, 3, 3): no ellipses
    texts = [ln.text for ln in dict_health_lines(kmap)]
    assert texts == ["largest position uncertainty: unknown", "extra: 3"]
    assert map_trust(kmap).covariances is None
    assert health_lines(kmap)                            # lines, whichever reads the map


def test_ellipse_of_a_known_covariance():
    [path] = ellipse_paths(np.array([[1.0, 2.0, 0.0]]),
                           np.diag([0.1 ** 2, 0.05 ** 2, 1.0])[None], sigmas=2.0)
    np.testing.assert_allclose(path.max(0) - [1.0, 2.0], [0.2, 0.1], atol=1e-3)
    np.testing.assert_allclose(path.min(0) - [1.0, 2.0], [-0.2, -0.1], atol=1e-3)
    assert ellipse_paths(np.zeros((1, 3)), np.full((1, 3, 3), np.nan)) == []


@settings(max_examples=40, deadline=None)
@given(a=st.floats(1e-4, 0.5), b=st.floats(1e-4, 0.5), angle=st.floats(0, np.pi),
       scale=st.sampled_from([1.0, 10.0]))
def test_every_ellipse_point_is_at_two_sigma(a, b, angle, scale):
    r = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    c = r @ np.diag([a * a, b * b]) @ r.T
    cov = np.eye(3)
    cov[:2, :2] = c
    [path] = ellipse_paths(np.array([[3.0, -1.0, 0.0]]), cov[None], sigmas=2.0, scale=scale)
    d = (path - [3.0, -1.0]) / scale
    mahal = np.einsum("ni,ij,nj->n", d, np.linalg.inv(c), d)
    np.testing.assert_allclose(mahal, 4.0, rtol=1e-6)


def test_ellipse_scale_is_stated_and_round():
    cov = np.zeros((2, 3, 3))
    cov[:, 0, 0] = cov[:, 1, 1] = 0.01 ** 2              # 2 sigma = 0.02 m
    assert ellipse_scale(cov) == 20.0                    # drawn 0.4 m >= 0.25 m
    cov[:, 0, 0] = 0.2 ** 2
    assert ellipse_scale(cov) == 1.0                     # visible as it is
    assert ellipse_scale(None) == 1.0


def test_trust_figure_layers():
    kmap = trusted_map()
    # every segment anchored: the link layers of the whole map (the honest view of the
    # unanchored segment is test_unanchored_segments_are_not_drawn_over_the_map)
    trust = dataclasses.replace(map_trust(kmap), unanchored=set())
    el = trust_map_plot(kmap.poses, trust, segments=kmap.segments, selected=2)
    layers = {e.label: e for e in el}
    rejected = layers["links rejected (1)"]
    style = hv.Store.lookup_options("bokeh", rejected, "style").kwargs
    assert style["color"] == TRUST_COLORS["rejected"] and style["line_dash"] == "dashed"
    np.testing.assert_allclose(rejected.array([0, 1, 2, 3])[0],
                               [*kmap.poses[2, :2], *kmap.poses[3, :2]])
    assert list(rejected.dimension_values("note")) == ["discontinuous: a jump of 2.7 m"]
    assert len(layers["closures rejected (2)"]) == 2
    closure = layers["loop closures (accepted) (1)"]
    assert hv.Store.lookup_options("bokeh", closure, "style").kwargs["color"] == \
        TRUST_COLORS["closure"]
    assert len(layers["chain links (verified) (7)"]) == 7
    scale = ellipse_scale(kmap.covariances)
    assert f"2-sigma ellipses (drawn x{scale:g})" in layers and scale > 1
    assert el.opts.get().kwargs["title"].endswith(f"; ellipses x{scale:g}")
    seg1 = [e for e in el if e.label == "segment 1" and isinstance(e, hv.Points)]
    # the hover of segment 1 names the map's keyframes, not positions in the segment
    assert list(seg1[0].dimension_values("keyframe")) == list(np.flatnonzero(kmap.segments == 1))
    hv.render(el)


def test_unanchored_segments_are_not_drawn_over_the_map():
    """Issue 10: an unanchored segment's poses are in a frame of their own: not over the map's
    frame (the title says what was left out), each in a panel of its own."""
    kmap = trusted_map()
    trust = map_trust(kmap)
    assert trust.unanchored == {1}
    el = trust_map_plot(kmap.poses, trust, segments=kmap.segments, selected=2)
    one = np.flatnonzero(kmap.segments == 1)
    drawn = [k for e in el if isinstance(e, hv.Points) and "keyframe" in e.vdims
             for k in e.dimension_values("keyframe")]
    assert drawn == list(np.flatnonzero(kmap.segments == 0))
    for e in el:
        if isinstance(e, hv.Segments) and "link" in e.vdims:   # no link reaches segment 1
            assert len(e) == 0, e.label
    assert "selected: keyframe 2" not in {e.label for e in el}     # it is in segment 1
    assert f"NOT drawn: {len(one)} keyframes of unanchored segment(s) 1" in \
        el.opts.get().kwargs["title"]
    panels = segment_panels(kmap.poses, trust, kmap.segments)
    assert len(panels) == 1
    pts = [e for e in panels[0] if isinstance(e, hv.Points) and "keyframe" in e.vdims]
    assert list(pts[0].dimension_values("keyframe")) == list(one)
    assert hv.Store.lookup_options("bokeh", pts[0], "style").kwargs["color"] == \
        TRUST_COLORS["unanchored"]
    assert panels[0].opts.get().kwargs["title"].startswith("segment 1: NOT anchored")
    hv.render(panels[0])
    assert segment_panels(kmap.poses, dataclasses.replace(trust, unanchored=set()),
                          kmap.segments) == []


def test_map_view_shows_the_health_panel_and_link_verdicts():
    kmap = trusted_map()
    maps = MapState()
    maps._set_map(kmap, None)
    mv = MapView(maps=maps)
    pn.panel(mv).get_root()
    html = mv.health.object
    assert "kf-health-warning" in html
    assert html.index("WARNING: the map is not one verified piece") < html.index("segments: 2")
    mv.selected = 3
    assert "REJECTED" in mv.info.object and "discontinuous: a jump of 2.7 m" in mv.info.object
    assert "sigma x = 0.004 m" in mv.info.object
    scale = ellipse_scale(kmap.covariances)
    assert f"drawn {scale:g} times their true size" in html


def test_the_stepper_line_of_a_window_check():
    ok = SimpleNamespace(window=SimpleNamespace(check="verified: continuous with the frames"))
    bad = SimpleNamespace(check="rejected: frame 40 jumps 2.7 m from the path", window=None)
    assert window_check(ok) == "verified: continuous with the frames"
    assert window_check(bad).startswith("rejected")
    assert window_check(SimpleNamespace(window=SimpleNamespace())) is None
    assert "kf-window-check-ok" in check_html(window_check(ok))
    html = check_html(window_check(bad))
    assert "kf-window-check-rejected" in html and "jumps 2.7 m" in html
    assert check_html(None) == ""
