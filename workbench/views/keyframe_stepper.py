"""The keyframe stepper: the similarity curve of each window, the chosen keyframe, run to end."""

from __future__ import annotations

import math

import holoviews as hv
import panel as pn
import param

from workbench import plots
from workbench.state import Session, StepperState
from workbench.state.map_health import window_check
from workbench.views.common import Poller, View, html_escape

__all__ = ["KeyframeStepper", "check_html"]


def check_html(check: str | None) -> str:
    """The verification decision of a window as a line: green when verified, red with the
    reason otherwise, nothing for a map built before the check existed."""
    if check is None:
        return ""
    ok = check.startswith("verified")
    color, mark = ("#1b5e20", "&#10003;") if ok else ("#b71c1c", "&#10007;")
    return (f'<div class="kf-window-check kf-window-check-{"ok" if ok else "rejected"}" '
            f'style="color:{color};font-size:13px">{mark} check: {html_escape(check)}</div>')


class KeyframeStepper(View):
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
        self._poller = Poller(self._refresh, lambda: st.running, period_ms=400)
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
                    f'<b class="kf-next-keyframe">{chosen}</b> ({html_escape(w.reason)}) '
                    f'&nbsp; step {st.position + 1} of {st.n_steps}'
                    f'{" (end of video)" if st.finished and st.position == st.n_steps - 1 else ""}')
            text += check_html(window_check(cur))
        if st.message:
            text += f'<div style="color:#555">{html_escape(st.message)}</div>'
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
