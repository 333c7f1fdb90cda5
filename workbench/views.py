"""Panel views of the workbench: thin ``pn.viewable.Viewer`` classes over the state.

Each view takes its state object(s) from :mod:`workbench.session`, builds its
widgets and HoloViews plots (:mod:`workbench.plots`) and shows them; all the
work happens in the state. The same objects are shown by ``apps/workbench.py``
and in a notebook cell::

    import panel as pn
    pn.extension()
    from workbench.views import PairInspector
    PairInspector.from_session(session)

Widgets carry stable CSS classes (``kf-...``) so the browser tests can find
them. Long work (run to the end, build a map, localize a run) runs in a thread
of the state; the view polls its progress with a periodic callback, so every
page update happens on the server's event loop and the page stays responsive.
"""

from __future__ import annotations

import html
import io
import json
import math

import holoviews as hv
import numpy as np
import pandas as pd
import panel as pn
import param

from workbench import plots
from workbench.session import (AnnotationState, LocalizationState, MapState, PairState, Session,
                               StepperState)

__all__ = ["PairInspector", "KeyframeStepper", "MapView", "SimilarityCurves", "AnnotationPanel",
           "MapsPanel", "Workbench"]

PLOT_W = 300


def _html_escape(text) -> str:
    return html.escape(str(text))


def _short(path, parts: int = 2) -> str:
    """The last ``parts`` components of a path (the header stays on one line)."""
    from pathlib import Path

    p = Path(str(path))
    if len(p.parts) <= parts + 1:
        return str(p)
    return ".../" + "/".join(p.parts[-parts:])


def _status_html(text: str, ok: bool = True, *, css: str = "") -> str:
    if not text:
        return ""
    color = "#1b5e20" if ok else "#b71c1c"
    bg = "#e8f5e9" if ok else "#ffebee"
    return (f'<div class="{css}" style="padding:6px 10px;border-radius:4px;background:{bg};'
            f'color:{color};font-size:13px">{_html_escape(text)}</div>')


def _later(doc, fn, delay_ms: int | None = None):
    """Run ``fn`` on ``doc``'s event loop (thread-safe), as Panel's own callbacks run.

    Panel's current document is set during the call, so the models it makes or
    changes resolve their resources against this server (never a CDN).
    """
    from panel.io.state import set_curdoc

    def run():
        with set_curdoc(doc):
            fn()

    if delay_ms is None:
        doc.add_next_tick_callback(run)
    else:
        doc.add_timeout_callback(run, delay_ms)


class _Poller:
    """Calls ``tick`` periodically on the server's event loop while work runs."""

    def __init__(self, tick, is_running, period_ms: int = 250):
        self._tick = tick
        self._is_running = is_running
        self._period = period_ms
        self._cb = None

    def start(self):
        if self._cb is not None:
            return
        if pn.state.curdoc is None:
            return  # headless (tests, scripts): the caller waits and refreshes
        try:
            self._cb = pn.state.add_periodic_callback(self._step, period=self._period)
        except RuntimeError:
            self._cb = None  # no event loop to poll from: the next action refreshes

    def _step(self):
        self._tick()
        if not self._is_running():
            cb, self._cb = self._cb, None
            if cb is not None:
                cb.stop()


class _View(pn.viewable.Viewer):
    """A view: short text representation (the state's arrays stay out of notebook text)."""

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name}>"


