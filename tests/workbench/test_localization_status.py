"""A localization run by frame status (issue #13): the table, a frame's evidence, the figure, the view.

The runs are made by hand (a :class:`kfcore.LocalizationRun` with known
statuses, poses and runner-ups), so every number the page shows is known.
"""

from __future__ import annotations

from types import SimpleNamespace

from bokeh.models import GlyphRenderer
import holoviews as hv
import numpy as np
import pandas as pd
import panel as pn
import pytest

from kfcore import LocalizationRun
from kfcore.keyframe_map import synthetic_keyframe_map
from workbench.frames import FrameStore
from workbench.state import LocalizationState, MapState, Session
from workbench.state.localization_table import (complete_table, frame_evidence, nearest_frame,
                                                run_table, status_counts)
from workbench.status_plots import (LOCALIZATION_STATUS_COLORS, LOCALIZATION_STATUS_MARKERS,
                                    status_trajectory_plot)
from workbench.views.localization_view import LocalizationView

NAN = np.nan


def hand_run(*, with_status: bool = True) -> LocalizationRun:
    """Four frames: localized (kf 0), ambiguous (best kf 1, runner-up kf 2 at S ratio 0.9),
    not localized (best kf 2 below threshold), localized (kf 2)."""
    poses = np.array([[1.0, 2.0, 0.1], [NAN, NAN, NAN], [NAN, NAN, NAN], [5.0, 1.0, -0.2]])
    guess = np.array([[1.0, 2.0, 0.1], [3.0, 4.0, 1.0], [NAN, NAN, NAN], [5.0, 1.0, -0.2]])
    cov = np.full((4, 3, 3), NAN)
    cov[0] = np.diag([0.01 ** 2, 0.02 ** 2, 0.001])
    run = LocalizationRun(
        frame_index=np.array([10, 11, 12, 13]), timestamp=np.arange(4.0),
        localized=np.array([True, False, False, True]), poses=poses,
        keyframe=np.array([0, 1, 2, 2]), similarity=np.array([90.0, 50.0, 3.0, 70.0]),
        similarities=np.zeros((4, 3)), n_compared=np.full(4, 3), fell_back=np.zeros(4, bool),
        reasons=[None, "ambiguous: keyframe 2 places the frame elsewhere", "below the threshold",
                 None], min_similarity=8.0)
    if with_status:
        run.status = np.array(["localized", "ambiguous", "not_localized", "localized"], object)
        run.guess_poses = guess
        run.runner_up = np.array([-1, 2, -1, 0])
        run.runner_up_similarity = np.array([0.0, 45.0, 0.0, 7.0])
        run.similarity_ratio = np.array([0.0, 0.9, 0.0, 0.1])
        run.n_ceiling_points = np.array([80, 40, 5, 60])
        run.covariance = cov
    return run


def truth() -> pd.DataFrame:
    return pd.DataFrame({"index": [10, 11, 12, 13], "x": [1.0, 3.5, 7.0, 5.0],
                         "y": [2.0, 4.0, 0.5, 1.0], "heading": [0.0] * 4})


def test_table_places_each_frame_by_its_status():
    t = run_table(hand_run(), truth())
    assert list(t["status"]) == ["localized", "ambiguous", "not_localized", "localized"]
    np.testing.assert_allclose(t[["plot_x", "plot_y"]].to_numpy(),
                               [[1.0, 2.0], [3.0, 4.0], [7.0, 0.5], [5.0, 1.0]])   # pose, guess,
    assert t.loc[1, ["x", "y"]].isna().all()        # truth, pose; ambiguous: no pose, a guess
    assert t.loc[1, "guess_error_m"] == pytest.approx(0.5)
    assert status_counts(t) == {"localized": 2, "ambiguous": 1, "not_localized": 1}


def test_evidence_of_an_ambiguous_frame_names_best_and_runner_up():
    ev = frame_evidence(run_table(hand_run(), truth()), 11)
    assert (ev.status, ev.keyframe, ev.runner_up) == ("ambiguous", 1, 2)
    assert ev.similarity == 50.0 and ev.runner_up_similarity == 45.0 and ev.ratio == 0.9
    assert ev.pose is None and np.allclose(ev.guess_pose, [3.0, 4.0, 1.0])
    line = ev.status_line()
    assert line.startswith("frame 11: ambiguous; best guess x = 3.00 m, y = 4.00 m")
    assert "best keyframe 1 S = 50.0" in line and "runner-up keyframe 2 S = 45.0 (ratio 0.90)" in line
    assert "error 0.50 m" in line
    loc = frame_evidence(run_table(hand_run(), truth()), 10)
    assert loc.runner_up is None and "no runner-up" in loc.status_line()
    assert loc.sigma_m == pytest.approx(0.02)


