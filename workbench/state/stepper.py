"""State of the keyframe stepper: keyframe extraction one window at a time (no Panel here)."""

from __future__ import annotations

import threading

import param

from kfcore import iter_windows
from workbench.state.background import BackgroundWork
from workbench.state.messages import error_message
from workbench.state.session import Session

__all__ = ["StepperState"]


class StepperState(BackgroundWork, param.Parameterized):
    """Step keyframe extraction forward and back, or run it to the end.

    Drives :func:`kfcore.mapping.keyframes.iter_windows` (the streaming extraction
    the map builder uses, so the stepper shows exactly what a build does)
    over the session's frames: each step is one :class:`kfcore.mapping.keyframes.WindowStep`
    (the keyframe, its ``W``-frame similarity curve, S_max, the chosen next
    keyframe and why). Steps already computed are kept, so stepping back and
    forth is instant; "run to the end" continues in a background thread with
    :attr:`progress` and :meth:`cancel`.
    """

    position = param.Integer(default=-1, bounds=(-1, None),
                             doc="Index of the shown step in `steps` (-1: none yet).")
    n_steps = param.Integer(default=0, doc="Steps computed so far.")
    running = param.Boolean(default=False, doc="A run to the end is going on.")
    progress = param.Number(default=0.0, bounds=(0.0, 1.0),
                            doc="Position of the newest keyframe in the video (0-1).")
    finished = param.Boolean(default=False, doc="The extraction reached the end of the video.")
    message = param.String(default="")

    def __init__(self, session: Session, **params):
        super().__init__(**params)
        self.session = session
        self.steps: list = []
        self._gen = None
        self._cancel = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.RLock()
        session.param.watch(self._on_reset, ["match_params", "window", "ratio", "camera"])
        self.param.watch(lambda e: setattr(session, "keyframe_step", max(int(e.new), 0)),
                         ["position"])

    # -- derived ------------------------------------------------------------
    @property
    def current(self):
        """The shown :class:`kfcore.mapping.keyframes.WindowStep` (None before the first step)."""
        return self.steps[self.position] if 0 <= self.position < len(self.steps) else None

    @property
    def keyframes(self) -> list[int]:
        """Source frame indices of the keyframes up to the shown step."""
        return [s.frame_index for s in self.steps[: self.position + 1]]

    @property
    def all_keyframes(self) -> list[int]:
        """Source frame indices of every keyframe found so far."""
        return [s.frame_index for s in self.steps]

    # -- stepping -------------------------------------------------------------
    def _on_reset(self, *events):
        self.reset()

    def reset(self):
        """Forget every step (the parameters changed) and start again from frame 0."""
        self.cancel()
        with self._lock:
            if self._gen is not None:
                self._gen.close()
            self._gen = None
            self.steps = []
            self.param.update(position=-1, n_steps=0, finished=False, progress=0.0, message="")

    def _frames(self):
        frames = self.session.frames
        for i in range(len(frames)):
            yield i, frames.read(i)

    def _advance(self) -> bool:
        """Compute the next step of the extraction; False at the end of the video."""
        with self._lock:
            if self.finished:
                return False
            s = self.session
            if self._gen is None:
                self._gen = iter_windows(self._frames(), s.camera, s.match_params,
                                         window=s.window, ratio=s.ratio)
            try:
                step = next(self._gen)
            except StopIteration:
                self._gen = None
                self.finished = True
                return False
            self.steps.append(step)
            self.n_steps = len(self.steps)
            # how far through the video the extraction is: the new keyframe's position
            self.progress = min(1.0, step.frame_index / max(s.n_frames - 1, 1))
            if step.window.chosen_frame is None and not step.selection.is_break:
                self.finished = True  # end of video: this was the last keyframe
                self.progress = 1.0
            return True

    def forward(self) -> bool:
        """Show the next step (computed when new). False when already at the end."""
        if self.running:
            self.message = "a run to the end is going on: cancel it first"
            return False
        try:
            if self.position < len(self.steps) - 1:
                self.position += 1
                return True
            if self._advance():
                self.param.update(position=len(self.steps) - 1, message="")
                return True
            self.message = "end of the video: no more keyframes"
            return False
        except Exception as exc:
            self.message = error_message(exc)
            return False

    def back(self) -> bool:
        """Show the previous step. False at the first one."""
        if self.position <= 0:
            return False
        self.position -= 1
        return True

    def go_to(self, position: int):
        """Show step ``position`` (already computed)."""
        if not 0 <= position < len(self.steps):
            raise ValueError(f"step {position} is not computed yet (0..{len(self.steps) - 1})")
        self.position = int(position)

    # -- run to the end -------------------------------------------------------
    def _run(self):
        try:
            while not self._cancel.is_set():
                if not self._advance():
                    break
                self.position = len(self.steps) - 1
            if self._cancel.is_set() and not self.finished:
                self.message = f"cancelled after {len(self.steps)} keyframes"
            else:
                self.param.update(progress=1.0, position=len(self.steps) - 1,
                                  message=f"done: {len(self.steps)} keyframes")
        except Exception as exc:
            self.message = error_message(exc)

    def run_to_end(self, *, wait: bool = False, on_done=None) -> threading.Thread | None:
        """Continue the extraction to the end of the video in a background thread.

        Parameters
        ----------
        wait : bool
            Block until the run ends (tests, notebooks).
        on_done : callable, optional
            Called (from the worker thread) when the run ends.
        """
        if self.running:
            return self._thread
        if self.finished:
            self.position = len(self.steps) - 1
            self.message = "already at the end of the video"
            return None
        self._cancel.clear()
        self.param.update(running=True, message="running to the end...")
        return self._start_thread(self._run, (), name="kf-stepper-run", wait=wait,
                                  on_done=on_done)
