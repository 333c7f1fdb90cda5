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

    def _start_thread(self, target, args, *, name: str, wait: bool, busy: str = "running",
                      on_done=None) -> threading.Thread:
        """Run ``target(*args)`` in a daemon thread; when it ends, however it ends, the
        ``busy`` flag parameter goes back to False and ``on_done()`` is called (from the
        worker thread). ``target`` turns its own errors into the state's message."""

        def work():
            try:
                target(*args)
            finally:
                setattr(self, busy, False)
                if on_done is not None:
                    on_done()

        self._thread = threading.Thread(target=work, daemon=True, name=name)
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
