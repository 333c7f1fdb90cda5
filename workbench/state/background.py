"""Long work of a state class in one daemon thread, with a cancel flag."""

from __future__ import annotations

import threading

__all__ = ["BackgroundWork"]


class BackgroundWork:
    """Mixin: run one piece of long work in a daemon thread; cancel it.

    The class using it sets up ``self._cancel`` (a :class:`threading.Event`,
    checked by the work) and ``self._thread`` (None) in its ``__init__``.
    """

    _join_timeout_s = 60.0

    def _start_thread(self, target, args, *, name: str, wait: bool) -> threading.Thread:
        self._thread = threading.Thread(target=target, args=args, daemon=True, name=name)
        self._thread.start()
        if wait:
            self._thread.join()
        return self._thread

    def cancel(self, *, wait: bool = True):
        """Stop the running work (what it finished so far is kept).

        Parameters
        ----------
        wait : bool
            Wait (at most a minute) for the thread to end.
        """
        self._cancel.set()
        t = self._thread
        if wait and t is not None and t.is_alive() and t is not threading.current_thread():
            t.join(timeout=self._join_timeout_s)