def test_a_run_before_the_frame_status_reads_the_same_way():
    t = run_table(hand_run(with_status=False), truth())
    assert list(t["status"]) == ["localized", "not_localized", "not_localized", "localized"]
    assert (t["runner_up"] == -1).all()
    # a table made by hand (notebook 03 sets one) gets the missing columns
    old = pd.DataFrame({"index": [0, 1], "x": [1.0, NAN], "y": [1.0, NAN], "heading": [0.0, NAN],
                        "localized": [True, False], "keyframe": [0, -1],
                        "similarity": [40.0, 0.0]})
    full = complete_table(old)
    assert list(full["status"]) == ["localized", "not_localized"]
    assert frame_evidence(old, 0).status_line().startswith("frame 0: localized; at x = 1.00 m")


@pytest.mark.bad_input
def test_a_frame_not_in_the_run_is_a_one_line_error():
    with pytest.raises(ValueError, match=r"^frame 99 is not in the localization run \(frames "
                                         r"10-13\)$"):
        frame_evidence(run_table(hand_run()), 99)
    with pytest.raises(ValueError, match="no localization run yet"):
        frame_evidence(None, 1)


def test_nearest_frame_picks_what_was_clicked():
    t = run_table(hand_run(), truth())
    assert nearest_frame(t, 3.1, 3.9) == 11          # the ambiguous frame's guess
    assert nearest_frame(t, 6.9, 0.6) == 12          # a lost frame, at its truth
    assert nearest_frame(t, 30.0, 30.0) is None


def _layers_by_label(overlay):
    return {el.label: el for el in overlay}


def test_the_figure_colours_frames_by_status_with_a_fixed_legend():
    t = run_table(hand_run(), truth())
    ev = frame_evidence(t, 11)
    el = status_trajectory_plot(t, keyframe_poses=np.array([[0, 0, 0], [3, 3, 0], [6, 1, 0.]]),
                                chosen=ev)
    layers = _layers_by_label(el)
    pts = {s: next(v for k, v in layers.items() if k.startswith(s.replace("_", " ") + " ("))
           for s in ("localized", "ambiguous", "not_localized")}
    assert "localized (2, at the pose)" in layers
    assert "ambiguous (1, hollow, at the best guess)" in layers
    assert "not localized (1, at the true position)" in layers
    for status, p in pts.items():
        opts = hv.Store.lookup_options("bokeh", p, "style").kwargs
        assert opts["color"] == LOCALIZATION_STATUS_COLORS[status]
        assert opts["marker"] == LOCALIZATION_STATUS_MARKERS[status]
    assert hv.Store.lookup_options("bokeh", pts["ambiguous"], "style").kwargs["fill_alpha"] == 0
    np.testing.assert_allclose(pts["ambiguous"].array([0, 1]), [[3.0, 4.0]])
    assert list(pts["localized"].dimension_values("frame")) == [10, 13]
    # the chosen frame joined to its best (kf 1) and runner-up (kf 2) keyframes
    best = layers["chosen frame to its best keyframe"]
    np.testing.assert_allclose(best.array(), [[3.0, 4.0, 3.0, 3.0]])
    np.testing.assert_allclose(layers["chosen frame to its runner-up keyframe"].array(),
                               [[3.0, 4.0, 6.0, 1.0]])
    np.testing.assert_allclose(layers["chosen frame"].array(), [[3.0, 4.0]])
    # without a chosen frame the same layers are there, empty (a live figure keeps its shape)
    bare = status_trajectory_plot(t, keyframe_poses=np.zeros((3, 3)))
    assert [e.label for e in bare] == [e.label for e in el]
    assert len(_layers_by_label(bare)["chosen frame"]) == 0
    # three colours that differ, and legend entries even for a status with no frame
    assert len(set(LOCALIZATION_STATUS_COLORS.values())) == 3
    one = run_table(hand_run(with_status=False))
    labels = set(_layers_by_label(status_trajectory_plot(one)))
    assert "ambiguous (0, hollow, at the best guess)" in labels
    assert "not localized (2, no position: not drawn)" in labels
    hv.render(el)                                      # and Bokeh draws it


@pytest.fixture
def demo_map():
    """Three keyframes (random texture) at (0, 0), (3, 3), (6, 1)."""
    kmap = synthetic_keyframe_map(3, seed=2)
    kmap.poses = np.array([[0.0, 0.0, 0.0], [3.0, 3.0, 0.0], [6.0, 1.0, 0.0]])
    return kmap


