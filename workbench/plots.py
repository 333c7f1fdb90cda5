"""HoloViews element builders for the workbench (Bokeh backend).

Each function turns arrays (or a kfcore result) into one HoloViews element or
overlay, ready for a Panel pane or a notebook cell. They keep plots light:
images as ``hv.Image`` / ``hv.RGB`` at the frame's own size, at most a few
hundred glyphs.

Coordinates
-----------
Frame plots use pixels: ``u`` (column, the robot's forward axis) to the
right, ``v`` (row, its left) downwards, with pixel centres at integers, as in
:mod:`kfcore.camera`. Map plots use world metres: ``x`` to the right, ``y``
up, headings counter-clockwise from ``+x``.
"""

from __future__ import annotations

import math

import cv2
import holoviews as hv
import numpy as np
import pandas as pd

import holoviews.plotting.bokeh  # noqa: F401  (registers the Bokeh backend, no notebook output)

from kfcore.evaluation import error_colour_limit

hv.Store.set_current_backend("bokeh")  # also fills hv.opts.<Element> builders

__all__ = [
    "STATUS_COLORS", "frame_image", "keypoints_plot", "ceiling_points_plot", "warped_overlay_plot",
    "mask_plot", "block_grid_plot", "rebuilt_plot", "similarity_curve_plot", "montage",
    "thumbnails_plot", "keyframe_strip_plot", "map_plot", "trajectory_plot",
    "keyframe_similarity_plot", "empty_plot",
]

#: Colours of the block statuses (matched / mismatched / excluded).
STATUS_COLORS = {"matched": "#2ca02c", "mismatched": "#d62728", "excluded": "#9e9e9e",
                 "searched": "#1f77b4"}
KEPT_COLOR = "#00e676"
REMOVED_COLOR = "#ff1744"
FEATURE_COLOR = "#ffd54f"

_FRAME_OPTS = dict(xaxis=None, yaxis=None, toolbar=None, default_tools=[], shared_axes=False,
                   fontsize={"title": "10pt"})


def _frame_sized(plot, element) -> None:
    """HoloViews hook: a figure sized by its frame needs no sizing mode.

    HoloViews marks a plot given ``frame_width`` / ``frame_height`` as
    ``sizing_mode="fixed"`` with no ``width`` / ``height`` (those follow from the
    frame and the axes), which Bokeh's validator reports as W-1005
    FIXED_SIZING_MODE for every figure of every served session. A Bokeh figure
    sized by its frame has no sizing mode (``figure(frame_width=...)``): the
    figure's outer size follows its frame and axes, as before.
    """
    fig = plot.state
    if getattr(fig, "sizing_mode", None) == "fixed" and (fig.width is None or fig.height is None):
        fig.sizing_mode = None


#: options of every plot sized by its frame (see :func:`_frame_sized`)
_SIZED = dict(hooks=[_frame_sized])


def _frame_size(width: int, height: int, target_width: int) -> dict:
    h = int(round(target_width * height / max(width, 1)))
    return dict(frame_width=int(target_width), frame_height=h, **_SIZED)


def empty_plot(text: str = "nothing to show", *, width: int = 320, height: int = 240):
    """A blank panel with a centred message (e.g. S = 0 and its reason)."""
    return hv.Text(0.5, 0.5, text, fontsize=11).opts(
        xlim=(0, 1), ylim=(0, 1), frame_width=width, frame_height=height, xaxis=None, yaxis=None,
        toolbar=None, default_tools=[], shared_axes=False, **_SIZED)


def frame_image(image, *, title: str = "", width: int = 320, cmap: str = "gray",
                clim=(0, 255)) -> hv.Image:
    """A frame as an ``hv.Image`` in pixel coordinates (row 0 at the top).

    Parameters
    ----------
    image : ndarray, (H, W)
        Gray image (any numeric dtype).
    title : str
        Plot title.
    width : int
        Plot width in screen pixels (height follows the aspect ratio).
    """
    img = np.asarray(image)
    if img.ndim != 2:
        raise ValueError(f"frame_image needs a 2-D image, got shape {img.shape}")
    if clim == (0, 255) and img.dtype != np.uint8:
        # gray levels travel to the browser as bytes (4x less than float32)
        img = np.clip(np.nan_to_num(img.astype(np.float32)), 0, 255).astype(np.uint8)
    h, w = img.shape
    el = hv.Image(img[::-1], bounds=(-0.5, -0.5, w - 0.5, h - 0.5), kdims=["u", "v"],
                  vdims=["intensity"])
    return el.opts(cmap=cmap, clim=clim, invert_yaxis=True, title=title, **_FRAME_OPTS,
                   **_frame_size(w, h, width))


