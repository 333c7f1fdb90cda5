"""The whole workbench: every view of one session in tabs (what ``apps/workbench.py`` serves)."""

from __future__ import annotations

import panel as pn
import param

from workbench.state import (AnnotationState, LocalizationState, MapState, PairState, Session,
                             SessionsState, StepperState)
from workbench.views.annotation_panel import AnnotationPanel
from workbench.views.common import View, html_escape, run_later, short_path
from workbench.views.keyframe_stepper import KeyframeStepper
from workbench.views.map_view import MapView
from workbench.views.maps_panel import MapsPanel
from workbench.views.pair_inspector import PairInspector
from workbench.views.similarity_curves import SimilarityCurves

__all__ = ["Workbench"]


class Workbench(View):
    """All views of one session in tabs (what ``apps/workbench.py`` serves)."""

    session = param.ClassSelector(class_=Session)
    title = param.String(default="kfmap workbench")
    notice = param.String(default="", doc="A problem to show above everything (e.g. a map "
                                          "that could not be opened).")
    root = param.String(default=None, allow_None=True, constant=True,
                        doc="The served folder: every path the page names stays inside it "
                            "(None: anywhere, as in a notebook).")

    def __init__(self, *, localize_frames=None, localize_groundtruth=None, **params):
        super().__init__(**params)
        s = self.session
        self.maps = MapState(s, root=self.root)
        self.pair_state = PairState(s)
        self.stepper_state = StepperState(s)
        self.annotation_state = AnnotationState(self.maps)
        self.sessions_state = SessionsState(self.maps, self.annotation_state)
        self.localization = LocalizationState(s, self.maps, frames=localize_frames,
                                              groundtruth=localize_groundtruth)
        # its refresh after a parameter change waits for the next tick (the pair
        # inspector answers first)
        self.pair = PairInspector(state=self.pair_state)
        self.stepper = KeyframeStepper(state=self.stepper_state)
        self.map_view = MapView(maps=self.maps, localization=self.localization,
                                sessions=self.sessions_state)
        self.curves = SimilarityCurves(localization=self.localization)
        self.annotations = AnnotationPanel(state=self.annotation_state)
        self.maps_panel = MapsPanel(maps=self.maps)
        self._pending = None
        self.tabs = pn.Tabs(("Pair inspector", self.pair), ("Keyframe stepper", self.stepper),
                            ("Map", self.map_view), ("Similarity to keyframes", self.curves),
                            ("Annotations", self.annotations), ("Maps", self.maps_panel),
                            # every tab rendered once at load: with dynamic tabs Panel 1.9
                            # re-renders a tab on each switch and points its loading.css at
                            # the CDN (a console error offline)
                            dynamic=False, css_classes=["kf-tabs"])
        self.tabs.param.watch(self._on_tab, ["active"])
        doc = pn.state.curdoc
        if doc is not None and doc.session_context is not None:
            # the similarity refresh after a map / parameter change (a match against every
            # keyframe) waits until its tab is shown, so the pair inspector answers alone
            self.localization.scheduler = self._schedule_localization
            self._doc = doc
        self.header = pn.pane.HTML(self._header(), sizing_mode="stretch_width",
                                   css_classes=["kf-header"])
        self.maps.param.watch(self._on_map, ["version"])
        self._on_map()
        self.banner = pn.pane.HTML(self._banner(), css_classes=["kf-app-message"],
                                   sizing_mode="stretch_width", visible=bool(self.notice))
        self.param.watch(self._on_notice, ["notice"])

    #: tabs that show LocalizationState (map, similarity to keyframes)
    LOCALIZATION_TABS = (2, 3)

    def _schedule_localization(self, fn):
        if self.tabs.active in self.LOCALIZATION_TABS:
            run_later(self._doc, fn)
        else:
            self._pending = fn

    def _on_tab(self, event):
        if event.new in self.LOCALIZATION_TABS and self._pending is not None:
            fn, self._pending = self._pending, None
            fn()

    def _on_map(self, *events):
        self.header.object = self._header()
        kmap = self.maps.kmap
        self.pair.set_keyframes([] if kmap is None else kmap.frame_indices)

    def _banner(self) -> str:
        if not self.notice:
            return ""
        return ('<div style="padding:8px 12px;background:#ffebee;color:#b71c1c;'
                f'border-radius:4px;font-size:14px">{html_escape(self.notice)}</div>')

    def _on_notice(self, event):
        self.banner.object = self._banner()
        self.banner.visible = bool(self.notice)

    @classmethod
    def from_session(cls, session: Session, **kw) -> "Workbench":
        return cls(session=session, **kw)

    def _header(self) -> str:
        s = self.session
        m = self.maps
        mp = ("no map open" if m.kmap is None else
              f"map {short_path(m.path)} ({len(m.kmap)} keyframes)")
        return (f"<div style='display:flex;align-items:baseline;gap:18px;padding:4px 8px;"
                f"border-bottom:2px solid #1f77b4'><span style='font-size:22px;"
                f"font-weight:bold;color:#1f77b4'>{html_escape(self.title)}</span>"
                f"<span style='color:#444' title='{html_escape(s.source_label)}'>frames: "
                f"{html_escape(short_path(s.source_label))} "
                f"({s.n_frames})</span><span class='kf-open-map' style='color:#444'>"
                f"{html_escape(mp)}</span></div>")

    def __panel__(self):
        return pn.Column(self.header, self.banner, self.tabs, sizing_mode="stretch_width")
