"""The run report's figures and page: known answers on synthetic runs with ground truth.

- the error colour bar spans the errors (not a fixed 0.30 m), outliers aside;
- the ground truth shows around the localized dots;
- the similarity figure of many windows is one row per window of ``S / S_max``,
  with ``S_max`` and ``0.5 x S_max`` drawn on a sample of the curves;
- the page states the localizer settings each run recorded (never a bare "None").
"""

from __future__ import annotations

from types import SimpleNamespace

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from kfcore.camera import Camera
from kfcore.evaluation.evaluate import evaluate
from kfcore.evaluation.report import (
    DOT_AREA_PT2, GT_LINE_WIDTH_PT, MethodResult, error_colour_limit, localizer_settings_rows,
    plot_similarity, plot_trajectory, similarity_figure, trajectory_figure, window_ratios,
    write_report,
)
from kfcore.io.tum import Trajectory
from kfcore.keyframe_map import KeyframeMap, SimilarityWindow
from kfcore.mapping.localize_run import LocalizationRun
from kfcore.mapping.params import LocalizerParams

# --------------------------------------------------------------------------- synthetic runs


def _run_with_errors(errors, *, seed=0, settings=None):
    """A localization run whose position errors are exactly ``errors`` (m), and its ground truth."""
    errors = np.asarray(errors, float)
    n = errors.size
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 3.0
    s = np.linspace(0, 1, n)
    gt_xy = np.column_stack([20 * s, 3 * np.sin(6 * s)])          # a 20 m walk
    heading = np.zeros(n)
    direction = rng.uniform(0, 2 * np.pi, n)
    est_xy = gt_xy + errors[:, None] * np.column_stack([np.cos(direction), np.sin(direction)])
    gt = Trajectory(timestamps=t, poses=np.column_stack([gt_xy, heading]))
    est = Trajectory(timestamps=t, poses=np.column_stack([est_xy, heading]))
    ev = evaluate(est, gt)
    run = LocalizationRun(
        frame_index=np.arange(n), timestamp=t, localized=np.ones(n, bool),
        poses=est.poses, keyframe=np.zeros(n, np.int64), similarity=np.full(n, 100.0),
        similarities=np.full((n, 1), 100.0), n_compared=np.ones(n, np.int64),
        fell_back=np.zeros(n, bool), reasons=[None] * n, min_similarity=10.0,
        localizer_settings=settings)
    return MethodResult(name="method", run=run, evaluation=ev, n_keyframes=3), gt


def _windowed_map(n_windows=65, *, window=50, step=20, ratio=0.5):
    """A map of ``n_windows + 1`` keyframes ``step`` frames apart; window ``j``'s curve is
    ``S(offset) = 200 (1 - offset / 40)`` for offsets 1..window (so the rule picks offset 20)."""
    k = n_windows + 1
    frames = np.arange(k) * step
    windows = []
    for j in range(n_windows):
        off = np.arange(1, window + 1)
        s = np.clip(200 * (1 - off / 40), 0, None) + j      # a different S_max per window
        windows.append(SimilarityWindow(j, frames[j] + off, s, float(s.max()),
                                        int(frames[j + 1]), "last >= 0.5 S_max after S_max"))
    return KeyframeMap(camera=Camera.from_fov(8, 6), images=np.zeros((k, 6, 8), np.uint8),
                       frame_indices=frames, poses=np.column_stack([frames / 10, 0 * frames,
                                                                   0 * frames]),
                       segments=np.zeros(k, np.int32), windows=windows,
                       params={"keyframes": {"window": window, "ratio": ratio}})


def _colour_scatter(fig):
    ax = fig.axes[0]
    return next(c for c in ax.collections if c.get_label().startswith("localized"))


# --------------------------------------------------------------------------- colour bar