def _points(xy, color, *, label, size=5, marker="circle") -> hv.Points:
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    line = dict(line_color=color, line_width=2.5) if marker in ("x", "cross") else dict(
        line_color="black", line_width=0.5)
    return hv.Points(xy, kdims=["u", "v"], label=label).opts(color=color, size=size,
                                                             marker=marker, **line)


def keypoints_plot(image, keypoints, *, title: str = "features", width: int = 320):
    """A frame with its keypoints (small yellow dots)."""
    base = frame_image(image, title=f"{title} ({len(keypoints)})", width=width)
    return (base * _points(keypoints, FEATURE_COLOR, label="keypoint", size=3)).opts(
        hv.opts.Overlay(show_legend=False))


def ceiling_points_plot(image, keypoints, matches, kept, *, side: int = 0, title: str = "",
                        width: int = 320):
    """Matched points of one frame: ceiling points kept (green) and removed (red) (Fig. 6).

    Parameters
    ----------
    image : ndarray, (H, W)
        The frame.
    keypoints : ndarray, (N, 2)
        Its keypoints ``(u, v)``.
    matches : ndarray, (M, 2)
        Index pairs into A's / B's keypoints.
    kept : ndarray, (M,) bool or None
        Matches kept as ceiling points (None: no ceiling test ran, all shown as removed).
    side : {0, 1}
        0 for frame A, 1 for frame B.
    """
    kp = np.asarray(keypoints, dtype=float).reshape(-1, 2)
    m = np.asarray(matches, dtype=np.int64).reshape(-1, 2)
    pts = kp[m[:, side]] if len(m) else np.zeros((0, 2))
    keep = np.zeros(len(m), bool) if kept is None else np.asarray(kept, bool)
    base = frame_image(image, title=title or f"{int(keep.sum())} ceiling points kept, "
                                             f"{int((~keep).sum())} removed", width=width)
    return (base * _points(pts[keep], KEPT_COLOR, label="ceiling point (kept)")
            * _points(pts[~keep], REMOVED_COLOR, label="removed (wall / furniture / wrong)",
                      marker="x", size=10)).opts(
        hv.opts.Overlay(legend_position="bottom", legend_cols=2, legend_opts={"label_text_font_size": "8pt"}))


def warped_overlay_plot(warped_a, image_b, mask, *, title: str = "A aligned over B",
                        width: int = 320) -> hv.RGB:
    """A after rotation and translation over B (Fig. 4c-e) as a colour composite.

    Inside the overlap, warped A is magenta and B green: where they agree the
    image looks gray. Outside, B alone is shown dimmed.
    """
    a = np.asarray(warped_a, dtype=np.float32)
    b = np.asarray(image_b, dtype=np.float32)
    m = np.asarray(mask, bool)
    if a.shape != b.shape or m.shape != b.shape:
        raise ValueError(f"warped A {a.shape}, B {b.shape} and mask {m.shape} differ in shape")
    rgb = np.empty(b.shape + (3,), np.float32)
    rgb[..., 0] = np.where(m, a, 0.35 * b)
    rgb[..., 1] = np.where(m, b, 0.35 * b)
    rgb[..., 2] = np.where(m, a, 0.35 * b)
    h, w = b.shape
    rgb8 = np.clip(rgb, 0, 255).astype(np.uint8)[::-1]
    el = hv.RGB(rgb8, bounds=(-0.5, -0.5, w - 0.5, h - 0.5), kdims=["u", "v"])
    return el.opts(invert_yaxis=True, title=title, **_FRAME_OPTS, **_frame_size(w, h, width))


def mask_plot(mask, *, title: str = "overlap mask", width: int = 320) -> hv.Image:
    """The overlap mask (Fig. 4f): white where both frames see the ceiling."""
    m = np.asarray(mask, bool)
    share = float(m.mean()) if m.size else 0.0
    return frame_image(m.astype(np.uint8) * 255, title=f"{title} ({100 * share:.0f} % of B)",
                       width=width)