# ---------------------------------------------------------------------------
# Pair inspector
# ---------------------------------------------------------------------------
class PairInspector(_View):
    """Frames A and B, every stage of their match, and S with its parts.

    Changing frame A / B or a matching parameter re-runs :func:`kfcore.match`
    (in :class:`PairState`) and every panel follows.
    """

    state = param.ClassSelector(class_=PairState)
    shown = param.Parameter(default=None, doc="The MatchResult the plots show (follows "
                                              "state.result `plot_delay_ms` later).")
    plot_delay_ms = param.Integer(default=60, bounds=(0, None),
                                  doc="Delay of the figures after S is shown (served page).")

    #: matching parameters offered in the page: name -> (label, widget kind, options)
    PARAMS = {
        "feature_type": ("features", "select", ["orb", "sift"]),
        "n_features": ("max. keypoints", "int", (50, 5000, 50)),
        "ratio": ("ratio test", "float", (0.5, 0.99, 0.01)),
        "ceiling_tolerance_px": ("ceiling tolerance (px)", "float", (0.5, 20.0, 0.5)),
        "block_shape": ("subblock size (px)", "select", [8, 12, 16, 20, 24, 32]),
        "search_radius": ("SAD radius (px, 0 = exhaustive)", "int", (0, 64, 1)),
        "sad_method": ("SAD search", "select", ["fast", "full"]),
        "texture_threshold": ("flat block threshold", "float", (0.0, 50.0, 0.5)),
        "mismatch_dh_deg": ("dH_T (deg)", "float", (0.0, 10.0, 0.1)),
        "mismatch_dx_px": ("dx_T (px)", "float", (0.0, 20.0, 0.5)),
        "mismatch_dy_px": ("dy_T (px)", "float", (0.0, 20.0, 0.5)),
    }

    def __init__(self, **params):
        super().__init__(**params)
        st = self.state
        ses = st.session
        n = ses.n_frames
        self.frame_a = pn.widgets.EditableIntSlider(label="frame A", start=0, end=max(n - 1, 1),
                                                    value=ses.frame_a, width=250,
                                                    css_classes=["kf-frame-a"])
        self.frame_b = pn.widgets.EditableIntSlider(label="frame B", start=0, end=max(n - 1, 1),
                                                    value=ses.frame_b, width=250,
                                                    css_classes=["kf-frame-b"])
        self.keyframe_pick = pn.widgets.Select(label="A = a keyframe of the map", options={},
                                               width=250, css_classes=["kf-pick-keyframe"])
        self.keyframe_pick.param.watch(self._pick_keyframe, "value")
        self.frame_a.param.watch(lambda e: setattr(ses, "frame_a", int(e.new)), "value")
        self.frame_b.param.watch(lambda e: setattr(ses, "frame_b", int(e.new)), "value")
        ses.param.watch(self._sync_frames, ["frame_a", "frame_b"])
        self.param_widgets = {}
        for name, (label, kind, opts) in self.PARAMS.items():
            w = self._param_widget(name, label, kind, opts)
            if w is not None:
                self.param_widgets[name] = w
        ses.param.watch(self._sync_params, ["match_params"])
        self.summary = pn.pane.HTML(self._summary_html(), css_classes=["kf-similarity"],
                                    sizing_mode="stretch_width", min_height=70)
        self.details = pn.pane.HTML(self._details_html(), css_classes=["kf-stage-details"],
                                    width=PLOT_W, min_height=200)
        self.message = pn.pane.HTML("", css_classes=["kf-pair-message"], sizing_mode="stretch_width")
        st.param.watch(self._on_result, ["result", "message"])
        ses.param.watch(self._on_session_message, ["message"])
        self.shown = st.result
        # one stream per figure: a figure is redrawn only when what it shows changed
        Shown = hv.streams.Stream.define("Shown", result=None)
        plotters = {"ceiling_a": lambda r: self._plot_points(r, 0),
                    "ceiling_b": lambda r: self._plot_points(r, 1),
                    "features": self._plot_features, "overlay": self._plot_overlay,
                    "mask": self._plot_mask, "blocks": self._plot_blocks,
                    "rebuilt": self._plot_rebuilt, "overlap_b": self._plot_overlap_b}
        self._streams = {k: Shown(result=st.result) for k in plotters}
        self._keys = {k: self._plot_key(k, st.result) for k in plotters}
        self._dmaps = {k: hv.DynamicMap(lambda result, f=f: f(result), streams=[self._streams[k]])
                       for k, f in plotters.items()}
        self.param.watch(self._redraw, ["shown"])

    @staticmethod
    def _plot_key(name, r):
        """What figure ``name`` depends on (unchanged key: no redraw)."""
        if r is None:
            return None
        if name == "features":
            return (id(r.features_a),)
        if name in ("ceiling_a", "ceiling_b"):
            kept = None if r.ceiling is None else r.ceiling.kept.tobytes()
            return (id(r.features_a), id(r.features_b), r.matches.tobytes(), kept)
        return (id(r),)

    def _redraw(self, event):
        r = event.new
        for k, stream in self._streams.items():
            key = self._plot_key(k, r)
            if key is None or key != self._keys[k]:
                self._keys[k] = key
                stream.event(result=r)

    @classmethod
    def from_session(cls, session: Session) -> "PairInspector":
        return cls(state=PairState(session))

    def set_keyframes(self, frame_indices):
        """Offer these source frames (a map's keyframes) as frame A."""
        opts = {"-": None}
        opts.update({f"keyframe {k} (frame {int(f)})": int(f)
                     for k, f in enumerate(frame_indices)})
        self.keyframe_pick.options = opts
        self.keyframe_pick.value = None

    def _pick_keyframe(self, event):
        if event.new is None:
            return
        ses = self.state.session
        f = int(event.new)
        if 0 <= f < ses.n_frames:
            ses.frame_a = f

    # -- widgets --------------------------------------------------------------
    def _param_widget(self, name, label, kind, opts):
        mp = self.state.session.match_params
        if not hasattr(mp, name):
            return None
        value = getattr(mp, name)
        css = [f"kf-param-{name.replace('_', '-')}"]
        if name == "block_shape":
            value = int(value[0])
            w = pn.widgets.Select(label=label, options=opts, value=value if value in opts else opts[0],
                                  width=250, css_classes=css)
        elif name == "search_radius":
            w = pn.widgets.IntInput(label=label, start=opts[0], end=opts[1], step=opts[2],
                                    value=0 if value is None else int(value), width=250,
                                    css_classes=css)
        elif kind == "select":
            w = pn.widgets.Select(label=label, options=opts, value=value, width=250,
                                  css_classes=css)
        elif kind == "int":
            w = pn.widgets.IntInput(label=label, start=opts[0], end=opts[1], step=opts[2],
                                    value=int(value), width=250, css_classes=css)
        else:
            w = pn.widgets.FloatInput(label=label, start=opts[0], end=opts[1], step=opts[2],
                                      value=float(value), width=250, css_classes=css)
        w.param.watch(lambda e, n=name: self._set_param(n, e.new), "value")
        return w

    def _set_param(self, name, value):
        if name == "block_shape":
            value = (int(value), int(value))
        elif name == "search_radius":
            value = None if value in (None, 0) else int(value)
        self.state.session.set_match_param(name, value)

    def _sync_params(self, event):
        mp = event.new
        for name, w in self.param_widgets.items():
            v = getattr(mp, name)
            if name == "block_shape":
                v = int(v[0])
            elif name == "search_radius":
                v = 0 if v is None else int(v)
            if w.value != v:
                w.value = v

    def _sync_frames(self, event):
        w = self.frame_a if event.name == "frame_a" else self.frame_b
        if w.value != event.new:
            w.value = event.new

    # -- text -----------------------------------------------------------------
    def _summary_html(self) -> str:
        st = self.state
        s = st.summary()
        ses = st.session
        if st.result is None:
            return (f'<div style="font-size:15px"><b>A = frame {ses.frame_a}, B = frame '
                    f'{ses.frame_b}</b>: no result ({_html_escape(st.message)})</div>')
        S = s["S"]
        parts = (f'<span class="kf-S" style="font-size:22px;font-weight:bold">S = {S:.1f}</span>'
                 f' &nbsp; = N<sub>k</sub> x r = <span class="kf-Nk">{s["N_k"]}</span> x '
                 f'<span class="kf-r">{s["r"]:.3f}</span>')
        extra = ""
        if "dH_deg" in s:
            extra = (f'dH = {s["dH_deg"]:.2f} deg, dt = {s["dt_px"]:.1f} px = {s["dt_m"]:.3f} m, '
                     f'{s["n_points"]} ceiling points, residual {s["residual_px"]:.2f} px')
        reason = (f'<div style="color:#b71c1c">S = 0 because: {_html_escape(s["reason"])}</div>'
                  if s.get("reason") else "")
        return (f'<div style="font-size:14px"><b>A = frame {ses.frame_a}, B = frame {ses.frame_b}'
                f'</b> &nbsp; {parts}<div style="color:#555">{extra} &nbsp; '
                f'(match {st.elapsed_ms:.0f} ms)</div>{reason}</div>')

    def _details_html(self) -> str:
        r = self.state.result
        if r is None:
            return ""
        rows = [("keypoints A / B", f"{len(r.features_a)} / {len(r.features_b)}"),
                ("descriptor matches", f"{len(r.matches)}")]
        if r.ceiling is not None:
            rows.append(("ceiling points kept / removed",
                         f"{int(r.ceiling.kept.sum())} / {int(r.ceiling.removed.sum())}"))
        if r.overlap is not None:
            rows.append(("overlap", f"{100 * r.overlap.fraction:.0f} % of B"))
        if r.blocks is not None:
            st = np.asarray(r.blocks.status).astype(str)
            rows.append(("blocks matched / mismatched / excluded",
                         f"{int((st == 'matched').sum())} / {int((st == 'mismatched').sum())} / "
                         f"{int((st == 'excluded').sum())}"))
            rows.append(("block size, SAD radius",
                         f"{r.blocks.block_shape[0]}x{r.blocks.block_shape[1]} px, "
                         f"{'exhaustive' if r.blocks.radius is None else r.blocks.radius}"))
        body = "".join(f"<tr><td style='padding-right:8px;color:#555'>{_html_escape(k)}</td>"
                       f"<td><b>{_html_escape(v)}</b></td></tr>" for k, v in rows)
        return f"<h4 style='margin:4px 0'>stages</h4><table style='font-size:12px'>{body}</table>"

    def _on_result(self, *events):
        # S and its parts first; the figures follow on the next tick of the event loop,
        # so the page answers a parameter change with the number at once
        self.summary.object = self._summary_html()
        self.details.object = self._details_html()
        self.message.object = _status_html(self.state.message, False, css="kf-error")
        doc = pn.state.curdoc
        if doc is not None and doc.session_context is not None:
            # a short timeout (not the next tick): the browser paints S before it
            # receives and draws the figures
            _later(doc, self._show_result, self.plot_delay_ms)
        else:
            self._show_result()

    def _show_result(self):
        if self.shown is not self.state.result:
            self.shown = self.state.result

    def _on_session_message(self, event):
        self.message.object = _status_html(event.new, False, css="kf-error")

    # -- plots ----------------------------------------------------------------
    def _image(self, result, side: int):
        if result is not None:
            f = result.features_a if side == 0 else result.features_b
            return f.image
        ses = self.state.session
        return ses.frame(ses.frame_a if side == 0 else ses.frame_b)

    def _plot_points(self, result, side):
        name = "A" if side == 0 else "B"
        img = self._image(result, side)
        if result is None:
            return plots.ceiling_points_plot(img, np.zeros((0, 2)), np.zeros((0, 2)), None,
                                             title=f"frame {name}", width=PLOT_W)
        kp = (result.features_a if side == 0 else result.features_b).keypoints
        kept = None if result.ceiling is None else result.ceiling.kept
        n_kept = 0 if kept is None else int(np.sum(kept))
        title = f"{name}: {n_kept} ceiling points kept, {len(result.matches) - n_kept} removed"
        return plots.ceiling_points_plot(img, kp, result.matches, kept, side=side, title=title,
                                         width=PLOT_W)

    def _plot_features(self, result):
        img = self._image(result, 0)
        kp = np.zeros((0, 2)) if result is None else result.features_a.keypoints
        return plots.keypoints_plot(img, kp, title="keypoints of A", width=PLOT_W)

    def _reason_title(self, result, what):
        reason = "no result" if result is None else (result.reason or "no alignment")
        return f"{what}: none ({reason})"

    def _plot_overlay(self, result):
        b = self._image(result, 1)
        if result is None or result.overlap is None:
            z = np.zeros(b.shape, bool)
            return plots.warped_overlay_plot(np.zeros(b.shape, np.float32), b, z,
                                             title=self._reason_title(result, "A over B"),
                                             width=PLOT_W)
        return plots.warped_overlay_plot(result.overlap.warped_a, b, result.overlap.mask,
                                         title="A aligned over B (A magenta, B green)",
                                         width=PLOT_W)

    def _plot_mask(self, result):
        b = self._image(result, 1)
        if result is None or result.overlap is None:
            return plots.frame_image(np.zeros(b.shape), title=self._reason_title(result, "overlap"),
                                     width=PLOT_W)
        return plots.mask_plot(result.overlap.mask, width=PLOT_W)

    def _plot_blocks(self, result):
        b = self._image(result, 1)
        blk = None if result is None else result.blocks
        if blk is None:
            return plots.block_grid_plot(b, np.zeros((0, 2)), (16, 16), np.zeros((0, 2)),
                                         np.zeros(0, str), width=PLOT_W,
                                         title=self._reason_title(result, "subblocks"))
        return plots.block_grid_plot(b, blk.origins, blk.block_shape, blk.displacement,
                                     blk.status, width=PLOT_W)

    def _plot_rebuilt(self, result):
        b = self._image(result, 1)
        if result is None or result.rebuilt_a is None:
            return plots.frame_image(np.zeros(b.shape),
                                     title=self._reason_title(result, "rebuilt A"), width=PLOT_W)
        return plots.frame_image(result.rebuilt_a, title="rebuilt overlap of A (eq. 20)",
                                 width=PLOT_W)

    def _plot_overlap_b(self, result):
        b = self._image(result, 1)
        if result is None or result.overlap is None:
            return plots.frame_image(np.zeros(b.shape),
                                     title=self._reason_title(result, "overlap of B"),
                                     width=PLOT_W)
        return plots.frame_image(np.where(result.overlap.mask, b, 0), title="overlap of B",
                                 width=PLOT_W)

    def __panel__(self):
        d = self._dmaps
        pane = lambda k: pn.pane.HoloViews(d[k], css_classes=[f"kf-plot-{k}"], linked_axes=False)
        controls = pn.Column(
            pn.pane.Markdown("### Frames"), self.keyframe_pick, self.frame_a, self.frame_b,
            pn.pane.Markdown("### Matching parameters"), *self.param_widgets.values(),
            width=270)
        grid = pn.GridBox(pane("ceiling_a"), pane("ceiling_b"), pane("features"),
                          pane("overlay"), pane("mask"), pane("blocks"),
                          pane("rebuilt"), pane("overlap_b"), self.details, ncols=3)
        return pn.Row(controls, pn.Column(self.summary, self.message, grid),
                      css_classes=["kf-pair-inspector"])


