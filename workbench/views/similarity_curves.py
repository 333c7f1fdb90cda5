"""Similarity curves: one frame against every keyframe of the open map (what localization sees)."""

from __future__ import annotations

import math

import holoviews as hv
import numpy as np
import panel as pn
import param

from workbench import plots
from workbench.state import LocalizationState, MapState, Session
from workbench.views.common import View, html_escape, status_html

__all__ = ["SimilarityCurves"]


class SimilarityCurves(View):
    """For any frame, its similarity to every keyframe (what localization sees)."""

    localization = param.ClassSelector(class_=LocalizationState)

    def __init__(self, **params):
        super().__init__(**params)
        loc = self.localization
        n = len(loc.frames)
        self.frame = pn.widgets.EditableIntSlider(label="frame", start=0, end=max(n - 1, 1),
                                                  value=loc.frame, width=400,
                                                  css_classes=["kf-sim-frame"])
        self.frame.param.watch(lambda e: setattr(loc, "frame", int(e.new)), "value")
        self.text = pn.pane.HTML("", css_classes=["kf-sim-status"], sizing_mode="stretch_width")
        loc.param.watch(self._update_text, ["similarities"])
        self.bars = hv.DynamicMap(pn.bind(self._plot_bars, loc.param.similarities))
        self.image = hv.DynamicMap(pn.bind(self._plot_frame, loc.param.frame))
        self._update_text()

    @classmethod
    def from_session(cls, session: Session, *, maps: MapState | None = None,
                     frames=None, groundtruth=None) -> "SimilarityCurves":
        """Similarity of ``frames`` (default: the session's) to the open map's keyframes."""
        maps = maps or MapState(session)
        return cls(localization=LocalizationState(session, maps, frames=frames,
                                                  groundtruth=groundtruth))

    def _update_text(self, *events):
        loc = self.localization
        if loc.similarities is None:
            self.text.object = status_html(loc.message or "open a map to compare frames with "
                                            "its keyframes", False)
            return
        s = loc.similarities
        best = loc.best_keyframe
        parts = [f"frame <b>{loc.frame}</b>: best keyframe "
                 f"<b class='kf-best-keyframe'>{'-' if best is None else best}</b>"
                 f" (S = {float(np.max(s)) if s.size else 0.0:.1f})"]
        if loc.pose is not None:
            parts.append(f"localized at x = {loc.pose[0]:.2f} m, y = {loc.pose[1]:.2f} m, "
                         f"heading {math.degrees(loc.pose[2]):.1f} deg")
        else:
            parts.append(f"not localized ({html_escape(loc.reason)})")
        if loc.true_pose is not None:
            tp = loc.true_pose
            extra = ""
            if loc.pose is not None:
                err = float(np.hypot(loc.pose[0] - tp[0], loc.pose[1] - tp[1]))
                style = "color:#b71c1c;font-weight:bold" if err > 0.5 else "color:#1b5e20"
                extra = f", <span class='kf-sim-error' style='{style}'>error {err:.2f} m</span>"
            parts.append(f"truth x = {tp[0]:.2f} m, y = {tp[1]:.2f} m (nearest keyframe "
                         f"{loc.nearest_keyframe}){extra}")
        self.text.object = "<div style='font-size:14px'>" + " &nbsp;|&nbsp; ".join(parts) + \
            "</div>"

    def _plot_bars(self, sims):
        loc = self.localization
        if sims is None:
            return plots.keyframe_similarity_plot(np.zeros(0), width=620)
        return plots.keyframe_similarity_plot(
            sims, best=loc.best_keyframe, true_keyframe=loc.nearest_keyframe, width=620,
            title=f"S of frame {loc.frame} against every keyframe (red: best; green outline: "
                  "true nearest)")

    def _plot_frame(self, frame):
        return plots.frame_image(self.localization.frames.read(frame), title=f"frame {frame}",
                                 width=280)

    def __panel__(self):
        return pn.Column(self.frame, self.text,
                         pn.Row(pn.pane.HoloViews(self.bars, css_classes=["kf-plot-similarities"],
                                                  linked_axes=False),
                                pn.pane.HoloViews(self.image, linked_axes=False)),
                         css_classes=["kf-similarity-curves"])