def test_colour_bar_spans_errors_of_at_most_0_033_m():
    errors = np.linspace(0.0, 0.033, 300)
    result, gt = _run_with_errors(errors)
    assert result.evaluation.errors.max() == pytest.approx(0.033, abs=1e-9)
    fig = trajectory_figure(result, gt)
    sc = _colour_scatter(fig)
    assert sc.norm.vmin == 0.0
    assert 0.033 <= sc.norm.vmax <= 0.05
    colour_bar = sc.colorbar
    assert colour_bar is not None and colour_bar.extend == "neither"
    # the dots use the whole bar: the largest error is the top colour, the smallest the bottom
    np.testing.assert_allclose(sc.norm(result.evaluation.errors).max(), 0.033 / sc.norm.vmax)
    assert sc.norm(0.0) == 0.0


def test_colour_bar_leaves_out_a_far_outlier():
    errors = np.linspace(0.0, 0.02, 300)
    errors[150] = 4.0                      # one frame localized in the wrong room
    result, gt = _run_with_errors(errors)
    sc = _colour_scatter(trajectory_figure(result, gt))
    assert 0.02 <= sc.norm.vmax <= 0.05
    assert sc.colorbar.extend == "max"     # the arrow says larger errors exist


def test_given_vmax_is_used():
    result, gt = _run_with_errors(np.linspace(0, 0.033, 50))
    assert _colour_scatter(trajectory_figure(result, gt, vmax=0.3)).norm.vmax == 0.3


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0, 10, allow_nan=False), min_size=1, max_size=60))
def test_colour_limit_covers_the_errors_within_ten_percent(errors):
    e = np.asarray(errors)
    vmax, clipped = error_colour_limit(e)
    assert vmax > 0
    if e.max() <= 1e-9:                    # a nanometre or less is no error (no float underflow)
        return
    upper = e.max() if not clipped else np.percentile(e, 99)
    assert upper <= vmax <= 1.1 * upper + 1e-12
    assert clipped == (e.max() > vmax)
    if clipped:                            # only far outliers are left out of the bar
        assert e.max() > 2 * np.percentile(e, 99)


def test_colour_limit_of_no_errors_is_positive():
    assert error_colour_limit([])[0] > 0
    assert error_colour_limit([np.nan, 0.0])[0] > 0


def test_ground_truth_shows_around_the_dots():
    result, gt = _run_with_errors(np.linspace(0, 0.03, 100))
    fig = trajectory_figure(result, gt)
    ax = fig.axes[0]
    line = next(ln for ln in ax.get_lines() if ln.get_label() == "ground truth")
    sc = _colour_scatter(fig)
    dot_diameter_pt = float(np.sqrt(sc.get_sizes()[0]))
    assert sc.get_sizes()[0] == DOT_AREA_PT2 and line.get_linewidth() == GT_LINE_WIDTH_PT
    assert line.get_linewidth() > 1.5 * dot_diameter_pt      # visible on both sides of a dot
    assert line.get_zorder() < sc.get_zorder()                # under the dots
    assert sc.get_alpha() is not None and sc.get_alpha() < 1
    np.testing.assert_allclose(line.get_xydata(), gt.xy)


def test_error_panel_plots_each_frame_error_along_the_run():
    errors = np.linspace(0, 0.03, 120)
    result, gt = _run_with_errors(errors)
    ax_err = trajectory_figure(result, gt).axes[1]
    offsets = ax_err.collections[0].get_offsets()
    np.testing.assert_allclose(offsets[:, 0], gt.timestamps)
    np.testing.assert_allclose(offsets[:, 1], result.evaluation.errors)
    rmse = next(ln for ln in ax_err.get_lines() if ln.get_label().startswith("RMSE"))
    assert rmse.get_ydata()[0] == pytest.approx(np.sqrt(np.mean(errors ** 2)))


