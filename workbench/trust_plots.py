"""HoloViews figure of a map with its trust (issue #9): links by verdict, uncertainty, anchoring.

Over the keyframe poses of :func:`workbench.plots.map_plot`:

* verified chain links: thin orange lines between consecutive keyframes;
* verified segment anchors (a later segment's first keyframe to an earlier one):
  sky-blue lines;
* accepted loop closures: bluish-green lines;
* rejected links and closures (kept in the map, not used for the poses):
  dashed red lines, their reason in the hover;
* 2-sigma position ellipses of every keyframe (the xy block of its
  covariance), magnified by a stated factor when too small to see (the title,
  the legend label and the map view's note say by how much; shapes and relative sizes
  stay true);
* segments not anchored to the map: their own colour (reddish purple, hollow)
  and their own legend entry.
"""

from __future__ import annotations

import holoviews as hv
import numpy as np

from workbench.plots import _map_opts, _pose_layers, empty_plot
from workbench.state.map_health import ANCHOR, CHAIN, CLOSURE, MapTrust, ellipse_scale

__all__ = ["TRUST_COLORS", "trust_map_plot", "ellipse_paths"]

#: Colours of the map-trust layers.
TRUST_COLORS = {"chain": "#ff7f0e", "anchor": "#56B4E9", "closure": "#009E73",
                "rejected": "#d62728",
                "ellipse": "#0072B2", "unanchored": "#CC79A7"}
_SEGMENT_PALETTE = ["#ff7f0e", "#1f77b4", "#9467bd", "#8c564b", "#e377c2", "#17becf"]


def ellipse_paths(poses, covariances, *, sigmas: float = 2.0, scale: float = 1.0,
                  n_points: int = 32) -> list:
    """Closed polylines of the ``sigmas``-sigma ellipses of the xy covariances (m), each
    ``scale`` times its true size, centred on the poses; keyframes without a finite
    covariance get none."""
    p = np.asarray(poses, float).reshape(-1, 3)
    cov = np.asarray(covariances, float).reshape(-1, 3, 3)
    t = np.linspace(0.0, 2.0 * np.pi, n_points)
    circle = np.stack([np.cos(t), np.sin(t)])               # (2, n)
    out = []
    for k in range(min(len(p), len(cov))):
        c = cov[k, :2, :2]
        if not np.isfinite(c).all():
            continue
        w, v = np.linalg.eigh(0.5 * (c + c.T))
        axes = v * (sigmas * scale * np.sqrt(np.clip(w, 0.0, None)))   # columns: semi-axes
        out.append((axes @ circle).T + p[k, :2])
    return out


def _link_segments(poses, links, label, color, dash):
    xy = np.asarray(poses, float)
    src = np.array([ln.src for ln in links], int)
    dst = np.array([ln.dst for ln in links], int)
    ok = (src >= 0) & (src < len(xy)) & (dst >= 0) & (dst < len(xy))
    src, dst = src[ok], dst[ok]
    notes = [ln.note or ("verified" if ln.verified else "rejected")
             for ln, keep in zip(links, ok) if keep]
    data = {"x0": xy[src, 0], "y0": xy[src, 1], "x1": xy[dst, 0], "y1": xy[dst, 1],
            "link": [f"{ln.kind} {ln.src} -> {ln.dst}" for ln, keep in zip(links, ok) if keep],
            "note": notes}
    return hv.Segments(data, kdims=["x0", "y0", "x1", "y1"], vdims=["link", "note"],
                       label=label).opts(color=color, line_dash=dash,
                                         line_width=2.5 if dash != "solid" else 1.5,
                                         tools=["hover"])


