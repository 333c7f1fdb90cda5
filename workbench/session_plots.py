"""HoloViews layers of a merged map's sessions: keyframes coloured by session, the cross-map links.

:func:`session_layers` draws, for every session of
:func:`workbench.state.session_rows`:

* its keyframes in the session's colour, the legend entry naming its source,
  status and the annotator's verdict; a session whose placement the annotator
  REJECTED is drawn hollow with red outlines (its poses are where a placement
  nobody trusts put them);
* the verified cross-map links that placed it: thick dotted lines in its
  colour (red and dashed for a rejected placement), the merge's note in the
  hover;
* its cross-map links the robust solve switched off: thin dashed gray lines.

:func:`workbench.trust_plots.trust_map_plot` draws these instead of its
segment-coloured keyframes when it is given the rows, and leaves the
cross-map links out of its closure layers.
"""

from __future__ import annotations

import holoviews as hv
import numpy as np

from workbench.plots import _pose_layers
from workbench.state.sessions import REJECTED_COLOR

__all__ = ["session_layers", "cross_link_pairs", "SWITCHED_OFF_COLOR"]

#: Colour of the cross-map links the merge's robust solve switched off.
SWITCHED_OFF_COLOR = "#757575"


def cross_link_pairs(rows, links) -> set:
    """``{(src, dst)}`` of every cross-map link of the rows (the trust layers leave them out)."""
    return {(int(links[j].src), int(links[j].dst)) for r in rows
            for j in (*r.cross_links, *r.switched_off)}


def _links_layer(poses, links, indices, *, label, color, dash, width):
    idx = [j for j in indices if 0 <= links[j].src < len(poses) and 0 <= links[j].dst < len(poses)]
    src = np.array([links[j].src for j in idx], int)
    dst = np.array([links[j].dst for j in idx], int)
    data = {"x0": poses[src, 0], "y0": poses[src, 1], "x1": poses[dst, 0], "y1": poses[dst, 1],
            "link": [f"cross-map {links[j].src} -> {links[j].dst}" for j in idx],
            "note": [links[j].note or "" for j in idx]}
    return hv.Segments(data, kdims=["x0", "y0", "x1", "y1"], vdims=["link", "note"],
                       label=label).opts(color=color, line_dash=dash, line_width=width,
                                         tools=["hover"])


def session_layers(poses, rows, links, *, shown=None, arrow_m: float = 0.5) -> list:
    """The layers of the sessions (see the module): links first, then the keyframes.

    Parameters
    ----------
    poses : ndarray, (K, 3)
    rows : list of workbench.state.SessionRow
    links : sequence of MapLink (or objects with ``src``, ``dst``, ``note``)
        The map's links; the rows index into them.
    shown : ndarray, (K,) bool, optional
        Keyframes drawn (those in the map's frame); default all.
    """
    p = np.asarray(poses, float).reshape(-1, 3)
    shown = np.ones(len(p), bool) if shown is None else np.asarray(shown, bool)
    layers = []
    for r in rows:
        if r.cross_links:
            what = "REJECTED placement" if r.rejected else "placed"
            layers.append(_links_layer(
                p, links, r.cross_links,
                label=f"cross-map links, session {r.session} {what} ({len(r.cross_links)})",
                color=REJECTED_COLOR if r.rejected else r.color,
                dash="dashed" if r.rejected else "dotted", width=3.0))
    off = [j for r in rows for j in r.switched_off]
    if off:
        layers.append(_links_layer(p, links, off, label=f"cross-map links switched off "
                                                        f"({len(off)})",
                                   color=SWITCHED_OFF_COLOR, dash="dashed", width=1.2))
    for r in rows:
        idx = np.array([k for k in r.keyframes if 0 <= k < len(p) and shown[k]], int)
        if not idx.size:
            continue
        label = r.label + (" - drawn hollow" if r.rejected else "")
        pose_layers = _pose_layers(p[idx], arrow_m=arrow_m, color=r.color, label=label)
        # the hover names the map's keyframe index and its session
        points = pose_layers[1].clone(data=(p[idx, 0], p[idx, 1], idx))
        if r.rejected:
            points = points.opts(fill_alpha=0.0, line_color=REJECTED_COLOR, line_width=2.5,
                                 size=10)
            pose_layers[0] = pose_layers[0].opts(line_dash="dashed", alpha=0.6)
        pose_layers[1] = points
        layers += pose_layers
    return layers