def test_plot_trajectory_writes_a_png(tmp_path):
    result, gt = _run_with_errors(np.linspace(0, 0.033, 40))
    out = plot_trajectory(result, gt, tmp_path / "t.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["t.png"]


# --------------------------------------------------------------------------- similarity

def test_window_ratios_known_answer():
    kmap = _windowed_map(3, window=5, step=2)
    ratio, offsets = window_ratios(kmap)
    assert ratio.shape == (3, 5)
    np.testing.assert_array_equal(offsets, np.arange(1, 6))
    for j, w in enumerate(kmap.windows):
        np.testing.assert_allclose(ratio[j], w.similarity / w.s_max)
        assert ratio[j, 0] == 1.0                          # S_max at offset 1


def test_window_ratios_ragged_and_break_rows_are_nan():
    kmap = _windowed_map(2, window=5, step=10)
    kmap.windows[1] = SimilarityWindow(1, [11, 12], [0.0, 0.0], 0.0, None, "break: S_max = 0")
    kmap.windows.append(SimilarityWindow(2, [21, 22, 23], [30.0, 15.0, 6.0], 30.0, None,
                                         "end of video"))
    ratio, _ = window_ratios(kmap)
    assert np.isnan(ratio[1]).all()                        # S_max = 0: no ratio
    np.testing.assert_allclose(ratio[2, :3], [1.0, 0.5, 0.2])
    assert np.isnan(ratio[2, 3:]).all()                    # not compared


def test_similarity_figure_of_65_windows_is_a_heatmap_with_the_rule():
    kmap = _windowed_map(65)
    fig = similarity_figure(kmap)
    heat = next(ax for ax in fig.axes if ax.get_images())
    image = heat.get_images()[0]
    assert image.get_array().shape == (65, 50)
    assert image.norm.vmin == 0 and image.norm.vcenter == 0.5 and image.norm.vmax == 1
    # the chosen frames (bars) sit where the rule puts them: offset 20 in every window
    bars = [c for c in heat.collections if c.get_offsets().shape[0] == 65
            and np.allclose(c.get_offsets()[:, 0], 20)]
    assert len(bars) == 1
    curves = [ax for ax in fig.axes if ax is not heat and ax.get_lines()]
    assert 2 <= len(curves) <= 6
    for ax in curves:                                      # S_max and 0.5 S_max lines on each
        s_curve = ax.get_lines()[0].get_ydata()
        levels = {round(float(ln.get_ydata()[0]), 6) for ln in ax.get_lines()[1:3]}
        assert levels == {round(s_curve.max(), 6), round(0.5 * s_curve.max(), 6)}


def test_similarity_figure_uses_the_map_s_ratio():
    fig = similarity_figure(_windowed_map(4, ratio=0.3))
    image = next(ax for ax in fig.axes if ax.get_images()).get_images()[0]
    assert image.norm.vcenter == 0.3


def test_plot_similarity_writes_a_png(tmp_path):
    out = plot_similarity(_windowed_map(5), tmp_path / "s.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------- the page

def test_settings_say_what_none_and_a_long_shortlist_mean():
    recorded = LocalizerParams(shortlist=8, max_searches=None).to_dict()
    method, _ = _run_with_errors(np.zeros(5), settings=recorded)
    rows = {r["setting"]: r["method"] for r in localizer_settings_rows([method])}
    assert rows["shortlist"] == "8 (>= the map's 3 keyframes: every keyframe compared)"
    assert rows["max_searches"] == "no limit"
    assert rows["min_similarity"] == f"{recorded['min_similarity']:g}"
    none_shortlist = LocalizerParams(shortlist=None).to_dict()
    method.run.localizer_settings = none_shortlist
    rows = {r["setting"]: r["method"] for r in localizer_settings_rows([method])}
    assert rows["shortlist"] == "every keyframe"


def test_report_page_states_the_recorded_settings(tmp_path):
    kmap = _windowed_map(3)
    recorded = LocalizerParams().to_dict()
    method, gt = _run_with_errors(np.linspace(0, 0.01, 30), settings=recorded)
    baseline, _ = _run_with_errors(np.linspace(0, 0.02, 30), settings=None)
    baseline.name = "(b) ORB inliers (RANSAC)"
    mosaic = SimpleNamespace(image=np.zeros((10, 10), np.uint8), extent=(0, 10, 0, 10),
                             metres_per_pixel=0.05)
    page = write_report(tmp_path, kmap=kmap, mosaic=mosaic, results=[method, baseline],
                        groundtruth=gt)
    text = page.read_text()
    assert "Localizer settings" in text
    assert "every keyframe compared" in text               # shortlist 8 on a 3-keyframe map
    assert ">None<" not in text
    for name in ("map.png", "trajectory_method.png", "similarity.png", "regions.png"):
        assert (tmp_path / name).is_file()