def block_grid_plot(image_b, origins, block_shape, displacement, status, *,
                    title: str = "subblocks", width: int = 320, arrow_gain: float = 3.0):
    """The subblock grid over B, coloured by status, with displacement arrows.

    Parameters
    ----------
    image_b : ndarray, (H, W)
        Frame B (the grid lives in B's frame).
    origins : ndarray, (K, 2)
        Top-left ``(row, col)`` of each block.
    block_shape : (int, int)
        ``(rows, cols)`` of a block.
    displacement : ndarray, (K, 2)
        ``(drow, dcol)`` found by the SAD search.
    status : ndarray, (K,) str
        ``"matched"``, ``"mismatched"`` or ``"excluded"``.
    arrow_gain : float
        Arrows are drawn ``arrow_gain`` times longer than the displacement
        (displacements are a few pixels).
    """
    org = np.asarray(origins, dtype=float).reshape(-1, 2)
    disp = np.asarray(displacement, dtype=float).reshape(-1, 2)
    st = np.asarray(status).astype(str).reshape(-1)
    bh, bw = (int(block_shape[0]), int(block_shape[1]))
    counts = {k: int((st == k).sum()) for k in ("matched", "mismatched", "excluded")}
    base = frame_image(image_b, title=f"{title}: {counts['matched']} matched, "
                                      f"{counts['mismatched']} mismatched, "
                                      f"{counts['excluded']} excluded", width=width)
    layers = [base]
    for name in ("excluded", "mismatched", "matched"):
        sel = st == name
        if not sel.any():
            rect = hv.Rectangles([], label=name)
        else:
            o = org[sel]
            rect = hv.Rectangles((o[:, 1] - 0.5, o[:, 0] + bh - 0.5, o[:, 1] + bw - 0.5,
                                  o[:, 0] - 0.5), label=name)
        alpha = 0.12 if name == "excluded" else 0.3
        layers.append(rect.opts(fill_color=STATUS_COLORS[name], fill_alpha=alpha,
                                line_color=STATUS_COLORS[name], line_width=1))
    # arrows only where a block moved (a dot at every still block is clutter)
    moving = (st != "excluded") & (np.abs(disp).sum(axis=1) > 0)
    c = org[moving] + np.array([bh, bw]) / 2.0 - 0.5 if moving.any() else np.zeros((0, 2))
    d = disp[moving] * arrow_gain if moving.any() else np.zeros((0, 2))
    segs = hv.Segments((c[:, 1], c[:, 0], c[:, 1] + d[:, 1], c[:, 0] + d[:, 0]),
                       kdims=["u0", "v0", "u1", "v1"], label=f"displacement x{arrow_gain:g}")
    layers.append(segs.opts(color="#ffeb3b", line_width=2))
    heads = hv.Points(np.column_stack([c[:, 1] + d[:, 1], c[:, 0] + d[:, 0]]), kdims=["u", "v"])
    layers.append(heads.opts(color="#ffeb3b", size=3))
    return hv.Overlay(layers).opts(
        hv.opts.Overlay(legend_position="bottom", legend_cols=4,
                        legend_opts={"label_text_font_size": "8pt"}))


def rebuilt_plot(rebuilt_a, image_b, mask, *, width: int = 320):
    """The rebuilt overlap of A beside B's overlap region (Fig. 8-9)."""
    m = np.asarray(mask, bool)
    b = np.where(m, np.asarray(image_b, np.float32), 0)
    ra = np.asarray(rebuilt_a, np.float32)
    return (frame_image(ra, title="rebuilt overlap of A", width=width)
            + frame_image(b, title="overlap of B", width=width)).opts(shared_axes=False)


