"""The sessions of a merged map: a legend naming each session's source, accept / reject a placement.

Shown in the map view when the open map has more than one session; hidden otherwise.
"""

from __future__ import annotations

import panel as pn
import param

from workbench.state import SessionsState
from workbench.state.sessions import REJECTED_COLOR
from workbench.views.common import View, html_escape, status_html

__all__ = ["SessionsPanel"]


class SessionsPanel(View):
    """Legend of the sessions (colour, source, placement, links, verdict); accept / reject one."""

    state = param.ClassSelector(class_=SessionsState)

    def __init__(self, **params):
        super().__init__(**params)
        st = self.state
        self.session_input = pn.widgets.IntInput(label="session", start=0, value=st.session,
                                                 width=100, css_classes=["kf-session-number"])
        self.session_input.param.watch(lambda e: setattr(st, "session", int(e.new)), "value")
        self.note_input = pn.widgets.TextInput(label="note (optional)", width=260,
                                               placeholder="why", css_classes=["kf-session-note"])
        self.note_input.param.watch(lambda e: setattr(st, "note", e.new or ""), "value")
        self.accept_button = pn.widgets.Button(label="accept placement", width=140,
                                               color="success",
                                               css_classes=["kf-session-accept"])
        self.reject_button = pn.widgets.Button(label="reject placement", width=140,
                                               color="danger", css_classes=["kf-session-reject"])
        self.clear_button = pn.widgets.Button(label="clear", width=80,
                                              css_classes=["kf-session-clear"])
        self.accept_button.on_click(lambda e: self._act("accept"))
        self.reject_button.on_click(lambda e: self._act("reject"))
        self.clear_button.on_click(lambda e: self._act("clear"))
        self.legend = pn.pane.HTML("", css_classes=["kf-session-legend"],
                                   sizing_mode="stretch_width")
        self.status = pn.pane.HTML("", css_classes=["kf-session-status"],
                                   sizing_mode="stretch_width")
        self._layout = pn.Column(
            pn.pane.Markdown("#### Sessions of the merged map"), self.legend,
            pn.Row(self.session_input, self.note_input, self.accept_button, self.reject_button,
                   self.clear_button, align="end"),
            self.status, css_classes=["kf-sessions-panel"], sizing_mode="stretch_width")
        st.param.watch(lambda *e: self._refresh(), ["version", "message", "ok"])
        st.param.watch(lambda e: setattr(self.session_input, "value", int(e.new)), ["session"])
        self._refresh()

    def _act(self, what: str):
        st = self.state
        st.note = self.note_input.value_input or self.note_input.value or ""
        st.param.trigger(what)
        self._refresh()

    def _legend_html(self) -> str:
        rows = []
        for r in self.state.rows:
            color = REJECTED_COLOR if r.rejected else r.color
            swatch = (f"<span style='display:inline-block;width:12px;height:12px;"
                      f"border-radius:6px;border:2px solid {color};background:"
                      f"{'transparent' if r.rejected else r.color}'></span>")
            verdict = html_escape(r.verdict)
            if r.rejected:
                verdict = f"<b style='color:{REJECTED_COLOR}'>{verdict}</b>"
            by = "" if not r.author else f" by {html_escape(r.author)}"
            note = "" if not r.note else f": {html_escape(r.note)}"
            links = (f"{len(r.cross_links)} cross-map links"
                     + (f", {len(r.switched_off)} switched off" if r.switched_off else "")
                     if r.status == "placed" else "-")
            rows.append(
                f"<tr class='kf-session-row kf-session-{r.session}' title='{html_escape(r.reason)}'>"
                f"<td>{swatch}</td><td>session {r.session}</td>"
                f"<td class='kf-session-source'>{html_escape(r.source)}</td>"
                f"<td>{html_escape(r.status)}</td><td>{len(r.keyframes)} keyframes</td>"
                f"<td>{links}</td><td class='kf-session-verdict'>{verdict}{by}{note}</td></tr>")
        head = ("<tr style='color:#555'><th></th><th>session</th><th>source</th>"
                "<th>placement</th><th>keyframes</th><th>links that placed it</th>"
                "<th>annotator</th></tr>")
        return ("<table style='font-size:12px;border-spacing:8px 2px'>" + head + "".join(rows)
                + "</table><div style='color:#555;font-size:11px'>dotted lines: the cross-map "
                  "links that placed a session; a rejected session is drawn hollow in red, its "
                  "links dashed red</div>")

    def _refresh(self):
        st = self.state
        self._layout.visible = st.merged
        self.legend.object = self._legend_html() if st.merged else ""
        self.status.object = status_html(st.message, st.ok,
                                         css="kf-session-ok" if st.ok else "kf-session-error")

    def __panel__(self):
        return self._layout