def trust_map_plot(poses, trust: MapTrust, *, segments=None, mosaic=None, mosaic_bounds=None,
                   selected=None, title: str = "keyframe map", width: int = 640,
                   arrow_m: float = 0.5, labels: bool = True):
    """Keyframe poses over the mosaic with the map's trust drawn (see the module).

    Parameters
    ----------
    poses : ndarray, (K, 3)
    trust : workbench.state.map_health.MapTrust
        Links with verdicts, covariances, unanchored segments.
    segments : ndarray, (K,), optional
    mosaic, mosaic_bounds, selected, title, width, arrow_m, labels
        As in :func:`workbench.plots.map_plot`.
    """
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    if not len(p):
        return empty_plot("the map has no keyframes", width=width)
    layers = []
    if mosaic is not None and mosaic_bounds is not None:
        layers.append(hv.Image(np.asarray(mosaic, np.uint8),
                               bounds=tuple(float(b) for b in mosaic_bounds),
                               kdims=["x", "y"], vdims=["mosaic"]).opts(
            cmap="gray", clim=(0, 255), alpha=0.9))
    for kinds, verified, label, color, dash in (
            ((CHAIN,), True, "chain links (verified)", TRUST_COLORS["chain"], "solid"),
            ((ANCHOR,), True, "segment anchors (verified)", TRUST_COLORS["anchor"], "solid"),
            ((CLOSURE,), True, "loop closures (accepted)", TRUST_COLORS["closure"], "solid"),
            ((CHAIN, ANCHOR), False, "links rejected", TRUST_COLORS["rejected"], "dashed"),
            ((CLOSURE,), False, "closures rejected", TRUST_COLORS["rejected"], "dashed")):
        sel = [ln for kind in kinds for ln in trust.select(kind, verified)]
        if sel or (kinds == (CHAIN,) and verified):
            layers.append(_link_segments(p, sel, f"{label} ({len(sel)})", color, dash))
    scale = 1.0
    if trust.covariances is not None:
        scale = ellipse_scale(trust.covariances)
        paths = ellipse_paths(p, trust.covariances, scale=scale)
        if paths:
            what = "2-sigma ellipses" + ("" if scale == 1 else f" (drawn x{scale:g})")
            layers.append(hv.Path(paths, kdims=["x", "y"], label=what).opts(
                color=TRUST_COLORS["ellipse"], line_width=1.2))
    seg = np.zeros(len(p), int) if segments is None else np.asarray(segments, int)
    several = len(np.unique(seg)) > 1
    for s_id in np.unique(seg):
        sel = seg == s_id
        idx = np.flatnonzero(sel)
        if int(s_id) in trust.unanchored:
            lab, color = f"segment {s_id}: NOT anchored", TRUST_COLORS["unanchored"]
        else:
            lab = f"segment {s_id}" if several else "keyframes"
            color = _SEGMENT_PALETTE[int(s_id) % len(_SEGMENT_PALETTE)]
        pose_layers = _pose_layers(p[sel], arrow_m=arrow_m, color=color, label=lab)
        # the hover names the map's keyframe index, not the position within the segment
        pose_layers[1] = pose_layers[1].clone(data=(p[sel, 0], p[sel, 1], idx))
        if int(s_id) in trust.unanchored:
            pose_layers[1] = pose_layers[1].opts(fill_alpha=0.0, line_color=color, line_width=2.5,
                                                 size=9)
        layers += pose_layers
    if selected is not None and 0 <= int(selected) < len(p):
        k = int(selected)
        layers.append(hv.Points(([p[k, 0]], [p[k, 1]]), label=f"selected: keyframe {k}").opts(
            fill_alpha=0, line_color="#d62728", size=20, line_width=3))
    if labels and len(p) <= 120:
        layers.append(hv.Labels((p[:, 0], p[:, 1], [str(i) for i in range(len(p))]),
                                kdims=["x", "y"], vdims=["k"]).opts(
            text_font_size="7pt", yoffset=0.18, text_color="#222222"))
    if scale != 1:
        title = f"{title}; ellipses x{scale:g}"
    return _map_opts(hv.Overlay(layers), title=title, width=width, poses=p, bounds=mosaic_bounds)