@pytest.fixture
def status_view(demo_map):
    rng = np.random.default_rng(0)
    cam = demo_map.camera
    frames = FrameStore.from_images(rng.integers(0, 255, (14, cam.height, cam.width), np.uint8))
    session = Session(frames, cam)
    maps = MapState()
    maps._set_map(demo_map, None)
    loc = LocalizationState(session, maps)
    loc.trajectory = run_table(hand_run(), truth())     # frames 10-13 of the session
    view = LocalizationView(localization=loc, maps=maps)
    view.root = pn.panel(view).get_root()
    return view


def _drawn(root, name):
    """``(x, y)`` of the Bokeh glyphs named ``name`` in a rendered view."""
    return [(list(r.data_source.data["x"]), list(r.data_source.data["y"]))
            for r in root.select({"type": GlyphRenderer}) if r.name == name]


def test_the_view_shows_the_best_and_the_runner_up_side_by_side(status_view, demo_map):
    v = status_view
    loc = v.localization
    for text in ("localized (2, at the pose)", "ambiguous (1, hollow, at the best guess)",
                 "not localized (1, at the true position)"):
        assert text in v.legend.object
    assert _drawn(v.root, "chosen frame") == [([], [])]
    assert loc.choose(11)
    # the figure in the page circles it (updated in place: the same figure)
    assert _drawn(v.root, "chosen frame") == [([3.0], [4.0])]
    assert "ambiguous" in v.status_line.object and "ratio 0.90" in v.status_line.object
    assert "keyframe 1, S = 50.0" in v.captions["best"].object
    assert "keyframe 2, S = 45.0, ratio 0.90 of the best" in v.captions["runner-up"].object
    assert v.frame_slider.value == 11
    np.testing.assert_array_equal(v._pair["best"][0], demo_map.images[1])
    np.testing.assert_array_equal(v._pair["runner-up"][0], demo_map.images[2])
    assert not np.array_equal(demo_map.images[1], demo_map.images[2])
    np.testing.assert_array_equal(v._pair["frame"][0], loc.run_frames.read(11))
    # the images drawn are those: the pane's element holds the best keyframe (as stored)
    best_img = v.images["best"].object[()]
    np.testing.assert_array_equal(best_img.dimension_values(2, flat=False),
                                  demo_map.images[1])
    # the slider moves the choice; a frame without a runner-up says so
    v.frame_slider.value = 10
    assert loc.chosen == 10 and "none (no other place matched)" in v.captions["runner-up"].object
    assert v._pair["runner-up"][0] is None
    # a click on the figure near the lost frame's true position chooses it
    v._on_tap(x=7.05, y=0.45)
    assert loc.chosen == 12 and "not localized" in v.status_line.object


@pytest.mark.bad_input
def test_choosing_a_frame_not_in_the_run_keeps_the_choice(status_view):
    loc = status_view.localization
    assert loc.choose(11)
    assert not loc.choose(500)
    assert loc.chosen == 11 and "frame 500 is not in the localization run" in loc.message
    assert "\n" not in loc.message


def test_colour_by_error_swaps_the_figure(status_view):
    v = status_view
    v.colour_select.value = "error"
    assert not isinstance(v.plot_pane.object, hv.DynamicMap)     # the error figure
    v.colour_select.value = "status"
    assert isinstance(v.plot_pane.object, hv.DynamicMap)


def test_the_track_toggle_sets_the_state(status_view):
    v = status_view
    assert not v.localization.track
    v.track_toggle.value = True
    assert v.localization.track


def test_the_poller_draws_a_finished_run_before_saying_it_is_done(status_view):
    """Served, the state's watchers only schedule the redraw; the poller's last tick must draw
    the run itself (the figures never lag the 'done' message)."""
    v = status_view
    loc = v.localization
    v._later = lambda fn: None                       # the scheduled redraws never ran yet
    v.colour_select.value = "status"
    loc.param.update(trajectory=None)
    table = run_table(hand_run(with_status=False), truth())
    loc.param.update(trajectory=table, chosen=10, message="4 of 4 frames localized")
    assert "ambiguous (1" in v.legend.object             # still the old run's legend
    v._refresh_progress()                                # the poller's tick after the run
    assert "ambiguous (0" in v.legend.object and "frame 10:" in v.status_line.object
    assert isinstance(v.plot_pane.object, hv.DynamicMap)
    assert "4 of 4 frames localized" in v.loc_status.object


def test_the_poller_looks_once_more_after_the_work_ends():
    from workbench.views.common import Poller

    state = {"running": True, "ticks": 0, "stopped": False}

    def tick():
        state["ticks"] += 1
        state["running"] = False                     # the work ends during this tick

    poller = Poller(tick, lambda: state["running"])
    poller._cb = SimpleNamespace(stop=lambda: state.update(stopped=True))
    poller._step()
    assert state["ticks"] == 1 and not state["stopped"]   # not yet: it saw the work running
    poller._step()
    assert state["ticks"] == 2 and state["stopped"]       # a last tick after the end
