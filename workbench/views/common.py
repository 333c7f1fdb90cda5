"""What the views share: the base class, text helpers, the event-loop helpers, the mosaic layer.

Widgets carry stable CSS classes (``kf-...``) so the browser tests can find
them. Long work (run to the end, build a map, localize a run) runs in a
thread of the state; a view polls its progress with :class:`Poller`, so every
page update happens on the server's event loop and the page stays responsive.
"""

from __future__ import annotations

import html
from pathlib import Path

import panel as pn
from panel.io.state import set_curdoc

from workbench.state import MapState

__all__ = ["PLOT_W", "View", "Poller", "run_later", "html_escape", "short_path", "status_html",
           "mosaic_args"]

#: width of the pair inspector's figures (px)
PLOT_W = 300


def html_escape(text) -> str:
    """``text`` (any object) as escaped HTML."""
    return html.escape(str(text))


def short_path(path, parts: int = 2) -> str:
    """The last ``parts`` components of a path (the header stays on one line)."""
    p = Path(str(path))
    if len(p.parts) <= parts + 1:
        return str(p)
    return ".../" + "/".join(p.parts[-parts:])


def status_html(text: str, ok: bool = True, *, css: str = "") -> str:
    """A green (``ok``) or red box with ``text``; empty text gives no box."""
    if not text:
        return ""
    color = "#1b5e20" if ok else "#b71c1c"
    bg = "#e8f5e9" if ok else "#ffebee"
    return (f'<div class="{css}" style="padding:6px 10px;border-radius:4px;background:{bg};'
            f'color:{color};font-size:13px">{html_escape(text)}</div>')


def run_later(doc, fn, delay_ms: int | None = None):
    """Run ``fn`` on ``doc``'s event loop (thread-safe), as Panel's own callbacks run.

    Panel's current document is set during the call, so the models it makes or
    changes resolve their resources against this server (never a CDN).

    Parameters
    ----------
    doc : bokeh.document.Document
        The page's document.
    fn : callable
        Called without arguments.
    delay_ms : int, optional
        Run after this delay; None runs on the next tick.
    """
    def run():
        with set_curdoc(doc):
            fn()

    if delay_ms is None:
        doc.add_next_tick_callback(run)
    else:
        doc.add_timeout_callback(run, delay_ms)


class Poller:
    """Calls ``tick`` periodically on the server's event loop while work runs.

    Parameters
    ----------
    tick : callable
        What to call (refresh the view from the state).
    is_running : callable
        ``is_running() -> bool``; the polling stops when it is False.
    period_ms : int
        Period of the calls.
    """

    def __init__(self, tick, is_running, period_ms: int = 250):
        self._tick = tick
        self._is_running = is_running
        self._period = period_ms
        self._cb = None

    def start(self):
        """Start polling (headless, or without an event loop: nothing happens)."""
        if self._cb is not None:
            return
        if pn.state.curdoc is None:
            return  # headless (tests, scripts): the caller waits and refreshes
        try:
            self._cb = pn.state.add_periodic_callback(self._step, period=self._period)
        except RuntimeError:
            self._cb = None  # no event loop to poll from: the next action refreshes

    def _step(self):
        # read before the tick: the last tick then always comes after the work ended (read
        # after it, work ending between the two would stop the polling without a last look)
        running = self._is_running()
        self._tick()
        if not running:
            cb, self._cb = self._cb, None
            if cb is not None:
                cb.stop()


class View(pn.viewable.Viewer):
    """A view: short text representation (the state's arrays stay out of notebook text)."""

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name}>"


def mosaic_args(maps: MapState) -> dict:
    """The ``mosaic`` / ``mosaic_bounds`` arguments of the plots for the open map ({} without)."""
    try:
        mo = maps.mosaic()
    except Exception:
        mo = None
    if mo is None:
        return {}
    l, r, b, t = mo.extent
    return {"mosaic": mo.image, "mosaic_bounds": (l, b, r, t)}
