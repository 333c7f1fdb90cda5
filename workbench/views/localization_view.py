"""Localization of a run on the open map: frames by status, and the evidence of a chosen frame.

The run (every frame localized independently, or, with "track", followed as
pose hypotheses over the frames in order: :func:`kfcore.track_frames`) is drawn by
status (:mod:`workbench.status_plots`), with an HTML legend that counts the
frames; a frame chosen by a click on the plot or with the slider shows, side
by side, the frame itself, its best keyframe and the runner-up keyframe (the
best one placing it elsewhere), each with its ``S``, and the status line (the
ratio, the pose or guess, the error against the truth).
"""

from __future__ import annotations

import threading

import holoviews as hv
import numpy as np
import panel as pn
import param

from workbench import plots, status_plots
from workbench.state import LocalizationState, MapState
from workbench.state.localization_table import STATUS_ORDER, complete_table, nearest_frame
from workbench.views.common import Poller, View, html_escape, mosaic_args, status_html

__all__ = ["LocalizationView", "status_legend_html", "pair_caption_html"]

#: width of each image of the side-by-side pair (px)
PAIR_W = 260


def status_legend_html(table) -> str:
    """The status legend as HTML: a swatch, the status, its count and where it is drawn."""
    labels = status_plots.status_legend_labels(table)
    marks = {"localized": "&#9679;", "ambiguous": "&#9671;", "not_localized": "&#10005;"}
    items = []
    for s in STATUS_ORDER:
        color = status_plots.LOCALIZATION_STATUS_COLORS[s]
        items.append(f'<span class="kf-legend-{s.replace("_", "-")}" style="margin-right:16px">'
                     f'<span style="color:{color};font-size:16px;font-weight:bold">{marks[s]}'
                     f'</span> {html_escape(labels[s])}</span>')
    return '<div class="kf-status-legend-items" style="font-size:13px">' + "".join(items) + \
        "</div>"


def pair_caption_html(role: str, keyframe, similarity: float, *, ratio=None, css: str) -> str:
    """The caption over one image of the pair: which keyframe, its S (and the ratio)."""
    if keyframe is None:
        text = ("no keyframe matched" if role == "best" else
                "none (no other place matched)")
        return f'<div class="{css}" style="font-size:13px;color:#555"><b>{role}</b>: {text}</div>'
    extra = "" if ratio is None else f", ratio {ratio:.2f} of the best"
    return (f'<div class="{css}" style="font-size:13px"><b>{role}</b>: keyframe {int(keyframe)},'
            f' S = {similarity:.1f}{extra}</div>')


