"""The maps panel: open another map, save as, build a map from frames (progress, cancel)."""

from __future__ import annotations

import numpy as np
import panel as pn
import param

from workbench.state import MapState, Session, is_inside
from workbench.views.common import Poller, View, html_escape, run_later, status_html

__all__ = ["MapsPanel"]


class MapsPanel(View):
    """Open another map, save as, build a map from frames (progress, cancel)."""

    maps = param.ClassSelector(class_=MapState)

    def __init__(self, **params):
        super().__init__(**params)
        m = self.maps
        self.open_path = pn.widgets.TextInput(label="open map (path of a MAP.zarr)", width=420,
                                              css_classes=["kf-open-path"])
        self.open_button = pn.widgets.Button(label="open", width=90, color="primary",
                                             css_classes=["kf-open"])
        self.save_path = pn.widgets.TextInput(label="save as (new MAP.zarr)", width=420,
                                              css_classes=["kf-save-path"])
        self.save_button = pn.widgets.Button(label="save as", width=90,
                                             css_classes=["kf-save"])
        default_src = ""
        if m.session is not None and m.session.source_label and not \
                m.session.source_label.startswith(("preset", "keyframes of")) and \
                (m.root is None or is_inside(m.root, m.session.source_label)):
            default_src = m.session.source_label
        self.build_source = pn.widgets.TextInput(label="build from frames (folder or video)",
                                                 value=default_src, width=420,
                                                 css_classes=["kf-build-source"])
        self.build_out = pn.widgets.TextInput(label="new map path (MAP.zarr)", width=420,
                                              css_classes=["kf-build-out"])
        self.build_button = pn.widgets.Button(label="build", width=90, color="success",
                                              css_classes=["kf-build"])
        self.cancel_button = pn.widgets.Button(label="cancel", width=90, color="danger",
                                               disabled=True, css_classes=["kf-build-cancel"])
        self.progress = pn.indicators.Progress(value=0, max=100, width=300,
                                               css_classes=["kf-build-progress"])
        self.message = pn.pane.HTML("", css_classes=["kf-map-message"],
                                    sizing_mode="stretch_width")
        self.info = pn.pane.HTML("", css_classes=["kf-map-info"], sizing_mode="stretch_width")
        self.root_note = pn.pane.HTML(
            "" if m.root is None else
            f"<div style='color:#555;font-size:12px'>paths are inside the served folder "
            f"<code>{html_escape(m.root)}</code> (relative paths start there)</div>",
            css_classes=["kf-served-root"], sizing_mode="stretch_width", visible=m.root is not None)
        self.open_button.on_click(lambda e: self._after(m.open(self._text(self.open_path))))
        self.save_button.on_click(lambda e: self._after(m.save_as(self._text(self.save_path))))
        self.build_button.on_click(self._build)
        self.cancel_button.on_click(lambda e: m.cancel(wait=False))
        self._poller = Poller(self._refresh, lambda: m.building)
        doc = pn.state.curdoc
        if doc is not None and doc.session_context is not None:
            # a build ends on the page's event loop (Document.add_next_tick_callback is
            # the thread-safe way in), so the new map redraws every view from there
            m.dispatcher = lambda fn: run_later(doc, fn)
        m.param.watch(lambda *e: self._refresh(), ["version"])
        self._refresh()

    @classmethod
    def from_session(cls, session: Session) -> "MapsPanel":
        return cls(maps=MapState(session))

    @staticmethod
    def _text(widget):
        return widget.value_input or widget.value or ""

    def _after(self, ok):
        self._refresh()

    def _build(self, event):
        self.maps.build(self._text(self.build_source), self._text(self.build_out))
        self._refresh()
        self._poller.start()

    def _refresh(self):
        m = self.maps
        self.message.object = status_html(m.message, m.ok,
                                           css="kf-map-ok" if m.ok else "kf-map-error")
        self.progress.value = int(round(100 * m.progress))
        self.progress.active = bool(m.building)
        self.cancel_button.disabled = not m.building
        self.build_button.disabled = m.building
        kmap = m.kmap
        if kmap is None:
            self.info.object = "<i>no map open</i>"
            return
        prov = kmap.provenance or {}
        cam = kmap.camera
        rows = [("path", m.path), ("keyframes", len(kmap)),
                ("segments", int(len(np.unique(kmap.segments)))),
                ("camera", f"{cam.width}x{cam.height}, fx = {cam.fx:.1f}, ceiling "
                           f"{cam.ceiling_height:.2f} m"),
                ("built from", prov.get("source_path")), ("created", prov.get("created")),
                ("software", f"{prov.get('software', '')} {prov.get('software_version', '')}")]
        body = "".join(f"<tr><td style='color:#555;padding-right:10px'>{html_escape(k)}</td>"
                       f"<td class='kf-map-info-{k.replace(' ', '-')}'>{html_escape(v)}</td></tr>"
                       for k, v in rows)
        self.info.object = f"<h4>open map</h4><table style='font-size:13px'>{body}</table>"

    def __panel__(self):
        return pn.Column(
            self.message, self.info, self.root_note,
            pn.Row(self.open_path, self.open_button, align="end"),
            pn.Row(self.save_path, self.save_button, align="end"),
            pn.pane.Markdown("### Build a map"),
            self.build_source, pn.Row(self.build_out, self.build_button, self.cancel_button),
            self.progress, css_classes=["kf-maps-panel"], width=700)
