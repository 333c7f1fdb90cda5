"""The annotation panel: region labels, accept / reject, signs placed by clicking, notes."""

from __future__ import annotations

import io
import json
from pathlib import Path
import tempfile

import holoviews as hv
import numpy as np
import panel as pn
import param

from workbench import plots
from workbench.state import AnnotationState, MapState, Session
from workbench.views.common import View, html_escape, mosaic_args, status_html

__all__ = ["AnnotationPanel"]


class AnnotationPanel(View):
    """Label keyframes, accept / reject them, place signs by clicking, write notes.

    Every action writes one item to the store at once; :attr:`refresh_ms`
    re-reads the store so another browser's work shows up.
    """

    state = param.ClassSelector(class_=AnnotationState)
    keyframe = param.Integer(default=0, bounds=(0, None))
    refresh_ms = param.Integer(default=4000, doc="Period of re-reading the store (0: never).")

    def __init__(self, **params):
        super().__init__(**params)
        st = self.state
        self.keyframe_input = pn.widgets.IntInput(label="keyframe", start=0, value=0, width=110,
                                                  css_classes=["kf-ann-keyframe"])
        self.keyframe_input.param.watch(lambda e: setattr(self, "keyframe", int(e.new)), "value")
        self.label_input = pn.widgets.TextInput(label="region label", placeholder="e.g. room 1",
                                                width=200, css_classes=["kf-label-input"])
        self.label_button = pn.widgets.Button(label="set label", width=100, color="primary",
                                              css_classes=["kf-label-set"])
        self.accept_button = pn.widgets.Button(label="accept", width=90, color="success",
                                               css_classes=["kf-accept"])
        self.reject_button = pn.widgets.Button(label="reject", width=90, color="danger",
                                               css_classes=["kf-reject"])
        self.sign_name = pn.widgets.TextInput(label="sign name (then click an image)",
                                              placeholder="e.g. fire exit", width=240,
                                              css_classes=["kf-sign-name"])
        self.note_input = pn.widgets.TextAreaInput(label="note", placeholder="free text",
                                                   width=320, height=70,
                                                   css_classes=["kf-note-input"])
        self.note_button = pn.widgets.Button(label="add note", width=100,
                                             css_classes=["kf-note-add"])
        self.remove_input = pn.widgets.TextInput(label="remove sign / note (id)", width=240,
                                                 css_classes=["kf-remove-id"])
        self.remove_button = pn.widgets.Button(label="remove", width=90,
                                               css_classes=["kf-remove"])
        self.author_input = pn.widgets.TextInput(label="your name (recorded with each item)",
                                                 width=240, css_classes=["kf-ann-author"])
        self.author_input.param.watch(lambda e: setattr(st, "author", (e.new or "").strip()),
                                      "value")
        self.refresh_button = pn.widgets.Button(label="reload from store", width=140,
                                                css_classes=["kf-ann-refresh"])
        self.export_csv = pn.widgets.FileDownload(callback=self._export_csv,
                                                  filename="annotations.csv",
                                                  label="export CSV", width=130,
                                                  css_classes=["kf-export-csv"])
        self.export_json = pn.widgets.FileDownload(callback=self._export_json,
                                                   filename="annotations.json",
                                                   label="export JSON", width=130,
                                                   css_classes=["kf-export-json"])
        self.status = pn.pane.HTML("", css_classes=["kf-ann-status"], sizing_mode="stretch_width")
        self.table = pn.pane.HTML("", css_classes=["kf-ann-table"], sizing_mode="stretch_width")
        self.label_button.on_click(lambda e: self._act(st.set_label, self.keyframe,
                                                       self.label_input.value))
        self.accept_button.on_click(lambda e: self._act(st.set_decision, self.keyframe, True))
        self.reject_button.on_click(lambda e: self._act(st.set_decision, self.keyframe, False))
        self.note_button.on_click(self._add_note)
        self.remove_button.on_click(self._remove)
        self.refresh_button.on_click(lambda e: self._act(st.refresh))
        # plain panes whose element is replaced (a Tap stream follows its source element)
        self.kf_tap = hv.streams.Tap(x=None, y=None)
        self.kf_tap.add_subscriber(self._on_kf_tap)
        self.kf_pane = pn.pane.HoloViews(self._keyframe_element(), linked_axes=False,
                                         css_classes=["kf-plot-ann-keyframe"])
        self.param.watch(self._redraw_keyframe, ["keyframe"])
        st.param.watch(self._redraw_keyframe, ["version"])
        self.mosaic_tap = hv.streams.Tap(x=None, y=None)
        self.mosaic_tap.add_subscriber(self._on_mosaic_tap)
        self.mosaic_pane = pn.pane.HoloViews(self._plot_mosaic(), linked_axes=False,
                                             css_classes=["kf-plot-ann-mosaic"])
        st.param.watch(self._on_change, ["version", "message"])
        st.maps.param.watch(self._on_map, ["version"])
        self._periodic = None
        try:
            self._last_records = self._records_now()   # what the page is drawn from
        except Exception:
            self._last_records = None
        self._on_change()
        self._on_map()

    @classmethod
    def from_session(cls, session: Session, **kw) -> "AnnotationPanel":
        """Annotations of ``session``'s open map."""
        return cls(state=AnnotationState(MapState(session)), **kw)

    # -- actions --------------------------------------------------------------
    def _act(self, fn, *args, **kwargs):
        fn(*args, **kwargs)
        self._on_change()

    def _add_note(self, event):
        text = self.note_input.value_input if self.note_input.value_input else self.note_input.value
        self._act(self.state.add_note, text or "", keyframe=self.keyframe)
        if self.state.ok:
            self.note_input.value = ""

    def _remove(self, event):
        item = (self.remove_input.value or "").strip()
        if item.startswith("note"):
            self._act(self.state.remove_note, item)
        else:
            self._act(self.state.remove_sign, item)

    def _sign_name(self):
        name = (self.sign_name.value_input or self.sign_name.value or "").strip()
        if not name:
            self.state.param.update(message="type a sign name first, then click", ok=False)
            self._on_change()
            return None
        return name

    def _on_kf_tap(self, x=None, y=None, **kw):
        if x is None or y is None:
            return
        name = self._sign_name()
        if name:
            self._act(self.state.add_sign, name, keyframe=self.keyframe, u=float(x), v=float(y))

    def _on_mosaic_tap(self, x=None, y=None, **kw):
        if x is None or y is None:
            return
        name = self._sign_name()
        if name:
            self._act(self.state.add_sign, name, x=float(x), y=float(y))

    def _export(self, kind):
        ann = self.state.store
        if ann is None:
            return io.StringIO("")
        records = ann.to_records()
        if kind == "json":
            return io.StringIO(json.dumps(records, indent=2, default=str))
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "annotations.csv"
            ann.export_csv(p)
            return io.StringIO(p.read_text())

    def _export_csv(self):
        return self._export("csv")

    def _export_json(self):
        return self._export("json")

    # -- display ----------------------------------------------------------------
    def _on_map(self, *events):
        kmap = self.state.maps.kmap
        self.keyframe_input.end = max(0, (len(kmap) - 1) if kmap is not None else 0)
        self.mosaic_pane.object = self._plot_mosaic()

    def _records_html(self) -> str:
        """The table of every annotation; every cell escaped (map data is shown as text)."""
        st = self.state
        rows = []
        for k, region in sorted(st.labels.items()):
            rows.append(("label", f"keyframe {k}", region, ""))
        for k, acc in sorted(st.decisions.items()):
            rows.append(("decision", f"keyframe {k}", "accepted" if acc else "rejected", ""))
        for s in st.signs:
            where = (f"keyframe {s.get('keyframe')} at ({s.get('u'):.0f}, {s.get('v'):.0f}) px"
                     if s.get("u") is not None else
                     f"map ({s.get('x'):.2f}, {s.get('y'):.2f}) m" if s.get("x") is not None
                     else "")
            rows.append(("sign", where, s.get("name", ""), s.get("id", "")))
        for n in st.notes:
            where = "" if n.get("keyframe") is None else f"keyframe {n.get('keyframe')}"
            rows.append(("note", where, n.get("text", ""), n.get("id", "")))
        skipped = self._skipped_html()
        if not rows:
            return skipped + "<i>no annotations yet</i>"
        e = html_escape
        body = "".join(f"<tr class='kf-ann-row kf-ann-{e(k)}'><td>{e(k)}</td><td>{e(w)}</td>"
                       f"<td>{e(v)}</td><td style='color:#888;font-size:11px'>{e(i)}</td></tr>"
                       for k, w, v, i in rows)
        return (skipped + "<table style='font-size:13px;border-collapse:collapse' "
                "cellpadding='3'><tr style='text-align:left'><th>kind</th><th>where</th>"
                f"<th>value</th><th>id</th></tr>{body}</table>")

    #: malformed items listed by name under the count (the rest are counted only)
    SKIPPED_SHOWN = 5

    def _skipped_html(self) -> str:
        """``N malformed annotation items skipped`` and the first few, escaped ("" if none)."""
        skipped = self.state.skipped
        if not skipped:
            return ""
        n = len(skipped)
        items = "".join(f"<li><code>{html_escape(path)}</code>: {html_escape(problem)}</li>"
                        for path, problem in skipped[:self.SKIPPED_SHOWN])
        more = f"<li>and {n - self.SKIPPED_SHOWN} more</li>" if n > self.SKIPPED_SHOWN else ""
        return ("<div class='kf-ann-skipped' style='padding:6px 10px;margin-bottom:6px;"
                "border-radius:4px;background:#fff3e0;color:#e65100;font-size:12px'>"
                f"<b>{n} malformed annotation item{'' if n == 1 else 's'} skipped</b>"
                f"<ul style='margin:2px 0 0 0'>{items}{more}</ul></div>")

    def _on_change(self, *events):
        st = self.state
        self.status.object = status_html(st.message, st.ok)
        self.table.object = self._records_html()
        k = self.keyframe
        if k in st.labels and not self.label_input.value:
            self.label_input.value = st.labels[k]

    def _redraw_keyframe(self, *events):
        self.kf_pane.object = self._keyframe_element()

    def _keyframe_element(self):
        el = self._plot_keyframe(self.keyframe)
        self.kf_tap.source = el
        return el

    def _plot_keyframe(self, keyframe):
        kmap = self.state.maps.kmap
        if kmap is None or not 0 <= keyframe < len(kmap):
            base = plots.frame_image(np.zeros((240, 320)), title="no keyframe", width=420)
            return base * hv.Points([], kdims=["u", "v"]) * hv.Labels([], kdims=["u", "v"],
                                                                       vdims=["name"])
        st = self.state
        label = st.labels.get(keyframe)
        dec = st.decisions.get(keyframe)
        title = (f"keyframe {keyframe}" + (f" - {label}" if label else "")
                 + ("" if dec is None else (" - accepted" if dec else " - REJECTED"))
                 + " (click to place the sign)")
        base = plots.frame_image(kmap.images[keyframe], title=title, width=420)
        mine = [s for s in st.signs if s.get("keyframe") == keyframe and s.get("u") is not None]
        uv = np.array([[s["u"], s["v"]] for s in mine], float).reshape(-1, 2)
        names = [s.get("name", "") for s in mine]
        pts = hv.Points(uv, kdims=["u", "v"]).opts(color="#ff00ff", size=10, marker="star",
                                                    line_color="black")
        labs = hv.Labels((uv[:, 0], uv[:, 1], names), kdims=["u", "v"], vdims=["name"]).opts(
            text_color="#ff00ff", text_font_size="9pt", yoffset=-8)
        return base * pts * labs

    def _plot_mosaic(self):
        kmap = self.state.maps.kmap
        if kmap is None:
            return plots.empty_plot("no map open", width=420, height=300)
        el = plots.map_plot(kmap.poses, segments=kmap.segments, width=420, labels=True,
                            title="mosaic (click to place the sign in metres)",
                            **mosaic_args(self.state.maps))
        signs = [s for s in self.state.signs if s.get("x") is not None]
        if signs:
            xy = np.array([[s["x"], s["y"]] for s in signs], float)
            el = el * hv.Points(xy, kdims=["x", "y"], label="signs").opts(
                color="#ff00ff", size=12, marker="star", line_color="black") * hv.Labels(
                (xy[:, 0], xy[:, 1], [s.get("name", "") for s in signs]), kdims=["x", "y"],
                vdims=["name"]).opts(text_color="#ff00ff", text_font_size="9pt", yoffset=0.25)
        self.mosaic_tap.source = el
        return el

    def _records_now(self):
        ann = self.state.store
        return None if ann is None else ann.to_records()

    def _poll(self):
        """Re-read the store; redraw only when another session changed something."""
        st = self.state
        try:
            records = self._records_now()
        except Exception:
            return
        if records != self._last_records:
            self._last_records = records
            st.refresh()
            self._on_change()
            self.mosaic_pane.object = self._plot_mosaic()

    def _start_polling(self):
        if self.refresh_ms and self._periodic is None and pn.state.curdoc is not None \
                and pn.state.curdoc.session_context is not None:
            self._periodic = pn.state.add_periodic_callback(self._poll, period=self.refresh_ms)

    def __panel__(self):
        self._start_polling()
        controls = pn.Column(
            self.author_input,
            pn.Row(self.keyframe_input, self.label_input, self.label_button),
            pn.Row(self.accept_button, self.reject_button),
            self.sign_name,
            pn.Row(self.note_input, self.note_button),
            pn.Row(self.remove_input, self.remove_button),
            pn.Row(self.refresh_button, self.export_csv, self.export_json),
            self.status, width=480)
        return pn.Column(
            pn.Row(controls, pn.Column(pn.pane.Markdown("### Annotations in the store"),
                                       self.table, sizing_mode="stretch_width")),
            pn.Row(self.kf_pane, self.mosaic_pane),
            css_classes=["kf-annotations"])