class LocalizationView(View):
    """Localize the frames; show them by status; the best and runner-up of a chosen frame."""

    localization = param.ClassSelector(class_=LocalizationState)
    maps = param.ClassSelector(class_=MapState)
    colour_by = param.Selector(default="status", objects=["status", "error"])
    tick = param.Integer(default=0, doc="Bumped (on the event loop) when the chosen frame "
                                        "changes: the figures update in place.")

    def __init__(self, **params):
        super().__init__(**params)
        loc = self.localization
        self.localize_button = pn.widgets.Button(label="localize every frame", width=180,
                                                 color="primary", css_classes=["kf-localize"])
        self.cancel_button = pn.widgets.Button(label="cancel", width=80, color="danger",
                                               disabled=True, css_classes=["kf-localize-cancel"])
        self.progress = pn.indicators.Progress(value=0, max=100, width=200,
                                               css_classes=["kf-localize-progress"])
        self.track_toggle = pn.widgets.Checkbox(
            label="track (frames in order)", value=loc.track, width=190,
            css_classes=["kf-track"])
        self.track_toggle.param.watch(lambda e: setattr(loc, "track", bool(e.new)), "value")
        self.colour_select = pn.widgets.RadioButtonGroup(
            options=["status", "error"], value=self.colour_by, width=160,
            css_classes=["kf-colour-by"], description="colour the frames by status, or by "
                                                      "position error (with ground truth)")
        self.colour_select.param.watch(lambda e: setattr(self, "colour_by", e.new), "value")
        self.loc_status = pn.pane.HTML("", css_classes=["kf-localize-status"],
                                       sizing_mode="stretch_width")
        self.legend = pn.pane.HTML("", css_classes=["kf-status-legend"],
                                   sizing_mode="stretch_width")
        self.frame_slider = pn.widgets.EditableIntSlider(label="frame of the run", start=0,
                                                         end=1, value=0, width=420,
                                                         disabled=True,
                                                         css_classes=["kf-loc-frame"])
        self.frame_slider.param.watch(self._on_slider, "value")
        self.status_line = pn.pane.HTML("", css_classes=["kf-loc-status-line"],
                                        sizing_mode="stretch_width")
        # captions of one height, so the three images stay on one line whatever the text
        self.captions = {role: pn.pane.HTML("", width=PAIR_W, height=40,
                                            css_classes=[f"kf-pair-{role}"])
                         for role in ("frame", "best", "runner-up")}
        self._pair = {"frame": (None, "the chosen frame"), "best": (None, "its best keyframe"),
                      "runner-up": (None, "the runner-up keyframe")}
        self.images = {role: pn.pane.HoloViews(
            hv.DynamicMap(pn.bind(self._pair_image, role, self.param.tick)), linked_axes=False,
            css_classes=[f"kf-plot-pair-{role}"]) for role in ("frame", "best", "runner-up")}
        self.tap = hv.streams.Tap(x=None, y=None)
        self.tap.add_subscriber(self._on_tap)
        self.plot_pane = pn.pane.HoloViews(self._plot(), linked_axes=False,
                                           css_classes=["kf-plot-trajectory"])
        self.localize_button.on_click(self._localize)
        self.cancel_button.on_click(lambda e: loc.cancel(wait=False))
        self._poller = Poller(self._refresh_progress, lambda: loc.running)
        self._drawn = False         # the trajectory the figures show (False: none drawn yet)
        doc = pn.state.curdoc
        self._doc = doc if doc is not None and doc.session_context is not None else None
        loc.param.watch(lambda e: self._later(self._redraw), ["trajectory"])
        loc.param.watch(lambda e: self._later(self._show_chosen), ["chosen"])
        self.param.watch(lambda e: self._redraw_plot(), ["colour_by"])
        self._redraw()

    def _later(self, fn):
        """Follow a state change: at once, except on a served page when the change comes from
        the run's worker thread; the poller's next tick (on the event loop, as every page
        update) draws the finished run then (:meth:`_refresh_progress`)."""
        if self._doc is not None and threading.current_thread() is not threading.main_thread():
            return
        fn()

    # -- the run -------------------------------------------------------------------
    def _localize(self, event):
        self.localization.run()
        self._refresh_progress()
        self._poller.start()

    def _refresh_progress(self):
        """The progress, the buttons and the message; a finished run is drawn first, so the
        message saying it is done never shows before its figures."""
        loc = self.localization
        if not loc.running and loc.trajectory is not self._drawn:
            self._redraw()
            return
        self.progress.value = int(round(100 * loc.progress))
        self.progress.active = bool(loc.running)
        self.cancel_button.disabled = not loc.running
        self.localize_button.disabled = loc.running
        self.track_toggle.disabled = loc.running
        self.loc_status.object = status_html(loc.message, True)

    def _table(self):
        t = self.localization.trajectory
        return None if t is None else complete_table(t)

    def _redraw(self):
        """A new run (or none): the legend, the slider's range, the plot and the pair."""
        if self._drawn is self.localization.trajectory and self._drawn is not False:
            return
        self._drawn = self.localization.trajectory
        t = self._table()
        self.legend.object = "" if t is None else status_legend_html(t)
        if t is None or not len(t):
            self.frame_slider.disabled = True
        else:
            idx = t["index"].to_numpy(int)
            self.frame_slider.param.update(start=int(idx.min()), end=max(int(idx.max()),
                                                                         int(idx.min()) + 1),
                                           disabled=False)
        self._show_chosen()
        self._redraw_plot()
        self._refresh_progress()

    def _redraw_plot(self):
        """A new figure (a new run, another colouring); the chosen frame then moves in it."""
        self.plot_pane.object = self._plot()

    def _plot(self):
        t, kmap = self._table(), self.maps.kmap
        if t is None or kmap is None:
            return plots.empty_plot("press 'localize every frame' to localize the frames on "
                                    "this map", width=640, height=200)
        mosaic = mosaic_args(self.maps)
        if self.colour_by == "error":
            el = plots.trajectory_plot(t, keyframe_poses=kmap.poses, width=640, **mosaic)
        else:
            base = status_plots.status_base_layers(t, keyframe_poses=kmap.poses, **mosaic)
            el = hv.DynamicMap(pn.bind(self._status_plot, t, kmap.poses, mosaic, base,
                                       self.param.tick))
        self.tap.source = el
        return el

    def _status_plot(self, table, poses, mosaic, base, tick):
        try:
            chosen = self.localization.evidence
        except ValueError:
            chosen = None
        return status_plots.status_trajectory_plot(table, keyframe_poses=poses, chosen=chosen,
                                                   width=640, base_layers=base, **mosaic)

    # -- the chosen frame -----------------------------------------------------------
    def _on_slider(self, event):
        loc = self.localization
        if loc.trajectory is not None and event.new != loc.chosen:
            loc.choose(int(event.new))

    def _on_tap(self, x=None, y=None, **kw):
        if x is None or y is None:
            return
        f = nearest_frame(self.localization.trajectory, float(x), float(y), max_m=1.0)
        if f is not None:
            self.localization.choose(f)

    def _pair_image(self, role, tick):
        """One image of the pair (the same shape always, so it updates in place)."""
        img, title = self._pair[role]
        if img is None:
            cam = self.localization.session.camera
            img = np.full((cam.height, cam.width), 235, np.uint8)
        return plots.frame_image(img, title=title, width=PAIR_W)

    def _keyframe(self, k):
        kmap = self.maps.kmap
        if k is None or kmap is None or not 0 <= k < len(kmap):
            return None
        return kmap.images[k]

    def _show_chosen(self):
        """The status line and the pair of the chosen frame (and the plot's circle)."""
        loc = self.localization
        try:
            ev = loc.evidence
        except ValueError as exc:
            ev = None
            self.status_line.object = status_html(str(exc), False)
        if ev is None:
            if loc.trajectory is None:
                self.status_line.object = ""
            for role in self.captions:
                self.captions[role].object = ""
            self._pair = {"frame": (None, "the chosen frame"), "best": (None, "its best keyframe"),
                          "runner-up": (None, "the runner-up keyframe")}
            self.tick += 1
            return
        if self.frame_slider.value != ev.frame_index:
            self.frame_slider.value = ev.frame_index
        color = status_plots.LOCALIZATION_STATUS_COLORS.get(ev.status, "#444")
        self.status_line.object = (f'<div style="font-size:14px;border-left:6px solid {color};'
                                   f'padding:4px 8px"><b class="kf-loc-status" style="color:'
                                   f'{color}">{html_escape(ev.label)}</b> &nbsp; '
                                   f'{html_escape(ev.status_line())}</div>')
        self.captions["frame"].object = (f'<div class="kf-pair-frame-text" style="font-size:13px">'
                                         f'<b>frame {ev.frame_index}</b> '
                                         f'({html_escape(ev.label)})</div>')
        self.captions["best"].object = pair_caption_html("best", ev.keyframe, ev.similarity,
                                                         css="kf-pair-best-text")
        self.captions["runner-up"].object = pair_caption_html(
            "runner-up", ev.runner_up, ev.runner_up_similarity,
            ratio=ev.ratio if ev.runner_up is not None else None, css="kf-pair-runner-up-text")
        try:
            frame = loc.run_frames.read(ev.frame_index)
        except Exception:
            frame = None
        self._pair = {
            "frame": (frame, f"frame {ev.frame_index} ({ev.label})"),
            "best": (self._keyframe(ev.keyframe), "best: none" if ev.keyframe is None else
                     f"best: keyframe {ev.keyframe}, S = {ev.similarity:.1f}"),
            "runner-up": (self._keyframe(ev.runner_up), "runner-up: none" if ev.runner_up is None
                          else f"runner-up: keyframe {ev.runner_up}, S = "
                               f"{ev.runner_up_similarity:.1f}")}
        self.tick += 1

    def __panel__(self):
        pair = pn.Row(*[pn.Column(self.captions[r], self.images[r]) for r in
                        ("frame", "best", "runner-up")], css_classes=["kf-loc-pair"])
        return pn.Column(
            pn.pane.Markdown("### Localization on this map"),
            pn.Row(self.localize_button, self.track_toggle, self.cancel_button, self.progress,
                   self.colour_select),
            self.loc_status, self.legend, self.plot_pane, self.frame_slider, self.status_line,
            pair, css_classes=["kf-localization-view"])
