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
* segments not anchored to the map are NOT drawn over the map's frame (their
  poses are in frames of their own, so they would land at meaningless places):
  the title says how many keyframes were left out, and :func:`segment_panels`
  draws each such segment in a panel of its own (its own colour, reddish purple,
  hollow).

A merged map's sessions (given as ``sessions``, the rows of
:func:`workbench.state.session_rows`) are drawn by
:func:`workbench.session_plots.session_layers`: keyframes coloured by session,
the cross-map links that placed each one.
"""

from __future__ import annotations

import holoviews as hv
import numpy as np

from workbench.plots import _map_opts, _pose_layers, empty_plot
from workbench.session_plots import cross_link_pairs, session_layers
from workbench.state.map_health import ANCHOR, CHAIN, CLOSURE, MapTrust, ellipse_scale

__all__ = ["TRUST_COLORS", "trust_map_plot", "ellipse_paths", "segment_panels",
           "main_frame_keyframes"]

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


def main_frame_keyframes(trust: MapTrust, segments, n_keyframes: int) -> np.ndarray:
    """Boolean mask of the keyframes whose poses are in the map's frame (not in a segment
    that ``trust`` lists as unanchored)."""
    seg = np.zeros(int(n_keyframes), int) if segments is None else np.asarray(segments, int)
    return ~np.isin(seg, sorted(trust.unanchored))


def segment_panels(poses, trust: MapTrust, segments, *, width: int = 320,
                   arrow_m: float = 0.5) -> list:
    """One small figure per unanchored segment, its keyframes in their own frame.

    Each panel draws the segment's keyframes (the map's indices in the hover)
    with their verified chain links, titled ``segment N: NOT anchored (own
    frame)``; empty when every segment is anchored.
    """
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    seg = np.zeros(len(p), int) if segments is None else np.asarray(segments, int)
    panels = []
    for s_id in sorted(int(v) for v in np.unique(seg) if int(v) in trust.unanchored):
        idx = np.flatnonzero(seg == s_id)
        color = TRUST_COLORS["unanchored"]
        label = f"segment {s_id}: NOT anchored"
        chain = [ln for ln in trust.select(CHAIN, True) if seg[ln.src] == s_id == seg[ln.dst]]
        layers = [_link_segments(p, chain, f"chain links ({len(chain)})",
                                 TRUST_COLORS["chain"], "solid")]
        pose_layers = _pose_layers(p[idx], arrow_m=arrow_m, color=color, label=label)
        pose_layers[1] = pose_layers[1].clone(data=(p[idx, 0], p[idx, 1], idx)).opts(
            fill_alpha=0.0, line_color=color, line_width=2.5, size=9)
        layers += pose_layers
        layers.append(hv.Labels((p[idx, 0], p[idx, 1], [str(i) for i in idx]),
                                kdims=["x", "y"], vdims=["k"]).opts(
            text_font_size="7pt", yoffset=0.18, text_color="#222222"))
        panels.append(_map_opts(hv.Overlay(layers),
                                title=f"segment {s_id}: NOT anchored (own frame), "
                                      f"{len(idx)} keyframes",
                                width=width, poses=p[idx]))
    return panels


def trust_map_plot(poses, trust: MapTrust, *, segments=None, mosaic=None, mosaic_bounds=None,
                   selected=None, title: str = "keyframe map", width: int = 640,
                   arrow_m: float = 0.5, labels: bool = True, sessions=None, links=None):
    """Keyframe poses over the mosaic with the map's trust drawn (see the module).

    Parameters
    ----------
    poses : ndarray, (K, 3)
    trust : workbench.state.map_health.MapTrust
        Links with verdicts, covariances, unanchored segments.
    segments : ndarray, (K,), optional
    mosaic, mosaic_bounds, selected, title, width, arrow_m, labels
        As in :func:`workbench.plots.map_plot`.
    sessions : list of workbench.state.SessionRow, optional
        A merged map's sessions: keyframes coloured by session (not by
        segment) and the cross-map links drawn by session
        (:mod:`workbench.session_plots`).
    links : sequence of MapLink, optional
        The map's links (what the rows index into; needed with ``sessions``).

    Only the keyframes in the map's frame are drawn (with the links between
    them); the keyframes of unanchored segments are left out, and the title
    says so (:func:`segment_panels` draws them).
    """
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    if not len(p):
        return empty_plot("the map has no keyframes", width=width)
    seg = np.zeros(len(p), int) if segments is None else np.asarray(segments, int)
    main = main_frame_keyframes(trust, seg, len(p))
    if not main.all():
        left = sorted(int(v) for v in np.unique(seg[~main]))
        title = (f"{title}; NOT drawn: {int((~main).sum())} keyframes of unanchored "
                 f"segment(s) {', '.join(map(str, left))} (frames of their own)")
    by_session = bool(sessions) and links is not None
    cross = cross_link_pairs(sessions, links) if by_session else set()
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
        sel = [ln for kind in kinds for ln in trust.select(kind, verified)
               if 0 <= ln.src < len(p) and 0 <= ln.dst < len(p) and main[ln.src] and main[ln.dst]
               and (ln.src, ln.dst) not in cross]
        if sel or (kinds == (CHAIN,) and verified):
            layers.append(_link_segments(p, sel, f"{label} ({len(sel)})", color, dash))
    scale = 1.0
    if trust.covariances is not None:
        scale = ellipse_scale(trust.covariances)
        cov = np.asarray(trust.covariances, float).reshape(-1, 3, 3)[:len(p)]
        keep = main[:len(cov)]
        paths = ellipse_paths(p[:len(cov)][keep], cov[keep], scale=scale)
        if paths:
            what = "2-sigma ellipses" + ("" if scale == 1 else f" (drawn x{scale:g})")
            layers.append(hv.Path(paths, kdims=["x", "y"], label=what).opts(
                color=TRUST_COLORS["ellipse"], line_width=1.2))
    drawn_segments = np.unique(seg[main])
    several = len(np.unique(seg)) > 1
    if by_session:
        layers += session_layers(p, sessions, links, shown=main, arrow_m=arrow_m)
    for s_id in [] if by_session else drawn_segments:
        sel = seg == s_id
        idx = np.flatnonzero(sel)
        lab = f"segment {s_id}" if several else "keyframes"
        color = _SEGMENT_PALETTE[int(s_id) % len(_SEGMENT_PALETTE)]
        pose_layers = _pose_layers(p[sel], arrow_m=arrow_m, color=color, label=lab)
        # the hover names the map's keyframe index, not the position within the segment
        pose_layers[1] = pose_layers[1].clone(data=(p[sel, 0], p[sel, 1], idx))
        layers += pose_layers
    if selected is not None and 0 <= int(selected) < len(p) and main[int(selected)]:
        k = int(selected)
        layers.append(hv.Points(([p[k, 0]], [p[k, 1]]), label=f"selected: keyframe {k}").opts(
            fill_alpha=0, line_color="#d62728", size=20, line_width=3))
    shown = np.flatnonzero(main)
    if labels and len(shown) <= 120:
        layers.append(hv.Labels((p[shown, 0], p[shown, 1], [str(i) for i in shown]),
                                kdims=["x", "y"], vdims=["k"]).opts(
            text_font_size="7pt", yoffset=0.18, text_color="#222222"))
    if scale != 1:
        title = f"{title}; ellipses x{scale:g}"
    return _map_opts(hv.Overlay(layers), title=title, width=width, poses=p[main],
                     bounds=mosaic_bounds)