def similarity_curve_plot(frame_indices, similarity, *, s_max: float, ratio: float = 0.5,
                          chosen_frame=None, keyframe_frame=None, title: str | None = None,
                          width: int = 640, height: int = 240):
    """A keyframe's similarity curve over its window, S_max and ratio * S_max lines.

    The chosen next keyframe is marked with a red diamond and a vertical line.
    """
    idx = np.asarray(frame_indices, dtype=float)
    s = np.asarray(similarity, dtype=float)
    if title is None:
        title = (f"S of keyframe frame {keyframe_frame} against its next {len(idx)} frames"
                 if keyframe_frame is not None else "similarity curve")
    curve = hv.Curve((idx, s), kdims=["frame"], vdims=["S"], label="S").opts(
        color="#1f77b4", line_width=2)
    dots = hv.Scatter((idx, s), kdims=["frame"], vdims=["S"]).opts(color="#1f77b4", size=4,
                                                                    tools=["hover"])
    layers = [curve, dots,
              hv.HLine(s_max, label="S_max").opts(color="#555555", line_dash="dashed",
                                                  line_width=1),
              hv.HLine(ratio * s_max, label=f"{ratio:g} x S_max").opts(
                  color="#ff7f0e", line_dash="dotted", line_width=2)]
    cx, cy = [], []
    if chosen_frame is not None and len(idx):
        sel = idx == chosen_frame
        cx, cy = [float(chosen_frame)], [float(s[sel][0]) if sel.any() else 0.0]
    ymax = max(float(s.max()) if len(s) else 0.0, s_max) * 1.1
    ymax = ymax if ymax > 1e-9 else 1.0
    layers.append(hv.Segments((cx, [0.0] * len(cx), cx, [ymax] * len(cx)),
                              kdims=["frame", "S", "frame1", "S1"]).opts(color="#d62728",
                                                                        line_width=1))
    layers.append(hv.Scatter((cx, cy), kdims=["frame"], vdims=["S"],
                             label="next keyframe").opts(color="#d62728", size=12,
                                                         marker="diamond"))
    xlim = (float(idx.min()) - 1, float(idx.max()) + 1) if len(idx) else (0, 1)
    layers.append(hv.Labels(([xlim[1]] * 2, [s_max, ratio * s_max],
                             ["S_max", f"{ratio:g} x S_max"]), kdims=["frame", "S"],
                            vdims=["line"]).opts(text_align="right", text_baseline="bottom",
                                                 text_font_size="8pt", text_color="#555555"))
    for el in layers:   # live views (DynamicMap) follow every window's ranges
        el.opts(framewise=True, axiswise=True)
    return hv.Overlay(layers).opts(
        hv.opts.Overlay(title=title, frame_width=width, frame_height=height, **_SIZED,
                        xlim=xlim, ylim=(0, ymax), legend_position="top_right",
                        xlabel="source frame",
                        ylabel="similarity S = N_k r", shared_axes=False, toolbar="above",
                        framewise=True))


def montage(images, *, columns: int = 10, rows: int | None = None, thumb_width: int = 64,
            thumb_shape=None, pad: int = 2) -> np.ndarray:
    """Small copies of ``images`` in a grid (one uint8 image), for cheap thumbnails.

    With ``rows`` the grid is exactly ``rows x columns`` cells (empty cells
    white; extra images dropped), so the picture keeps its size as images come.
    """
    imgs = [np.asarray(i) for i in images]
    if imgs:
        h0, w0 = imgs[0].shape[:2]
    else:
        h0, w0 = thumb_shape if thumb_shape is not None else (3, 4)
    tw = int(thumb_width)
    th = max(1, int(round(tw * h0 / w0)))
    cols = max(1, int(columns) if rows is not None else min(int(columns), max(len(imgs), 1)))
    nrows = int(rows) if rows is not None else max(1, int(math.ceil(len(imgs) / cols)))
    imgs = imgs[: nrows * cols]
    out = np.full((nrows * (th + pad) + pad, cols * (tw + pad) + pad), 255, np.uint8)
    for k, img in enumerate(imgs):
        r, c = divmod(k, cols)
        small = cv2.resize(np.asarray(img, np.uint8), (tw, th), interpolation=cv2.INTER_AREA)
        y0, x0 = pad + r * (th + pad), pad + c * (tw + pad)
        out[y0:y0 + th, x0:x0 + tw] = small
    return out