# ---------------------------------------------------------------------------
# Keyframe stepper
# ---------------------------------------------------------------------------
class KeyframeStepper(_View):
    """Step through keyframe extraction: the curve of each window, the chosen frame."""

    state = param.ClassSelector(class_=StepperState)
    tick = param.Integer(default=0, doc="Bumped (on the event loop) to redraw.")

    def __init__(self, **params):
        super().__init__(**params)
        st = self.state
        self.back_button = pn.widgets.Button(label="< back", width=90, css_classes=["kf-step-back"])
        self.forward_button = pn.widgets.Button(label="forward >", width=100, color="primary",
                                                css_classes=["kf-step-forward"])
        self.run_button = pn.widgets.Button(label="run to end", width=110, color="success",
                                            css_classes=["kf-run-end"])
        self.cancel_button = pn.widgets.Button(label="cancel", width=80, color="danger",
                                               disabled=True, css_classes=["kf-cancel"])
        self.progress = pn.indicators.Progress(value=0, max=100, width=240, bar_color="success",
                                               css_classes=["kf-progress"])
        self.status = pn.pane.HTML("", css_classes=["kf-stepper-status"],
                                   sizing_mode="stretch_width")
        self.back_button.on_click(lambda e: self._do(st.back))
        self.forward_button.on_click(lambda e: self._do(st.forward))
        self.run_button.on_click(self._run)
        self.cancel_button.on_click(lambda e: st.cancel(wait=False))
        self._poller = _Poller(self._refresh, lambda: st.running, period_ms=400)
        self._drawn = None
        # a parameter change restarts the extraction (StepperState.reset): show it
        st.session.param.watch(lambda *e: self._refresh(), ["match_params", "window", "ratio"])
        t = self.param.tick
        self.curve = hv.DynamicMap(pn.bind(self._plot_curve, t))
        self.window_thumbs = hv.DynamicMap(pn.bind(self._plot_window, t))
        self.strip = hv.DynamicMap(pn.bind(self._plot_strip, t))
        self.keyframe_image = hv.DynamicMap(pn.bind(self._plot_keyframe, t))
        self._update_status()

    @classmethod
    def from_session(cls, session: Session) -> "KeyframeStepper":
        return cls(state=StepperState(session))

    def _do(self, action):
        action()
        self._refresh()

    def _run(self, event):
        st = self.state
        st.run_to_end()
        self._refresh()
        self._poller.start()

    def _refresh(self):
        """Update the status (cheap); redraw the figures only when the step changed."""
        self._update_status()
        st = self.state
        key = (st.n_steps, st.position, st.finished)
        if key != self._drawn:
            self._drawn = key
            self.tick += 1

    def _update_status(self):
        st = self.state
        self.progress.value = int(round(100 * st.progress))
        self.progress.active = bool(st.running)
        self.cancel_button.disabled = not st.running
        self.run_button.disabled = st.running
        self.forward_button.disabled = st.running
        self.back_button.disabled = st.running or st.position <= 0
        cur = st.current
        if cur is None:
            text = (f"Press <b>forward</b> to compare frame 0 with the next "
                    f"{st.session.window} frames.")
        else:
            w = cur.window
            chosen = ("none" if w.chosen_frame is None else f"frame {w.chosen_frame}")
            text = (f'<span class="kf-current-keyframe" style="font-size:16px"><b>keyframe '
                    f'{cur.keyframe}</b> = frame <b>{cur.frame_index}</b></span> (segment '
                    f'{cur.segment}) &nbsp; S_max = {w.s_max:.1f}, next keyframe: '
                    f'<b class="kf-next-keyframe">{chosen}</b> ({_html_escape(w.reason)}) '
                    f'&nbsp; step {st.position + 1} of {st.n_steps}'
                    f'{" (end of video)" if st.finished and st.position == st.n_steps - 1 else ""}')
        if st.message:
            text += f'<div style="color:#555">{_html_escape(st.message)}</div>'
        self.status.object = f'<div style="font-size:14px">{text}</div>'

    def _plot_curve(self, tick):
        cur = self.state.current
        if cur is None:
            return plots.similarity_curve_plot([], [], s_max=0.0, title="similarity curve "
                                               "(press forward)", width=620, height=230)
        w = cur.window
        return plots.similarity_curve_plot(
            w.frame_indices, w.similarity, s_max=w.s_max, ratio=self.state.session.ratio,
            chosen_frame=w.chosen_frame, keyframe_frame=cur.frame_index, width=620, height=230,
            title=f"keyframe {cur.keyframe} (frame {cur.frame_index}): S against its next "
                  f"{len(w.frame_indices)} frames; next keyframe "
                  f"{'-' if w.chosen_frame is None else w.chosen_frame}")

    def _plot_window(self, tick):
        cur = self.state.current
        ses = self.state.session
        rows = int(math.ceil(ses.window / 10))
        shape = (ses.camera.height, ses.camera.width)
        if cur is None:
            return plots.thumbnails_plot([], [], columns=10, rows=rows, thumb_width=56,
                                         thumb_shape=shape, title="the window (press forward)",
                                         width=620)
        idx = [int(i) for i in cur.window.frame_indices]
        imgs = [ses.frame(i) for i in idx]
        hl = [] if cur.window.chosen_frame is None else [cur.window.chosen_frame]
        return plots.thumbnails_plot(imgs, idx, highlight=hl, columns=10, rows=rows,
                                     thumb_width=56, thumb_shape=shape,
                                     title=f"the window of keyframe {cur.keyframe}: frames "
                                           f"{idx[0] if idx else '-'}-{idx[-1] if idx else '-'}"
                                           " (next keyframe framed in red)", width=620)

    def _plot_strip(self, tick):
        st = self.state
        ks = st.steps
        imgs = [s.image for s in ks]
        idx = [s.frame_index for s in ks]
        cur = st.current.frame_index if st.current is not None else None
        ses = st.session
        return plots.keyframe_strip_plot(imgs, idx, current=cur, width=620, columns=10, rows=2,
                                         thumb_width=56,
                                         thumb_shape=(ses.camera.height, ses.camera.width))

    def _plot_keyframe(self, tick):
        cur = self.state.current
        if cur is None:
            ses = self.state.session
            return plots.frame_image(ses.frame(0), title="frame 0 (the first keyframe)", width=300)
        return plots.frame_image(cur.image, title=f"keyframe {cur.keyframe} = frame "
                                                  f"{cur.frame_index}", width=300)

    def __panel__(self):
        buttons = pn.Row(self.back_button, self.forward_button, self.run_button,
                         self.cancel_button, self.progress)
        return pn.Column(
            buttons, self.status,
            pn.Row(pn.pane.HoloViews(self.curve, css_classes=["kf-plot-curve"],
                                     linked_axes=False),
                   pn.pane.HoloViews(self.keyframe_image, css_classes=["kf-plot-keyframe"],
                                     linked_axes=False)),
            pn.Row(pn.pane.HoloViews(self.window_thumbs, css_classes=["kf-plot-window"],
                                     linked_axes=False),
                   pn.pane.HoloViews(self.strip, css_classes=["kf-plot-strip"],
                                     linked_axes=False)),
            css_classes=["kf-stepper"])


