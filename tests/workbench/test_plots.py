"""workbench.plots: element builders, coordinates, and that Bokeh renders them."""

from __future__ import annotations

import holoviews as hv
import numpy as np
import pandas as pd
import pytest

from workbench import plots


def _render(el):
    return hv.render(el, backend="bokeh")


def test_frame_image_pixel_coordinates():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (24, 32)).astype(np.uint8)
    el = plots.frame_image(img)
    for u, v in [(0, 0), (31, 0), (0, 23), (17, 5), (31, 23)]:
        # a point plotted at (u, v) sits on the image pixel of column u, row v
        assert el[float(u), float(v)] == img[v, u]
    fig = _render(el)
    assert fig.y_range.start > fig.y_range.end          # inverted axis: row 0 at the top


def test_frame_image_rejects_non_2d():
    with pytest.raises(ValueError, match="2-D"):
        plots.frame_image(np.zeros((3, 4, 5)))


def test_ceiling_points_split_kept_and_removed():
    kp_a = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    matches = np.array([[0, 0], [1, 1], [2, 2]])
    kept = np.array([True, False, True])
    ov = plots.ceiling_points_plot(np.zeros((10, 10)), kp_a, matches, kept)
    pts = [e for e in ov if isinstance(e, hv.Points)]
    assert [len(p) for p in pts] == [2, 1]
    np.testing.assert_array_equal(pts[1].array(), [[3.0, 4.0]])
    _render(ov)


def test_warped_overlay_colours_and_shape_check():
    a = np.full((4, 4), 200.0)
    b = np.full((4, 4), 50.0)
    m = np.zeros((4, 4), bool)
    m[:2] = True
    rgb = plots.warped_overlay_plot(a, b, m)
    # sample at (u, v): inside the mask A is red + blue and B green; outside B dimmed
    assert rgb[1.0, 0.0].array().tolist() == [[200, 50, 200]]     # row 0: inside
    assert rgb[1.0, 3.0].array().tolist() == [[17, 17, 17]]       # row 3: outside
    with pytest.raises(ValueError, match="shape"):
        plots.warped_overlay_plot(np.zeros((4, 5)), b, m)


def test_block_grid_counts_and_arrows():
    origins = np.array([[0, 0], [0, 16], [16, 0]])
    disp = np.array([[1, 2], [2, 2], [3, -1]])
    status = np.array(["matched", "excluded", "mismatched"])
    ov = plots.block_grid_plot(np.zeros((32, 32)), origins, (16, 16), disp, status)
    title = ov.get(0).opts.get().kwargs["title"]
    assert "1 matched, 1 mismatched, 1 excluded" in title
    seg = [e for e in ov if isinstance(e, hv.Segments)][0]
    assert len(seg) == 2                          # excluded blocks have no arrow
    np.testing.assert_allclose(seg.array()[0], [7.5 + 0, 7.5 + 0, 7.5 + 6, 7.5 + 3])
    _render(ov)
    still = plots.block_grid_plot(np.zeros((32, 32)), origins, (16, 16), np.zeros((3, 2)),
                                  status)
    assert len([e for e in still if isinstance(e, hv.Segments)][0]) == 0


def test_similarity_curve_marks_the_chosen_frame():
    idx = np.arange(1, 11)
    s = np.array([9, 10, 8, 6, 5.5, 4, 3, 2, 1, 1], float)
    ov = plots.similarity_curve_plot(idx, s, s_max=10.0, chosen_frame=5, keyframe_frame=0)
    hl = [e for e in ov if isinstance(e, hv.HLine)]
    assert sorted(h.data for h in hl) == [5.0, 10.0]
    chosen = [e for e in ov if isinstance(e, hv.Scatter) and e.label == "next keyframe"][0]
    assert chosen.array().tolist() == [[5.0, 5.5]]
    _render(ov)
    _render(plots.similarity_curve_plot([], [], s_max=0.0))     # empty window


def test_montage_has_a_fixed_size_with_rows():
    imgs = [np.full((24, 32), i * 20, np.uint8) for i in range(7)]
    g1 = plots.montage(imgs[:2], columns=5, rows=2, thumb_width=16)
    g2 = plots.montage(imgs, columns=5, rows=2, thumb_width=16)
    assert g1.shape == g2.shape == (2 * (12 + 2) + 2, 5 * (16 + 2) + 2)
    assert g2[2, 2] == 0 and g2[2 + 14, 2] == 100      # row-major placement
    _render(plots.thumbnails_plot(imgs, range(7), highlight=[3], rows=2))


def test_map_and_trajectory_plots_render():
    poses = np.array([[0, 0, 0], [1, 0, np.pi / 2], [1, 1, np.pi]], float)
    mosaic = np.zeros((50, 60), np.uint8)
    ov = plots.map_plot(poses, mosaic=mosaic, mosaic_bounds=(-1, -1, 2, 2), selected=1)
    fig = _render(ov)
    assert fig.xaxis[0].axis_label == "x (m)" and fig.yaxis[0].axis_label == "y (m)"
    traj = pd.DataFrame({"x": [0, 1, np.nan], "y": [0, 1, np.nan], "localized": [True, True, False],
                         "true_x": [0, 1.1, 2], "true_y": [0, 1, 2], "error_m": [0, 0.1, np.nan],
                         "kidnapped": [0, 1, 0]})
    tp = plots.trajectory_plot(traj, keyframe_poses=poses)
    labels = [e.label for e in tp]
    assert "ground truth" in labels and "not localized (1)" in labels
    assert "kidnap landing (1)" in labels
    _render(tp)


def test_keyframe_similarity_bars():
    ov = plots.keyframe_similarity_plot([1.0, 5.0, 2.0], best=1, true_keyframe=2)
    bars, outline = [e for e in ov if isinstance(e, hv.Rectangles)]
    assert bars.dimension_values("color").tolist() == ["#1f77b4", "#d62728", "#1f77b4"]
    np.testing.assert_allclose(bars.dimension_values("S1"), [1.0, 5.0, 2.0])
    assert outline.dimension_values("keyframe").tolist() == [1.55]
    _render(ov)


def test_trajectory_colour_bar_spans_the_errors():
    """Errors of at most 0.033 m get a bar that ends near 0.033 m, not at a fixed 0.2 m."""
    err = np.linspace(0.0, 0.033, 40)
    traj = pd.DataFrame({"x": err, "y": err, "localized": True, "true_x": err, "true_y": err,
                         "error_m": err})
    points = [e for e in plots.trajectory_plot(traj) if e.label == "localized"][0]
    low, high = points.opts.get().kwargs["clim"]
    assert low == 0 and 0.033 <= high <= 0.05
