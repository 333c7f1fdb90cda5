"""The pair inspector: frames A and B, every stage of their match, and S with its parts.

The same object shows in the served app and in a notebook cell::

    import panel as pn
    pn.extension()
    from workbench.views import PairInspector
    PairInspector.from_session(session)
"""

from __future__ import annotations

import holoviews as hv
import numpy as np
import panel as pn
import param

from workbench import plots
from workbench.state import MatchParamsMirror, PairState, Session
from workbench.views.common import PLOT_W, View, html_escape, run_later, status_html
from workbench.views.match_params_editor import editor_widgets, match_params_editor

__all__ = ["PairInspector"]


class PairInspector(View):
    """Frames A and B, every stage of their match, and S with its parts.

    Changing frame A / B or a matching parameter re-runs :func:`kfcore.match`
    (in :class:`PairState`) and every panel follows. The matching parameters
    are edited through :attr:`params_mirror` (a
    :class:`workbench.state.MatchParamsMirror`, shown with ``pn.Param``): a
    value MatchParams refuses shows its message and keeps the parameters.
    """

    state = param.ClassSelector(class_=PairState)
    shown = param.Parameter(default=None, doc="The MatchResult the plots show (follows "
                                              "state.result `plot_delay_ms` later).")
    plot_delay_ms = param.Integer(default=60, bounds=(0, None),
                                  doc="Delay of the figures after S is shown (served page).")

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
        #: the matching parameters as parameters (validated by MatchParams)
        self.params_mirror = MatchParamsMirror(ses.match_params)
        self.params_mirror.param.watch(self._on_edited_params, ["match_params"])
        self.params_mirror.param.watch(self._on_params_message, ["message"])
        ses.param.watch(self._sync_params, ["match_params"])
        self.params_editor = match_params_editor(self.params_mirror, width=260)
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
        """The pair inspector of ``session`` (a notebook one-liner)."""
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
    @property
    def param_widgets(self) -> dict:
        """Field name -> the widget of that matching parameter."""
        return editor_widgets(self.params_editor)

    def _on_edited_params(self, event):
        # an accepted edit: the session's parameters follow (and the match re-runs)
        if event.new is not self.state.session.match_params:
            self.state.session.match_params = event.new

    def _on_params_message(self, event):
        # a refused value says why; once a value is accepted, the match's own message is back
        text = event.new or self.state.message
        self.message.object = status_html(text, False, css="kf-error")

    def _sync_params(self, event):
        # parameters changed elsewhere (Session.set_match_param, a notebook): the widgets follow
        self.params_mirror.show(event.new)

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
                    f'{ses.frame_b}</b>: no result ({html_escape(st.message)})</div>')
        S = s["S"]
        parts = (f'<span class="kf-S" style="font-size:22px;font-weight:bold">S = {S:.1f}</span>'
                 f' &nbsp; = N<sub>k</sub> x r = <span class="kf-Nk">{s["N_k"]}</span> x '
                 f'<span class="kf-r">{s["r"]:.3f}</span>')
        extra = ""
        if "dH_deg" in s:
            extra = (f'dH = {s["dH_deg"]:.2f} deg, dt = {s["dt_px"]:.1f} px = {s["dt_m"]:.3f} m, '
                     f'{s["n_points"]} ceiling points, residual {s["residual_px"]:.2f} px')
        reason = (f'<div style="color:#b71c1c">S = 0 because: {html_escape(s["reason"])}</div>'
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
        body = "".join(f"<tr><td style='padding-right:8px;color:#555'>{html_escape(k)}</td>"
                       f"<td><b>{html_escape(v)}</b></td></tr>" for k, v in rows)
        return f"<h4 style='margin:4px 0'>stages</h4><table style='font-size:12px'>{body}</table>"

    def _on_result(self, *events):
        # S and its parts first; the figures follow on the next tick of the event loop,
        # so the page answers a parameter change with the number at once
        self.summary.object = self._summary_html()
        self.details.object = self._details_html()
        self.message.object = status_html(self.state.message, False, css="kf-error")
        doc = pn.state.curdoc
        if doc is not None and doc.session_context is not None:
            # a short timeout (not the next tick): the browser paints S before it
            # receives and draws the figures
            run_later(doc, self._show_result, self.plot_delay_ms)
        else:
            self._show_result()

    def _show_result(self):
        if self.shown is not self.state.result:
            self.shown = self.state.result

    def _on_session_message(self, event):
        self.message.object = status_html(event.new, False, css="kf-error")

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
            pn.pane.Markdown("### Matching parameters"), self.params_editor,
            width=270)
        grid = pn.GridBox(pane("ceiling_a"), pane("ceiling_b"), pane("features"),
                          pane("overlay"), pane("mask"), pane("blocks"),
                          pane("rebuilt"), pane("overlap_b"), self.details, ncols=3)
        return pn.Row(controls, pn.Column(self.summary, self.message, grid),
                      css_classes=["kf-pair-inspector"])