# ---------------------------------------------------------------------------
# Map view
# ---------------------------------------------------------------------------
def _mosaic_args(maps: MapState) -> dict:
    try:
        mo = maps.mosaic()
    except Exception:
        mo = None
    if mo is None:
        return {}
    l, r, b, t = mo.extent
    return {"mosaic": mo.image, "mosaic_bounds": (l, b, r, t)}


class MapView(_View):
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
        self._poller = _Poller(self._refresh_loc, lambda: self.localization.running)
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
                                  "(click a keyframe)", **_mosaic_args(self.maps))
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
                                     **_mosaic_args(self.maps))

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
        self.loc_status.object = _status_html(loc.message, True)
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


# ---------------------------------------------------------------------------
# Similarity curves
# ---------------------------------------------------------------------------
class SimilarityCurves(_View):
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
            self.text.object = _status_html(loc.message or "open a map to compare frames with "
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
            parts.append(f"not localized ({_html_escape(loc.reason)})")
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


# ---------------------------------------------------------------------------
# Annotations
# ---------------------------------------------------------------------------
class AnnotationPanel(_View):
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
        import tempfile
        from pathlib import Path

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
        st = self.state
        rows = []
        for k, region in sorted(st.labels.items()):
            rows.append(("label", f"keyframe {k}", _html_escape(region), ""))
        for k, acc in sorted(st.decisions.items()):
            rows.append(("decision", f"keyframe {k}", "accepted" if acc else "rejected", ""))
        for s in st.signs:
            where = (f"keyframe {s.get('keyframe')} at ({s.get('u'):.0f}, {s.get('v'):.0f}) px"
                     if s.get("u") is not None else
                     f"map ({s.get('x'):.2f}, {s.get('y'):.2f}) m" if s.get("x") is not None
                     else "")
            rows.append(("sign", where, _html_escape(s.get("name", "")), s.get("id", "")))
        for n in st.notes:
            where = "" if n.get("keyframe") is None else f"keyframe {n.get('keyframe')}"
            rows.append(("note", where, _html_escape(n.get("text", "")), n.get("id", "")))
        if not rows:
            return "<i>no annotations yet</i>"
        body = "".join(f"<tr class='kf-ann-row kf-ann-{k}'><td>{k}</td><td>{w}</td><td>{v}</td>"
                       f"<td style='color:#888;font-size:11px'>{i}</td></tr>"
                       for k, w, v, i in rows)
        return ("<table style='font-size:13px;border-collapse:collapse' cellpadding='3'>"
                "<tr style='text-align:left'><th>kind</th><th>where</th><th>value</th>"
                f"<th>id</th></tr>{body}</table>")

    def _on_change(self, *events):
        st = self.state
        self.status.object = _status_html(st.message, st.ok)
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
                            **_mosaic_args(self.state.maps))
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