def thumbnails_plot(images, indices, *, highlight=None, columns: int = 10, rows: int | None = None,
                    thumb_width: int = 64, thumb_shape=(240, 320), title: str = "",
                    width: int = 660):
    """Thumbnails with their frame numbers; frames in ``highlight`` framed in red.

    With ``rows`` the grid has a fixed size (``rows x columns``), so a live
    view does not change shape as thumbnails come.
    """
    imgs = list(images)
    idx = list(indices)
    pad = 2
    grid = montage(imgs, columns=columns, rows=rows, thumb_width=thumb_width,
                   thumb_shape=thumb_shape, pad=pad)
    H, W = grid.shape
    base = hv.Image(grid[::-1], bounds=(0, 0, W, H), kdims=["x", "y"]).opts(
        cmap="gray", clim=(0, 255), invert_yaxis=True, title=title, **_FRAME_OPTS,
        **_frame_size(W, H, width))
    h0, w0 = np.asarray(imgs[0]).shape[:2] if imgs else thumb_shape
    tw = int(thumb_width)
    th = max(1, int(round(tw * h0 / w0)))
    cols = max(1, int(columns) if rows is not None else min(int(columns), max(len(imgs), 1)))
    shown = idx[: (rows * cols) if rows is not None else len(idx)]
    xs, ys, labels, boxes = [], [], [], []
    hl = set(int(h) for h in (highlight or []))
    for k, i in enumerate(shown):
        r, c = divmod(k, cols)
        x0, y0 = pad + c * (tw + pad), pad + r * (th + pad)
        xs.append(x0 + 3)
        ys.append(y0 + 3)
        labels.append(str(i))
        if int(i) in hl:
            boxes.append((x0 - 1, y0 + th + 1, x0 + tw + 1, y0 - 1))
    lab = hv.Labels((xs, ys, labels), kdims=["x", "y"], vdims=["text"]).opts(
        text_color="#ffeb3b", text_font_size="7pt", text_align="left", text_baseline="top")
    layers = [base, lab,
              hv.Rectangles(boxes if boxes else [], kdims=["x", "y", "x1", "y1"]).opts(
                  fill_alpha=0, line_color="#d62728", line_width=3)]
    return hv.Overlay(layers).opts(hv.opts.Overlay(show_legend=False))


def keyframe_strip_plot(images, indices, *, current=None, thumb_width: int = 64,
                        width: int = 660, columns: int = 10, rows: int | None = 2,
                        thumb_shape=(240, 320)):
    """The keyframes found so far, in order (the last ``rows x columns``), the current framed."""
    imgs, idx = list(images), list(indices)
    total = len(idx)
    if rows is not None and total > rows * columns:
        imgs, idx = imgs[-rows * columns:], idx[-rows * columns:]
    return thumbnails_plot(imgs, idx, highlight=[] if current is None else [current],
                           columns=columns, rows=rows, thumb_width=thumb_width,
                           thumb_shape=thumb_shape,
                           title=f"keyframe strip: {total} keyframes so far"
                                 + (" (the last ones)" if len(idx) < total else ""),
                           width=width)


def _pose_layers(poses, *, arrow_m: float, color, label: str, selected=None, size: int = 7):
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    pts = hv.Points((p[:, 0], p[:, 1], np.arange(len(p))), kdims=["x", "y"], vdims=["keyframe"],
                    label=label).opts(color=color, size=size, line_color="black",
                                      tools=["hover", "tap"], nonselection_alpha=1.0)
    dx, dy = arrow_m * np.cos(p[:, 2]), arrow_m * np.sin(p[:, 2])
    seg = hv.Segments((p[:, 0], p[:, 1], p[:, 0] + dx, p[:, 1] + dy)).opts(color=color,
                                                                           line_width=3)
    layers = [seg, pts]
    if selected is not None and 0 <= int(selected) < len(p):
        k = int(selected)
        layers.append(hv.Points(([p[k, 0]], [p[k, 1]]), label=f"keyframe {k}").opts(
            fill_alpha=0, line_color="#d62728", size=18, line_width=3, marker="circle"))
    return layers


