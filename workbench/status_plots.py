"""HoloViews figures of a localization run by frame status (Bokeh backend).

Three fixed colours, safe for colour-blind eyes (Okabe-Ito), and a marker
each, so the status reads without colour too:

* localized: blue filled circles at the pose;
* ambiguous: orange hollow diamonds at the best guess (no pose is given);
* not localized: vermillion crosses at the true position (only with ground truth;
  without it the frame has no place to be drawn and is only counted).

Map coordinates are world metres, as in :mod:`workbench.plots`.
"""

from __future__ import annotations

import holoviews as hv
import numpy as np
import pandas as pd

from kfcore.mapping import AMBIGUOUS, LOCALIZED, NOT_LOCALIZED
from workbench.plots import _map_opts, _pose_layers, empty_plot
from workbench.state.localization_table import (STATUS_LABELS, STATUS_ORDER, complete_table,
                                                status_counts)

__all__ = ["LOCALIZATION_STATUS_COLORS", "LOCALIZATION_STATUS_MARKERS", "status_legend_labels",
           "status_base_layers", "status_trajectory_plot"]

#: Colour of each frame status (Okabe-Ito blue, orange, vermillion).
LOCALIZATION_STATUS_COLORS = {LOCALIZED: "#0072B2", AMBIGUOUS: "#E69F00", NOT_LOCALIZED: "#D55E00"}
#: Marker of each frame status.
LOCALIZATION_STATUS_MARKERS = {LOCALIZED: "circle", AMBIGUOUS: "diamond", NOT_LOCALIZED: "x"}


def status_legend_labels(table) -> dict:
    """``{status: legend text}``: the label, the count and where the frames are drawn."""
    counts = status_counts(table)
    where = {LOCALIZED: "at the pose", AMBIGUOUS: "hollow, at the best guess",
             NOT_LOCALIZED: "at the true position" if table is not None and "true_x" in table
             else "no position: not drawn"}
    return {s: f"{STATUS_LABELS[s]} ({counts[s]}, {where[s]})" for s in STATUS_ORDER}


def _status_points(df, status, label):
    color = LOCALIZATION_STATUS_COLORS[status]
    marker = LOCALIZATION_STATUS_MARKERS[status]
    sel = df[(df["status"] == status) & np.isfinite(df["plot_x"]) & np.isfinite(df["plot_y"])]
    data = {"x": sel["plot_x"].to_numpy(float), "y": sel["plot_y"].to_numpy(float),
            "frame": sel["index"].to_numpy(np.int64),
            "S": sel["similarity"].to_numpy(float),
            "keyframe": sel["keyframe"].to_numpy(np.int64),
            "runner_up": sel["runner_up"].to_numpy(np.int64)}
    vdims = ["frame", "S", "keyframe", "runner_up"]
    if "error_m" in sel:
        err = np.where(sel["status"] == LOCALIZED, sel["error_m"], sel.get("guess_error_m",
                                                                          np.nan))
        data["error (m)"] = np.asarray(err, float)
        vdims.append("error (m)")
    pts = hv.Points(data, kdims=["x", "y"], vdims=vdims, label=label)
    if status == AMBIGUOUS:
        style = dict(fill_alpha=0.0, line_color=color, line_width=2.5, size=11)
    elif status == NOT_LOCALIZED:
        style = dict(line_color=color, line_width=2.5, size=10)
    else:
        style = dict(line_color="black", line_width=0.4, size=6)
    return pts.opts(color=color, marker=marker, tools=["hover", "tap"], nonselection_alpha=1.0,
                    **style)


