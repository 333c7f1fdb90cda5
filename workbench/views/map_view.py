"""The map view: keyframe poses over the ceiling mosaic with the map's trust (links by verdict,
uncertainty ellipses, unanchored segments, the health summary), a clicked keyframe, and the
localization of a run (:class:`workbench.views.localization_view.LocalizationView`); a merged
map's sessions in colours with the cross-map links that placed them, and their legend with accept /
reject of each placement (:class:`workbench.views.sessions_panel.SessionsPanel`)."""

from __future__ import annotations

import math

import holoviews as hv
import numpy as np
import panel as pn
import param

from workbench import plots
from workbench.state import (AnnotationState, LocalizationState, MapState, Session,
                             SessionsState)
from workbench.state.map_health import ellipse_scale, health_lines, map_trust
from workbench.trust_plots import trust_map_plot
from workbench.views.common import View, html_escape, mosaic_args
from workbench.views.localization_view import LocalizationView
from workbench.views.sessions_panel import SessionsPanel

__all__ = ["MapView"]


class MapView(View):
    """Keyframe poses with heading arrows over the mosaic; click a keyframe; localization."""

    maps = param.ClassSelector(class_=MapState)
    localization = param.ClassSelector(class_=LocalizationState)
    sessions = param.ClassSelector(class_=SessionsState, default=None, allow_None=True)
    selected = param.Integer(default=0, bounds=(0, None))
    tick = param.Integer(default=0)

    def __init__(self, **params):
        super().__init__(**params)
        self.tap = hv.streams.Tap(x=None, y=None)
        self.tap.add_subscriber(self._on_tap)
        self.keyframe_select = pn.widgets.IntInput(label="keyframe", start=0, value=0, width=120,
                                                   css_classes=["kf-map-keyframe"])
        self.keyframe_select.param.watch(lambda e: setattr(self, "selected", int(e.new)), "value")
        self.localization_view = (None if self.localization is None else
                                  LocalizationView(localization=self.localization, maps=self.maps))
        self.health = pn.pane.HTML("", css_classes=["kf-map-health"], width=320)
        self.map_pane = pn.pane.HoloViews(self._map_plot(), css_classes=["kf-plot-map"],
                                          linked_axes=False)
        self.info = pn.pane.HTML("", css_classes=["kf-keyframe-info"], width=320)
        self.sessions_panel = (None if self.sessions is None else
                               SessionsPanel(state=self.sessions))
        if self.sessions is not None:
            self.sessions.param.watch(lambda e: setattr(self.map_pane, "object",
                                                        self._map_plot()), ["version"])
        self.kf_image = hv.DynamicMap(pn.bind(self._plot_kf, self.param.selected,
                                              self.param.tick))
        self.maps.param.watch(self._on_map, ["version"])
        self.param.watch(self._on_selected, ["selected"])
        self.param.watch(lambda e: setattr(self.map_pane, "object", self._map_plot()),
                         ["selected"])
        self._on_selected()

    @classmethod
    def from_session(cls, session: Session, *, maps: MapState | None = None) -> "MapView":
        """The map view of ``session``'s open map (a notebook one-liner)."""
        maps = maps or MapState(session)
        return cls(maps=maps, localization=LocalizationState(session, maps),
                   sessions=SessionsState(maps, AnnotationState(maps)))

    def _on_map(self, *events):
        kmap = self.maps.kmap
        n = 0 if kmap is None else len(kmap)
        self.keyframe_select.end = max(n - 1, 0)
        self.selected = 0
        self.map_pane.object = self._map_plot()
        self.tick += 1
        self._on_selected()

    def _map_plot(self):
        kmap = self.maps.kmap
        if kmap is None:
            return plots.empty_plot("no map open", width=640)
        rows = self.sessions.rows if self.sessions is not None else []
        el = trust_map_plot(kmap.poses, map_trust(kmap), segments=kmap.segments, width=640,
                            selected=self.selected if 0 <= self.selected < len(kmap) else None,
                            sessions=rows if len(rows) > 1 else None, links=kmap.links,
                            title=f"{len(kmap)} keyframes over the ceiling mosaic (click one)",
                            **mosaic_args(self.maps))
        self.tap.source = el
        return el

    def _on_tap(self, x=None, y=None, **kw):
        kmap = self.maps.kmap
        if kmap is None or x is None or y is None:
            return
        d = np.hypot(kmap.poses[:, 0] - x, kmap.poses[:, 1] - y)
        k = int(np.argmin(d))
        if d[k] < 1.0:
            self.keyframe_select.value = k

    def _on_selected(self, *events):
        self.health.object = self._health_html()
        kmap = self.maps.kmap
        if kmap is None or not 0 <= self.selected < len(kmap):
            self.info.object = ""
            return
        k = self.selected
        x, y, h = kmap.poses[k]
        rows = [f"<b>keyframe {k}</b> = frame {int(kmap.frame_indices[k])}, segment "
                f"{int(kmap.segments[k])}",
                *self._session_line(k),
                f"pose x = {x:.2f} m, y = {y:.2f} m, heading = {math.degrees(h):.1f} deg"]
        trust = map_trust(kmap)
        if trust.covariances is not None and np.isfinite(trust.covariances[k]).all():
            c = trust.covariances[k]
            rows.append(f"sigma x = {math.sqrt(max(c[0, 0], 0)):.3f} m, y = "
                        f"{math.sqrt(max(c[1, 1], 0)):.3f} m, heading = "
                        f"{math.degrees(math.sqrt(max(c[2, 2], 0))):.2f} deg")
        for ln, tl in zip(kmap.links, trust.links):
            if k in (ln.src, ln.dst):
                other = ln.dst if ln.src == k else ln.src
                verdict = ("verified" if tl.verified else
                           f"<b style='color:#b71c1c'>REJECTED</b>: {html_escape(tl.note or '-')}")
                rows.append(f"{tl.kind} link {ln.src} -> {ln.dst} (with {other}, {verdict}): "
                            f"{ln.n_points} points, "
                            f"residual {ln.residual_px:.2f} px, S = {ln.similarity:.1f}, "
                            f"d = ({ln.relative_pose[0]:.2f}, {ln.relative_pose[1]:.2f}) m, "
                            f"{math.degrees(ln.relative_pose[2]):.1f} deg")
        self.info.object = "<div style='font-size:12px'>" + "<br>".join(rows) + "</div>"

    def _session_line(self, k: int) -> list:
        """The keyframe's session and its source, for a merged map."""
        row = None
        if self.sessions is not None and self.sessions.merged:
            row = next((r for r in self.sessions.rows if k in r.keyframes), None)
        if row is None:
            return []
        return [f"session {row.session}: {html_escape(row.source)} ({html_escape(row.status)}"
                + (f", placement {html_escape(row.verdict)}" if row.verdict else "") + ")"]

    def _plot_kf(self, selected, tick):
        kmap = self.maps.kmap
        if kmap is None or not 0 <= selected < len(kmap):
            return plots.frame_image(np.zeros((240, 320)), title="no keyframe", width=320)
        return plots.frame_image(kmap.images[selected], title=f"keyframe {selected} "
                                 f"(frame {int(kmap.frame_indices[selected])})", width=320)

    def _health_html(self) -> str:
        kmap = self.maps.kmap
        if kmap is None:
            return ""
        style = {"warning": "background:#ffebee;color:#b71c1c;font-weight:bold;font-size:14px;"
                            "padding:6px 8px;border-left:6px solid #b71c1c",
                 "bad": "color:#b71c1c", "good": "color:#1b5e20", "info": "color:#333"}
        rows = [f'<div class="kf-health-{ln.level}" style="{style.get(ln.level, "")};'
                f'margin:2px 0">{html_escape(ln.text)}</div>' for ln in health_lines(kmap)]
        cov = map_trust(kmap).covariances
        if cov is not None:
            scale = ellipse_scale(cov)
            rows.append('<div class="kf-ellipse-note" style="color:#555;margin-top:4px">'
                        "blue ellipses: 2-sigma position uncertainty of each keyframe, "
                        + ("true to scale" if scale == 1 else
                           f"drawn {scale:g} times their true size (shapes true)") + "</div>")
        return ("<div style='font-size:12px'><b>Map health</b>" + "".join(rows) + "</div>")

    def __panel__(self):
        side = pn.Column(self.keyframe_select,
                         pn.pane.HoloViews(self.kf_image, css_classes=["kf-plot-map-keyframe"],
                                           linked_axes=False),
                         self.info)
        side.append(self.health)
        parts = [pn.Row(self.map_pane, side)]
        if self.sessions_panel is not None:
            parts.append(self.sessions_panel)
        if self.localization_view is not None:
            parts.append(self.localization_view)
        return pn.Column(*parts, css_classes=["kf-map-view"])