def map_plot(poses, *, mosaic=None, mosaic_bounds=None, segments=None, selected=None,
             title: str = "keyframe map", width: int = 640, arrow_m: float = 0.5,
             labels: bool = True):
    """Keyframe global poses with heading arrows (Fig. 13/16) over the mosaic (Fig. 17).

    Parameters
    ----------
    poses : ndarray, (K, 3)
        ``x, y`` (m) and heading (rad) of every keyframe.
    mosaic : ndarray, (H, W), optional
        The ceiling mosaic, row 0 at ``mosaic_bounds`` top.
    mosaic_bounds : (left, bottom, right, top), optional
        World metres covered by the mosaic.
    segments : ndarray, (K,), optional
        Map segment of each keyframe (colours the poses when more than one).
    selected : int, optional
        Keyframe to circle.
    """
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    layers = []
    if mosaic is not None and mosaic_bounds is not None:
        img = np.asarray(mosaic, np.uint8)
        layers.append(hv.Image(img, bounds=tuple(float(b) for b in mosaic_bounds),
                               kdims=["x", "y"], vdims=["mosaic"]).opts(
            cmap="gray", clim=(0, 255), alpha=0.9))
    seg = np.zeros(len(p), int) if segments is None else np.asarray(segments, int)
    palette = ["#ff7f0e", "#1f77b4", "#9467bd", "#8c564b", "#e377c2", "#17becf"]
    for s_id in np.unique(seg) if len(p) else []:
        sel = seg == s_id
        lab = "keyframes" if len(np.unique(seg)) == 1 else f"segment {s_id}"
        layers += _pose_layers(p[sel], arrow_m=arrow_m, color=palette[int(s_id) % len(palette)],
                               label=lab)
    if len(p) > 1:
        layers.insert(1 if mosaic is not None else 0,
                      hv.Path([p[:, :2]]).opts(color="#ff7f0e", alpha=0.5, line_width=1))
    if selected is not None and 0 <= int(selected) < len(p):
        k = int(selected)
        layers.append(hv.Points(([p[k, 0]], [p[k, 1]]), label=f"selected: keyframe {k}").opts(
            fill_alpha=0, line_color="#d62728", size=20, line_width=3))
    if labels and 0 < len(p) <= 120:
        layers.append(hv.Labels((p[:, 0], p[:, 1], [str(i) for i in range(len(p))]),
                                kdims=["x", "y"], vdims=["k"]).opts(
            text_font_size="7pt", yoffset=0.18, text_color="#222222"))
    if not layers:
        return empty_plot("the map has no keyframes", width=width)
    return _map_opts(hv.Overlay(layers), title=title, width=width, poses=p,
                     bounds=mosaic_bounds)


def _map_opts(overlay, *, title, width, poses, bounds=None, extra_xy=None):
    xy = [poses[:, :2]] if len(poses) else []
    if extra_xy is not None:
        xy.append(np.asarray(extra_xy, float).reshape(-1, 2))
    if bounds is not None:
        l, b, r, t = (float(v) for v in bounds)
        xy.append(np.array([[l, b], [r, t]]))
    pts = np.concatenate(xy) if xy else np.zeros((1, 2))
    pts = pts[np.isfinite(pts).all(1)] if len(pts) else np.zeros((1, 2))
    if not len(pts):
        pts = np.zeros((1, 2))
    lo, hi = pts.min(0) - 0.5, pts.max(0) + 0.5
    span = np.maximum(hi - lo, 1.0)
    height = int(round(width * span[1] / span[0]))
    height = int(min(max(height, 200), 900))
    return overlay.opts(hv.opts.Overlay(
        title=title, frame_width=int(width), frame_height=height, **_SIZED,
        xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), xlabel="x (m)", ylabel="y (m)",
        legend_position="top_left", shared_axes=False, toolbar="above",
        legend_opts={"label_text_font_size": "8pt"}))