# ---------------------------------------------------------------------------
# Maps
# ---------------------------------------------------------------------------
class MapsPanel(_View):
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
                m.session.source_label.startswith(("preset", "keyframes of")):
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
        self.open_button.on_click(lambda e: self._after(m.open(self._text(self.open_path))))
        self.save_button.on_click(lambda e: self._after(m.save_as(self._text(self.save_path))))
        self.build_button.on_click(self._build)
        self.cancel_button.on_click(lambda e: m.cancel(wait=False))
        self._poller = _Poller(self._refresh, lambda: m.building)
        doc = pn.state.curdoc
        if doc is not None and doc.session_context is not None:
            # a build ends on the page's event loop (Document.add_next_tick_callback is
            # the thread-safe way in), so the new map redraws every view from there
            m.dispatcher = lambda fn: _later(doc, fn)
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
        self.message.object = _status_html(m.message, m.ok,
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
        body = "".join(f"<tr><td style='color:#555;padding-right:10px'>{k}</td>"
                       f"<td class='kf-map-info-{k.replace(' ', '-')}'>{_html_escape(v)}</td></tr>"
                       for k, v in rows)
        self.info.object = f"<h4>open map</h4><table style='font-size:13px'>{body}</table>"

    def __panel__(self):
        return pn.Column(
            self.message, self.info,
            pn.Row(self.open_path, self.open_button, align="end"),
            pn.Row(self.save_path, self.save_button, align="end"),
            pn.pane.Markdown("### Build a map"),
            self.build_source, pn.Row(self.build_out, self.build_button, self.cancel_button),
            self.progress, css_classes=["kf-maps-panel"], width=700)


# ---------------------------------------------------------------------------
# Everything together
# ---------------------------------------------------------------------------
class Workbench(_View):
    """All views of one session in tabs (what ``apps/workbench.py`` serves)."""

    session = param.ClassSelector(class_=Session)
    title = param.String(default="kfmap workbench")
    notice = param.String(default="", doc="A problem to show above everything (e.g. a map "
                                          "that could not be opened).")

    def __init__(self, *, localize_frames=None, localize_groundtruth=None, **params):
        super().__init__(**params)
        s = self.session
        self.maps = MapState(s)
        self.pair_state = PairState(s)
        self.stepper_state = StepperState(s)
        self.annotation_state = AnnotationState(self.maps)
        self.localization = LocalizationState(s, self.maps, frames=localize_frames,
                                              groundtruth=localize_groundtruth)
        # its refresh after a parameter change waits for the next tick (the pair
        # inspector answers first)
        self.pair = PairInspector(state=self.pair_state)
        self.stepper = KeyframeStepper(state=self.stepper_state)
        self.map_view = MapView(maps=self.maps, localization=self.localization)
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
            _later(self._doc, fn)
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
                f'border-radius:4px;font-size:14px">{_html_escape(self.notice)}</div>')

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
              f"map {_short(m.path)} ({len(m.kmap)} keyframes)")
        return (f"<div style='display:flex;align-items:baseline;gap:18px;padding:4px 8px;"
                f"border-bottom:2px solid #1f77b4'><span style='font-size:22px;"
                f"font-weight:bold;color:#1f77b4'>{_html_escape(self.title)}</span>"
                f"<span style='color:#444' title='{_html_escape(s.source_label)}'>frames: "
                f"{_html_escape(_short(s.source_label))} "
                f"({s.n_frames})</span><span class='kf-open-map' style='color:#444'>"
                f"{_html_escape(mp)}</span></div>")

    def __panel__(self):
        return pn.Column(self.header, self.banner, self.tabs, sizing_mode="stretch_width")