def status_base_layers(df, *, keyframe_poses=None, mosaic=None, mosaic_bounds=None) -> list:
    """The layers of :func:`status_trajectory_plot` that do not depend on the chosen frame
    (mosaic, ground truth, keyframes, the frames by status) for a completed table."""
    layers = []
    if mosaic is not None and mosaic_bounds is not None:
        layers.append(hv.Image(np.asarray(mosaic, np.uint8),
                               bounds=tuple(float(b) for b in mosaic_bounds),
                               kdims=["x", "y"]).opts(cmap="gray", clim=(0, 255), alpha=0.6))
    if {"true_x", "true_y"} <= set(df.columns):
        layers.append(hv.Path([df[["true_x", "true_y"]].to_numpy(float)], kdims=["x", "y"],
                              label="ground truth").opts(color="#444444", line_width=1.2,
                                                         line_dash="dashed"))
    kp = np.zeros((0, 3)) if keyframe_poses is None else np.asarray(keyframe_poses,
                                                                     float).reshape(-1, 3)
    if len(kp):
        layers += _pose_layers(kp, arrow_m=0.25, color="#9e9e9e", label="keyframes", size=5)
    labels = status_legend_labels(df)
    for status in STATUS_ORDER:        # all three always, so the legend never changes shape
        layers.append(_status_points(df, status, labels[status]))
    return layers


def status_trajectory_plot(trajectory, *, keyframe_poses=None, mosaic=None, mosaic_bounds=None,
                           chosen=None, title: str = "localized frames by status (click a frame)",
                           width: int = 640, base_layers=None):
    """Every frame of a run at its place, coloured by status; the chosen frame circled.

    Parameters
    ----------
    trajectory : pandas.DataFrame
        A :func:`workbench.state.localization_table.run_table` table.
    keyframe_poses : ndarray, (K, 3), optional
        The map's keyframes (small gray arrows).
    chosen : FrameEvidence, optional
        The chosen frame: circled in black, its best keyframe joined by a solid
        line and its runner-up by a dotted one (those layers are there, empty,
        without a chosen frame).
    base_layers : list, optional
        :func:`status_base_layers` of this table made before: a live figure
        passes the same objects on every update, so HoloViews sends only the
        chosen frame's layers to the page again.
    """
    df = complete_table(trajectory if isinstance(trajectory, pd.DataFrame)
                        else pd.DataFrame(trajectory))
    kp = np.zeros((0, 3)) if keyframe_poses is None else np.asarray(keyframe_poses,
                                                                     float).reshape(-1, 3)
    layers = list(base_layers if base_layers is not None else
                  status_base_layers(df, keyframe_poses=kp, mosaic=mosaic,
                                     mosaic_bounds=mosaic_bounds))
    # the chosen frame's layers are always there (empty without one), with fixed labels, so
    # a live figure (DynamicMap) keeps its structure and updates in place
    at, links = None, {"best": None, "runner-up": None}
    if chosen is not None:
        at = chosen.pose if chosen.pose is not None else chosen.guess_pose
        row = df.iloc[chosen.row]
        if at is None and np.isfinite(row["plot_x"]):
            at = np.array([row["plot_x"], row["plot_y"]])
        links = {"best": chosen.keyframe, "runner-up": chosen.runner_up}
    for name, dash in (("best", "solid"), ("runner-up", "dotted")):
        kf = links[name]
        ok = at is not None and kf is not None and 0 <= kf < len(kp)
        seg = ([at[0]], [at[1]], [kp[kf, 0]], [kp[kf, 1]]) if ok else ([], [], [], [])
        layers.append(hv.Segments(seg, kdims=["x0", "y0", "x1", "y1"],
                                  label=f"chosen frame to its {name} keyframe").opts(
            color="#000000", line_dash=dash, line_width=2))
    layers.append(hv.Points(([at[0]], [at[1]]) if at is not None else ([], []),
                            kdims=["x", "y"], label="chosen frame").opts(
        fill_alpha=0, line_color="#000000", size=20, line_width=2.5))
    finite = df[["plot_x", "plot_y"]].to_numpy(float)
    finite = finite[np.isfinite(finite).all(1)]
    if not len(finite) and not len(kp):
        return empty_plot("no frame has a place to be drawn", width=width)
    extra = [finite]
    if {"true_x", "true_y"} <= set(df.columns):
        extra.append(df[["true_x", "true_y"]].to_numpy(float))
    return _map_opts(hv.Overlay(layers), title=title, width=width, poses=kp,
                     bounds=mosaic_bounds, extra_xy=np.concatenate(extra))