def trajectory_plot(trajectory, *, keyframe_poses=None, mosaic=None, mosaic_bounds=None,
                    title: str = "localized frames against ground truth", width: int = 640,
                    max_error_m: float | None = None):
    """Localized positions coloured by error, ground truth, kidnaps, frames not localized.

    Parameters
    ----------
    trajectory : pandas.DataFrame
        One row per frame: ``x, y, localized`` and, with ground truth,
        ``true_x, true_y, error_m`` (and ``kidnapped``: 1 on the first frame
        after a landing).
    """
    df = trajectory if isinstance(trajectory, pd.DataFrame) else pd.DataFrame(trajectory)
    layers = []
    if mosaic is not None and mosaic_bounds is not None:
        layers.append(hv.Image(np.asarray(mosaic, np.uint8),
                               bounds=tuple(float(b) for b in mosaic_bounds),
                               kdims=["x", "y"]).opts(cmap="gray", clim=(0, 255), alpha=0.6))
    extra = []
    has_gt = {"true_x", "true_y"} <= set(df.columns)
    if has_gt:
        gt = df[["true_x", "true_y"]].to_numpy(float)
        extra.append(gt)
        layers.append(hv.Path([gt], kdims=["x", "y"], label="ground truth").opts(
            color="#444444", line_width=1.5, line_dash="dashed"))
    loc = df[df["localized"].astype(bool)] if "localized" in df else df
    if len(loc):
        extra.append(loc[["x", "y"]].to_numpy(float))
        if has_gt and "error_m" in df:
            err = loc["error_m"].to_numpy(float)
            # the bar spans the errors (as the report's does), not a fixed 0.2 m
            vmax = max_error_m or error_colour_limit(err)[0]
            pts = hv.Points((loc["x"], loc["y"], err), kdims=["x", "y"], vdims=["error (m)"],
                            label="localized").opts(
                color="error (m)", cmap="viridis", clim=(0, vmax), colorbar=True, size=5,
                tools=["hover"], colorbar_opts={"title": "error (m)"})
        else:
            pts = hv.Points((loc["x"], loc["y"]), kdims=["x", "y"], label="localized").opts(
                color="#1f77b4", size=5)
        layers.append(pts)
    if "localized" in df:
        lost = df[~df["localized"].astype(bool)]
        if len(lost) and has_gt:
            layers.append(hv.Points((lost["true_x"], lost["true_y"]), kdims=["x", "y"],
                                    label=f"not localized ({len(lost)})").opts(
                color="#d62728", marker="triangle", size=8))
    if "kidnapped" in df and has_gt:
        k = df[df["kidnapped"] == 1]
        if len(k):
            layers.append(hv.Points((k["true_x"], k["true_y"]), kdims=["x", "y"],
                                    label=f"kidnap landing ({len(k)})").opts(
                color="#ff00ff", marker="x", size=14, line_width=3))
    if keyframe_poses is not None:
        layers += _pose_layers(keyframe_poses, arrow_m=0.25, color="#ff7f0e", label="keyframes",
                               size=5)
    if not layers:
        return empty_plot("nothing localized yet", width=width)
    kp = np.zeros((0, 3)) if keyframe_poses is None else np.asarray(keyframe_poses, float)
    return _map_opts(hv.Overlay(layers), title=title, width=width, poses=kp.reshape(-1, 3),
                     bounds=mosaic_bounds,
                     extra_xy=np.concatenate(extra) if extra else None)


def keyframe_similarity_plot(similarities, *, best=None, true_keyframe=None,
                             title: str = "similarity to every keyframe", width: int = 640,
                             height: int = 220):
    """Bars of S against every keyframe; the best in red, the true nearest (if known) outlined.

    A wrong-room match shows as a tall red bar far from the outlined one.
    """
    s = np.nan_to_num(np.asarray(similarities, dtype=float).reshape(-1), nan=0.0)
    k = np.arange(len(s), dtype=float)
    colors = np.where(k == (-1 if best is None else int(best)), "#d62728", "#1f77b4")
    bars = hv.Rectangles((k - 0.4, np.zeros_like(s), k + 0.4, s, colors),
                         kdims=["keyframe", "S", "keyframe1", "S1"], vdims=["color"]).opts(
        color="color", line_color=None, tools=["hover"])
    t = [] if true_keyframe is None or not 0 <= int(true_keyframe) < len(s) else [int(true_keyframe)]
    outline = hv.Rectangles(([i - 0.45 for i in t], [0.0] * len(t), [i + 0.45 for i in t],
                             [float(s[i]) for i in t]),
                            kdims=["keyframe", "S", "keyframe1", "S1"]).opts(
        fill_alpha=0, line_color="#2ca02c", line_width=3)
    ymax = float(s.max()) * 1.1 if len(s) and s.max() > 0 else 1.0
    for el in (bars, outline):
        el.opts(framewise=True, axiswise=True)
    return hv.Overlay([bars, outline]).opts(hv.opts.Overlay(
        title=title, frame_width=width, frame_height=height, **_SIZED,
        xlabel="keyframe", ylabel="S",
        xlim=(-0.6, max(len(s), 1) - 0.4), ylim=(0, ymax), shared_axes=False, toolbar=None,
        framewise=True, show_legend=False))
