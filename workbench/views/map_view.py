"""The map view: keyframe poses over the ceiling mosaic, a clicked keyframe, a localized run."""

from __future__ import annotations

import math

import holoviews as hv
import numpy as np
import panel as pn
import param

from workbench import plots
from workbench.state import LocalizationState, MapState, Session
from workbench.views.common import Poller, View, mosaic_args, status_html

__all__ = ["MapView"]


class MapView(View):
    """Keyframe poses with heading arrows over the mosaic; click a keyframe; localization."""

    maps = param.ClassSelector(class_=MapState)
    localization = param.ClassSelector(class_=LocalizationState)
    selected = param.Integer(default=0, bounds=(0, None))
    tick = param.Integer(default=0)

    def __init__(self, **params):
        super().__init__(**params)
        self.tap = hv.streams.Tap(x=None, y=None)
        self.tap.add_subscriber(self._on_tap)
        self.keyframe_select = pn.widgets.IntInput(label="keyframe", start=0, value=0, width=120,
                                                   css_classes=["kf-map-keyframe"])
        self.keyframe_select.param.watch(lambda e: setattr(self, "selected", int(e.new)), "value")
        self.localize_button = pn.widgets.Button(label="localize every frame", width=180,
                                                 color="primary",
                                                 css_classes=["kf-localize"])
        self.cancel_button = pn.widgets.Button(label="cancel", width=80, color="danger",
                                               disabled=True, css_classes=["kf-localize-cancel"])
        self.progress = pn.indicators.Progress(value=0, max=100, width=200,
                                               css_classes=["kf-localize-progress"])
        self.loc_status = pn.pane.HTML("", css_classes=["kf-localize-status"],
                                       sizing_mode="stretch_width")
        self.localize_button.on_click(self._localize)
        self.cancel_button.on_click(lambda e: self.localization.cancel(wait=False))
        self._poller = Poller(self._refresh_loc, lambda: self.localization.running)
        self.map_pane = pn.pane.HoloViews(self._map_plot(), css_classes=["kf-plot-map"],
                                          linked_axes=False)
        self.info = pn.pane.HTML("", css_classes=["kf-keyframe-info"], width=320)
        self.kf_image = hv.DynamicMap(pn.bind(self._plot_kf, self.param.selected,
                                              self.param.tick))
        self.traj_pane = pn.pane.HoloViews(self._traj_plot(), css_classes=["kf-plot-trajectory"],
                                           linked_axes=False)
        self.maps.param.watch(self._on_map, ["version"])
        self.param.watch(self._on_selected, ["selected"])
        self.param.watch(lambda e: setattr(self.map_pane, "object", self._map_plot()),
                         ["selected"])
        self._on_selected()

    @classmethod
    def from_session(cls, session: Session, *, maps: MapState | None = None) -> "MapView":
        """The map view of ``session``'s open map (a notebook one-liner)."""
        maps = maps or MapState(session)
        return cls(maps=maps, localization=LocalizationState(session, maps))

    def _on_map(self, *events):
        kmap = self.maps.kmap
        n = 0 if kmap is None else len(kmap)
        self.keyframe_select.end = max(n - 1, 0)
        self.selected = 0
        self.map_pane.object = self._map_plot()
        self.traj_pane.object = self._traj_plot()
        self.tick += 1
        self._on_selected()

    def _map_plot(self):
        kmap = self.maps.kmap
        if kmap is None:
            return plots.empty_plot("no map open", width=640)
        el = plots.map_plot(kmap.poses, segments=kmap.segments, width=640,
                            selected=self.selected if 0 <= self.selected < len(kmap) else None,
                            title=f"{len(kmap)} keyframes: global poses over the ceiling mosaic "
                                  "(click a keyframe)", **mosaic_args(self.maps))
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
        kmap = self.maps.kmap
        if kmap is None or not 0 <= self.selected < len(kmap):
            self.info.object = ""
            return
        k = self.selected
        x, y, h = kmap.poses[k]
        rows = [f"<b>keyframe {k}</b> = frame {int(kmap.frame_indices[k])}, segment "
                f"{int(kmap.segments[k])}",
                f"pose x = {x:.2f} m, y = {y:.2f} m, heading = {math.degrees(h):.1f} deg"]
        for ln in kmap.links:
            if k in (ln.src, ln.dst):
                other = ln.dst if ln.src == k else ln.src
                rows.append(f"link {ln.src} -> {ln.dst} (with {other}): {ln.n_points} points, "
                            f"residual {ln.residual_px:.2f} px, S = {ln.similarity:.1f}, "
                            f"d = ({ln.relative_pose[0]:.2f}, {ln.relative_pose[1]:.2f}) m, "
                            f"{math.degrees(ln.relative_pose[2]):.1f} deg")
        self.info.object = "<div style='font-size:12px'>" + "<br>".join(rows) + "</div>"

    def _plot_kf(self, selected, tick):
        kmap = self.maps.kmap
        if kmap is None or not 0 <= selected < len(kmap):
            return plots.frame_image(np.zeros((240, 320)), title="no keyframe", width=320)
        return plots.frame_image(kmap.images[selected], title=f"keyframe {selected} "
                                 f"(frame {int(kmap.frame_indices[selected])})", width=320)

    def _traj_plot(self):
        loc = self.localization
        kmap = self.maps.kmap
        if loc is None or loc.trajectory is None or kmap is None:
            return plots.empty_plot("press 'localize every frame' to localize the session's "
                                    "frames on this map", width=640, height=200)
        return plots.trajectory_plot(loc.trajectory, keyframe_poses=kmap.poses, width=640,
                                     **mosaic_args(self.maps))

    def _localize(self, event):
        self.localization.run()
        self._refresh_loc()
        self._poller.start()

    def _refresh_loc(self):
        loc = self.localization
        self.progress.value = int(round(100 * loc.progress))
        self.progress.active = bool(loc.running)
        self.cancel_button.disabled = not loc.running
        self.localize_button.disabled = loc.running
        self.loc_status.object = status_html(loc.message, True)
        if not loc.running:
            self.traj_pane.object = self._traj_plot()

    def __panel__(self):
        side = pn.Column(self.keyframe_select,
                         pn.pane.HoloViews(self.kf_image, css_classes=["kf-plot-map-keyframe"],
                                           linked_axes=False),
                         self.info)
        loc = pn.Column(pn.pane.Markdown("### Localization on this map"),
                        pn.Row(self.localize_button, self.cancel_button, self.progress),
                        self.loc_status, self.traj_pane)
        return pn.Column(pn.Row(self.map_pane, side), loc, css_classes=["kf-map-view"])
