"""State of the pair inspector: frames A and B of a session and their match (no Panel here)."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import param

from workbench.state.messages import error_message
from workbench.state.session import Session

__all__ = ["PairState"]


class PairState(param.Parameterized):
    """One pair of frames and its :class:`MatchResult`, kept up to date.

    Watches the session's ``frame_a``, ``frame_b`` and ``match_params``; any
    change re-runs the match (features cached), and sets :attr:`result`.
    """

    result = param.Parameter(default=None, doc="kfcore MatchResult of frames A and B.")
    elapsed_ms = param.Number(default=0.0, doc="Wall time of the last match, ms.")
    message = param.String(default="", doc="Why the last match could not run.")
    runs = param.Integer(default=0, doc="How many matches ran (for tests and the page).")

    def __init__(self, session: Session, **params):
        super().__init__(**params)
        self.session = session
        self._lock = threading.Lock()
        session.param.watch(self._on_change, ["frame_a", "frame_b", "match_params", "camera"])
        self.update()

    def _on_change(self, *events):
        self.update()

    def update(self):
        """Run the match of the session's current frames now."""
        s = self.session
        with self._lock:
            t0 = time.perf_counter()
            try:
                res = s.match_frames(s.frame_a, s.frame_b)
            except Exception as exc:  # shown in the page, never a traceback
                self.param.update(message=error_message(exc), result=None,
                                  elapsed_ms=1e3 * (time.perf_counter() - t0))
                return
            self.param.update(result=res, message="", elapsed_ms=1e3 * (time.perf_counter() - t0),
                              runs=self.runs + 1)

    def summary(self) -> dict:
        """S and its parts as plain numbers (what the page prints)."""
        r = self.result
        if r is None:
            return {"S": float("nan"), "N_k": 0, "r": float("nan"), "reason": self.message}
        out = {"S": float(r.similarity), "N_k": int(r.n_correct), "r": float(r.correlation),
               "reason": r.reason}
        fit = getattr(r, "fit", None)
        if fit is not None:
            out["dH_deg"] = float(getattr(r, "dH_deg", math.degrees(-fit.alpha)))
            out["dt_px"] = _as_float_or_nan(getattr(r, "dt_px", float("nan")))
            out["dt_m"] = _as_float_or_nan(getattr(r, "dt_m", float("nan")))
            out["n_points"] = int(fit.n_points)
            out["residual_px"] = float(fit.residual_px)
        return out


def _as_float_or_nan(value) -> float:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return float("nan")
    if arr.ndim == 0:
        return float(arr)
    return float(np.hypot(*arr.reshape(-1)[:2])) if arr.size >= 2 else float(arr.reshape(-1)[0])
