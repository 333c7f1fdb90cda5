"""State of the workbench, in ``param.Parameterized`` classes (no Panel here).

One :class:`Session` holds what the user works on: the frames (a video, an
image folder, or a simulator preset), the camera, the matching parameters,
the open map store and the current frames A and B. The other classes hang
off a session and hold one view's state:

* :class:`PairState` re-runs :func:`kfcore.match` on frames A and B when they
  or a matching parameter change, and keeps the :class:`MatchResult`;
* :class:`StepperState` steps keyframe extraction forward and back (one
  similarity window per step) and can run to the end in a background thread,
  with progress and cancel;
* :class:`MapState` opens, builds (in a thread) and saves maps; a failure
  becomes :attr:`MapState.message`, the open map is never lost;
* :class:`AnnotationState` reads and writes the map store's annotations,
  one item per write;
* :class:`LocalizationState` localizes frames on the open map (in a thread)
  and compares with the ground truth when there is one.

Everything is usable headless: set a parameter or call a method, then read
the state. Views (:mod:`workbench.views`) only display it.
"""

from __future__ import annotations

from collections import OrderedDict
import math
from pathlib import Path
import threading
import time

import numpy as np
import param

from kfcore.camera import Camera
from workbench import engine
from workbench.frames import FrameStore, SourceInfo, open_source, source_from_run

__all__ = ["Session", "PairState", "StepperState", "MapState",
           "AnnotationState", "LocalizationState", "Cancelled"]


class Cancelled(Exception):
    """Raised inside background work when the user pressed cancel."""


def _cannot(what: str, path, exc: BaseException) -> str:
    """``"cannot <what> PATH: problem"`` without naming the path twice."""
    msg = _message(exc)
    for prefix in (f"{path}: ", f"{Path(str(path)).resolve()}: "):
        if msg.startswith(prefix):
            msg = msg[len(prefix):]
    return f"cannot {what} {path}: {msg}"


def _message(exc: BaseException) -> str:
    """A one-line, user-facing description of an error."""
    text = str(exc).strip() or type(exc).__name__
    if isinstance(exc, (ValueError, FileNotFoundError, PermissionError, IsADirectoryError,
                        NotADirectoryError, engine.EngineMissing, IndexError)):
        return text.splitlines()[0]
    return f"{type(exc).__name__}: {text.splitlines()[0]}"


# ---------------------------------------------------------------------------
# Session
# ---------------------------------------------------------------------------
class Session(param.Parameterized):
    """What the user works on: frames, camera, matching parameters, open map.

    Build one with :meth:`from_path`, :meth:`from_preset`, :meth:`from_frames`
    or :meth:`from_map`. Features are computed once per (frame, feature
    parameters) and cached.
    """

    source_label = param.String(default="", doc="What the frames are (path or preset).")
    camera = param.ClassSelector(class_=Camera, default=None, allow_None=True,
                                 doc="Camera of the frames (intrinsics and ceiling height).")
    match_params = param.Parameter(default=None, doc="kfcore.MatchParams used everywhere.")
    map_path = param.String(default=None, allow_None=True, doc="Open map store (MAP.zarr).")
    n_frames = param.Integer(default=0, bounds=(0, None), doc="Number of frames of the source.")
    frame_a = param.Integer(default=0, bounds=(0, None), doc="Frame A of the pair inspector.")
    frame_b = param.Integer(default=1, bounds=(0, None), doc="Frame B of the pair inspector.")
    keyframe_step = param.Integer(default=0, bounds=(0, None),
                                  doc="Current step of the keyframe stepper.")
    window = param.Integer(default=50, bounds=(2, 1000), doc="Keyframe window W (frames).")
    ratio = param.Number(default=0.5, bounds=(0.05, 0.95), doc="Keyframe ratio of S_max.")
    message = param.String(default="", doc="Last problem, for the page.")

    def __init__(self, frames: FrameStore, camera: Camera, *, groundtruth=None,
                 source_label: str = "", match_params=None, map_path=None, scene=None,
                 **params):
        if not isinstance(frames, FrameStore):
            raise ValueError("Session needs a workbench.frames.FrameStore of frames")
        if not isinstance(camera, Camera):
            raise ValueError("Session needs a kfcore.camera.Camera (the frames' camera, with "
                             "the ceiling height)")
        mp = match_params if match_params is not None else engine.default_params()
        n = len(frames)
        super().__init__(camera=camera, match_params=mp, source_label=source_label,
                         map_path=None if map_path is None else str(map_path), n_frames=n,
                         frame_a=0, frame_b=min(1, n - 1), **params)
        self.frames = frames
        self.groundtruth = groundtruth
        self.scene = scene
        self._features: OrderedDict = OrderedDict()
        self._features_lock = threading.Lock()
        self.param.frame_a.bounds = (0, n - 1)
        self.param.frame_b.bounds = (0, n - 1)

    # -- construction -------------------------------------------------------
    @classmethod
    def from_source(cls, info: SourceInfo, *, camera: Camera | None = None, **kwargs) -> "Session":
        cam = camera or info.camera
        if cam is None:
            raise ValueError(f"no camera for {info.label}: give one (a camera.yaml or scene.yaml "
                             "beside the frames, or camera=...)")
        return cls(info.frames, cam, groundtruth=info.groundtruth, source_label=info.label,
                   scene=info.scene, **kwargs)

    @classmethod
    def from_path(cls, path, *, camera: Camera | None = None, **kwargs) -> "Session":
        """Frames from a simulator output folder, an image folder or a video."""
        return cls.from_source(open_source(path, camera=camera), camera=camera, **kwargs)

    @classmethod
    def from_preset(cls, name: str = "tiny", *, run: str = "study", size=(320, 240), seed: int = 0,
                    **kwargs) -> "Session":
        """A simulator preset rendered on demand (``tiny``, ``paper-site``, ``kidnap-site``)."""
        from kfcore import sim

        r = sim.simulate(name, run=run, size=size, seed=seed)
        return cls.from_source(source_from_run(r, label=f"preset {name} ({run})"), **kwargs)

    @classmethod
    def from_map(cls, map_path, *, frames_path=None, **kwargs) -> "Session":
        """A session on a map store: frames from ``frames_path`` or the map's source.

        When the map's source video is not reachable, the keyframe images are
        the frames.
        """
        kmap = engine.load_map(map_path)
        src = frames_path or (kmap.provenance or {}).get("source_path")
        info = None
        if src and Path(str(src)).exists():
            try:
                info = open_source(src, camera=kmap.camera)
            except (ValueError, FileNotFoundError):
                info = None
        if info is None:
            info = SourceInfo(frames=FrameStore.from_images(kmap.images,
                                                            label=f"keyframes of {map_path}"),
                              camera=kmap.camera, groundtruth=None, path=None,
                              label=f"keyframes of {map_path}")
        params = kwargs.pop("match_params", None)
        if params is None:
            from kfcore.mapping.localize import params_of_map

            params = params_of_map(kmap)
        return cls.from_source(info, camera=kmap.camera, map_path=str(map_path),
                               match_params=params, **kwargs)

    # -- frames and features -----------------------------------------------
    def frame(self, index: int) -> np.ndarray:
        """Frame ``index`` (gray uint8)."""
        return self.frames.read(index)

    def features(self, index: int, params=None):
        """Features of frame ``index`` for ``params`` (cached by the feature parameters)."""
        params = self.match_params if params is None else params
        key = (int(index), getattr(params, "feature_key", repr(params)))
        with self._features_lock:
            feats = self._features.get(key)
            if feats is not None:
                self._features.move_to_end(key)
                return feats
        feats = engine.compute_features(self.frame(index), params)
        with self._features_lock:
            self._features[key] = feats
            while len(self._features) > 400:
                self._features.popitem(last=False)
        return feats

    def match_frames(self, index_a: int, index_b: int, params=None):
        """:func:`kfcore.match` of two frames of the source, features cached."""
        params = self.match_params if params is None else params
        return engine.match(self.frame(index_a), self.frame(index_b), self.camera, params,
                            features_a=self.features(index_a, params),
                            features_b=self.features(index_b, params))

    def set_match_param(self, name: str, value) -> bool:
        """Change one matching parameter; an invalid value sets :attr:`message`.

        Returns True when the parameters changed.
        """
        try:
            new = engine.replace_params(self.match_params, **{name: value})
        except ValueError as exc:
            self.message = _message(exc)
            return False
        self.message = ""
        if new != self.match_params:
            self.match_params = new
            return True
        return False


# ---------------------------------------------------------------------------
# Pair inspector
# ---------------------------------------------------------------------------
class _BackgroundWork:
    """Long work of a state class in one daemon thread, with a cancel flag.

    Uses ``self._cancel`` (a :class:`threading.Event`, checked by the work) and
    ``self._thread``, which the class sets up in ``__init__``.
    """

    _join_timeout_s = 60.0

    def _start_thread(self, target, args, *, name: str, wait: bool) -> threading.Thread:
        self._thread = threading.Thread(target=target, args=args, daemon=True, name=name)
        self._thread.start()
        if wait:
            self._thread.join()
        return self._thread

    def cancel(self, *, wait: bool = True):
        """Stop the running work (what it finished so far is kept)."""
        self._cancel.set()
        t = self._thread
        if wait and t is not None and t.is_alive() and t is not threading.current_thread():
            t.join(timeout=self._join_timeout_s)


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
                self.param.update(message=_message(exc), result=None,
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


# ---------------------------------------------------------------------------
# Keyframe stepper
# ---------------------------------------------------------------------------
class StepperState(_BackgroundWork, param.Parameterized):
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
        from kfcore.mapping.keyframes import iter_windows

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
            self.message = _message(exc)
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
    def _run(self, on_done):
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
            self.message = _message(exc)
        finally:
            self.running = False
            if on_done is not None:
                on_done()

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
        return self._start_thread(self._run, (on_done,), name="kf-stepper-run", wait=wait)


# ---------------------------------------------------------------------------
# Maps
# ---------------------------------------------------------------------------
class MapState(_BackgroundWork, param.Parameterized):
    """The open map store; open / build / save as, never losing the open map.

    Every failure (bad path, foreign or corrupt store, build error) sets
    :attr:`message` and leaves :attr:`kmap` and :attr:`path` as they were.
    """

    path = param.String(default=None, allow_None=True, doc="Path of the open map store.")
    kmap = param.Parameter(default=None, doc="The open kfcore KeyframeMap.")
    message = param.String(default="", doc="Result of the last action (error or success).")
    ok = param.Boolean(default=True, doc="Whether the last action succeeded.")
    building = param.Boolean(default=False)
    progress = param.Number(default=0.0, bounds=(0.0, 1.0))
    version = param.Integer(default=0, doc="Bumped whenever a new map is open.")

    def __init__(self, session: Session | None = None, **params):
        super().__init__(**params)
        self.session = session
        self._mosaic = None
        self._cancel = threading.Event()
        self._thread: threading.Thread | None = None
        #: runs the end of a background build (opening the new map, which redraws the
        #: views): ``dispatcher(fn)``; at once by default, a served page passes its
        #: event loop (e.g. ``doc.add_next_tick_callback``)
        self.dispatcher = lambda fn: fn()
        if session is not None and session.map_path and self.kmap is None:
            self.open(session.map_path)

    def _fail(self, exc_or_text):
        text = exc_or_text if isinstance(exc_or_text, str) else _message(exc_or_text)
        self.param.update(message=text, ok=False)
        return False

    def _set_map(self, kmap, path):
        self._mosaic = None
        self.param.update(kmap=kmap, path=None if path is None else str(path),
                          version=self.version + 1)
        if self.session is not None:
            self.session.map_path = None if path is None else str(path)

    def open(self, path) -> bool:
        """Open ``path``; on failure keep the open map and set :attr:`message`."""
        if path is None or not str(path).strip():
            return self._fail("give the path of a map store (MAP.zarr)")
        p = Path(str(path).strip()).expanduser()
        try:
            kmap = engine.load_map(p)
        except Exception as exc:
            return self._fail(_cannot("open", p, exc))
        self._set_map(kmap, p)
        self.param.update(message=f"opened {p} ({len(kmap)} keyframes)", ok=True)
        return True

    def save_as(self, path, *, overwrite: bool = False) -> bool:
        """Save the open map to ``path`` (atomic, by kfcore.io.store) and make it the open one."""
        if self.kmap is None:
            return self._fail("no map is open")
        if path is None or not str(path).strip():
            return self._fail("give the path to save the map to (MAP.zarr)")
        p = Path(str(path).strip()).expanduser()
        if self.path is not None and p.resolve() == Path(self.path).resolve():
            return self._fail(f"{p} is the open map: it is already saved")
        try:
            engine.save_map(self.kmap, p, overwrite=overwrite)
        except Exception as exc:
            return self._fail(_cannot("save to", p, exc))
        self._set_map(self.kmap, p)
        self.param.update(message=f"saved as {p}", ok=True)
        return True

    def mosaic(self):
        """The ceiling mosaic of the open map (computed once per map), or None."""
        if self.kmap is None:
            return None
        if self._mosaic is None:
            self._mosaic = engine.make_mosaic(self.kmap)
        return self._mosaic

    # -- build in the background ---------------------------------------------
    def _build(self, source_path, out_path, camera, params, overwrite, on_done):
        try:
            from kfcore.io.frame_source import open_frames

            info = open_source(source_path, camera=camera)
            cam = camera or info.camera
            if cam is None:
                raise ValueError(f"no camera for {source_path}: put a camera.yaml or scene.yaml "
                                 "beside the frames")
            frames_path = info.frames_path
            source = open_frames(frames_path)

            def progress(done, total):
                self.progress = min(1.0, done / max(total, 1))

            origin = (0.0, 0.0, 0.0)
            gt = info.groundtruth
            if gt is not None and {"x", "y", "heading"} <= set(gt.columns) and len(gt):
                # first keyframe at the true start pose: map and ground truth share a frame
                origin = tuple(float(gt[c].iloc[0]) for c in ("x", "y", "heading"))
            kmap = engine.build_map(source, cam, params, progress=progress, cancel=self._cancel,
                                    origin=origin, source_path=frames_path)
            if self._cancel.is_set():
                raise Cancelled()
            engine.save_map(kmap, out_path, overwrite=overwrite)
            done = threading.Event()

            def finish():
                try:
                    self._set_map(kmap, out_path)
                    self.param.update(message=f"built {out_path} ({len(kmap)} keyframes)",
                                      ok=True, progress=1.0)
                finally:
                    done.set()

            self.dispatcher(finish)
            done.wait(timeout=60)
        except Cancelled:
            self._fail("build cancelled: the open map is unchanged")
        except KeyboardInterrupt:
            self._fail("build cancelled: the open map is unchanged")
        except Exception as exc:
            if self._cancel.is_set():
                self._fail("build cancelled: the open map is unchanged")
            else:
                self._fail(f"cannot build the map: {_message(exc)}")
        finally:
            self.building = False
            if on_done is not None:
                on_done()

    def build(self, source_path, out_path, *, camera: Camera | None = None, params=None,
              overwrite: bool = False, wait: bool = False, on_done=None) -> bool:
        """Build a map from frames in a background thread, save it, open it.

        Returns False (with :attr:`message`) when the inputs are refused at once.
        """
        if self.building:
            return self._fail("a build is already running")
        if not source_path or not str(source_path).strip():
            return self._fail("give the frames to build from (a folder or a video)")
        if not out_path or not str(out_path).strip():
            return self._fail("give where to save the new map (MAP.zarr)")
        src = Path(str(source_path).strip()).expanduser()
        out = Path(str(out_path).strip()).expanduser()
        if not src.exists():
            return self._fail(f"no such file or folder: {src}")
        if out.exists() and not overwrite:
            return self._fail(f"{out} exists: choose another name (or allow overwrite)")
        if self.path is not None and out.resolve() == Path(self.path).resolve():
            return self._fail(f"{out} is the open map: build to another path")
        if params is None and self.session is not None:
            params = self.session.match_params
        self._cancel.clear()
        self.param.update(building=True, progress=0.0, message=f"building {out} from {src}...",
                          ok=True)
        self._start_thread(self._build, (src, out, camera, params, overwrite, on_done),
                           name="kf-map-build", wait=wait)
        return True


# ---------------------------------------------------------------------------
# Annotations
# ---------------------------------------------------------------------------
class AnnotationState(param.Parameterized):
    """The annotations of the open map store, written item by item at once.

    Reads are snapshots (:attr:`labels`, :attr:`decisions`, :attr:`signs`,
    :attr:`notes`); :meth:`refresh` re-reads the store, so another browser
    session's work shows up. Each write goes straight to the store through
    :class:`kfcore.io.annotations.Annotations` (per-item nodes).
    """

    labels = param.Dict(default={}, doc="keyframe -> region name")
    decisions = param.Dict(default={}, doc="keyframe -> accepted (True) / rejected (False)")
    signs = param.List(default=[], doc="named ground-truth signs (dicts)")
    notes = param.List(default=[], doc="free-text notes (dicts)")
    message = param.String(default="")
    ok = param.Boolean(default=True)
    version = param.Integer(default=0, doc="Bumped on every refresh.")
    author = param.String(default="", doc="Recorded with every item written.")

    def __init__(self, maps: MapState, **params):
        super().__init__(**params)
        self.maps = maps
        self._ann = None
        self._bound_to = None
        maps.param.watch(lambda *e: self.refresh(), ["path", "version"])
        self.refresh()

    @property
    def store(self):
        """The kfcore Annotations object of the open map (None when no map)."""
        path = self.maps.path
        if path is None:
            return None
        if self._ann is None or self._bound_to != (path, self.author):
            self._ann = engine.Annotations(path, author=self.author or None)
            self._bound_to = (path, self.author)
        return self._ann

    def refresh(self):
        """Re-read every annotation from the store."""
        try:
            ann = self.store
            if ann is None:
                self.param.update(labels={}, decisions={}, signs=[], notes=[],
                                  version=self.version + 1)
                return
            self.param.update(labels=dict(ann.labels()), decisions=dict(ann.decisions()),
                              signs=list(ann.signs()), notes=list(ann.notes()),
                              version=self.version + 1)
        except Exception as exc:
            self.param.update(message=_message(exc), ok=False)

    def _write(self, what: str, fn, *args, **kwargs):
        ann = self.store
        if ann is None:
            self.param.update(message="open a map first", ok=False)
            return None
        try:
            out = fn(ann, *args, **kwargs)
        except Exception as exc:
            self.param.update(message=_message(exc), ok=False)
            return None
        self.param.update(message=what, ok=True)
        self.refresh()
        return out if out is not None else True

    def _call(self, name: str):
        def fn(ann, *args, **kwargs):
            return getattr(ann, name)(*args, **kwargs)
        return fn

    def set_label(self, keyframe: int, region: str):
        region = (region or "").strip()
        if not region:
            return self._write(f"label of keyframe {keyframe} cleared", self._call("clear_label"),
                               int(keyframe))
        return self._write(f"keyframe {keyframe} labelled {region!r}", self._call("set_label"),
                           int(keyframe), region)

    def set_decision(self, keyframe: int, accepted: bool):
        word = "accepted" if accepted else "rejected"
        return self._write(f"keyframe {keyframe} {word}", self._call("set_decision"),
                           int(keyframe), bool(accepted))

    def add_sign(self, name: str, *, keyframe=None, u=None, v=None, x=None, y=None):
        where = (f"on keyframe {keyframe} at ({u:.0f}, {v:.0f}) px" if keyframe is not None
                 and u is not None and v is not None else
                 f"at ({x:.2f}, {y:.2f}) m" if x is not None and y is not None else "")
        return self._write(f"sign {name!r} placed {where}".strip(), self._call("add_sign"), name,
                           keyframe=keyframe, u=u, v=v, x=x, y=y)

    def remove_sign(self, sign_id: str):
        return self._write(f"sign {sign_id} removed", self._call("remove_sign"), sign_id)

    def add_note(self, text: str, *, keyframe=None):
        return self._write("note added", self._call("add_note"), text, keyframe=keyframe)

    def remove_note(self, note_id: str):
        return self._write(f"note {note_id} removed", self._call("remove_note"), note_id)

    def export(self, path) -> Path | None:
        """Export to ``path`` (``.csv`` or ``.json``)."""
        p = Path(str(path)).expanduser()
        kind = p.suffix.lower()
        if kind not in (".csv", ".json"):
            self.param.update(message=f"export to a .csv or .json file, not {p.name!r}", ok=False)
            return None
        method = "export_csv" if kind == ".csv" else "export_json"
        out = self._write(f"exported to {p}", lambda ann: getattr(ann, method)(p))
        return p if out is not None else None


# ---------------------------------------------------------------------------
# Localization
# ---------------------------------------------------------------------------
class LocalizationState(_BackgroundWork, param.Parameterized):
    """Frames localized on the open map, and the similarity to every keyframe.

    Uses :class:`kfcore.mapping.localize.Localizer` (keyframe features computed once
    per map). :meth:`update_similarities` compares one frame with *every*
    keyframe (what localization sees, without the shortlist), so a wrong-room
    match is visible; :meth:`run` localizes a frame source in a background
    thread (:func:`kfcore.mapping.localize.localize_frames`, each frame independently)
    and, with ground truth, computes the position error of every frame.
    """

    frame = param.Integer(default=0, bounds=(0, None), doc="Frame whose similarities are shown.")
    similarities = param.Parameter(default=None, doc="(K,) S of `frame` against each keyframe.")
    best_keyframe = param.Integer(default=None, allow_None=True)
    nearest_keyframe = param.Integer(default=None, allow_None=True,
                                     doc="Keyframe nearest the frame's true position (with "
                                         "ground truth).")
    pose = param.Parameter(default=None, doc="Localized pose of `frame` (None: not localized).")
    true_pose = param.Parameter(default=None, doc="Ground-truth pose of `frame` (when known).")
    reason = param.String(default="", doc="Why `frame` is not localized.")
    trajectory = param.Parameter(default=None,
                                 doc="pandas.DataFrame, a row per frame: index, x, y, heading, "
                                     "localized, keyframe, similarity (+ true_x, true_y, "
                                     "error_m, region, kidnapped with ground truth)")
    running = param.Boolean(default=False)
    progress = param.Number(default=0.0, bounds=(0.0, 1.0))
    message = param.String(default="")
    min_similarity = param.Number(default=None, allow_None=True,
                                  doc="Threshold of 'not localized' (None: kfcore's default).")

    def __init__(self, session: Session, maps: MapState, *, frames: FrameStore | None = None,
                 groundtruth=None, **params):
        super().__init__(**params)
        self.session = session
        self.maps = maps
        #: the frames localized and compared (default: the session's)
        self.frames = session.frames if frames is None else frames
        #: their ground truth (pandas.DataFrame with index, x, y, ...) or None
        self.groundtruth = (session.groundtruth if frames is None else groundtruth)
        self._localizer = None
        self._cancel = threading.Event()
        self._thread = None
        #: how to run the refresh after a map / parameter change: ``scheduler(fn)``;
        #: calls at once by default (a view may defer it to its event loop)
        self.scheduler = lambda fn: fn()
        self.param.frame.bounds = (0, max(len(self.frames) - 1, 0))
        maps.param.watch(self._on_map, ["version"])
        session.param.watch(self._on_map, ["match_params"])
        self.param.watch(lambda *e: self.update_similarities(), ["frame"])
        self.param.watch(self._on_map, ["min_similarity"])
        self.update_similarities()

    def _on_map(self, *events):
        self._localizer = None
        self.trajectory = None
        self.scheduler(self.update_similarities)

    @property
    def localizer(self):
        """The :class:`kfcore.mapping.localize.Localizer` of the open map (built once per map)."""
        if self.maps.kmap is None:
            raise ValueError("open a map first")
        if self._localizer is None:
            from kfcore.mapping.localize import DEFAULT_MIN_SIMILARITY, Localizer

            thr = DEFAULT_MIN_SIMILARITY if self.min_similarity is None else self.min_similarity
            self._localizer = Localizer(self.maps.kmap, self.session.match_params,
                                        min_similarity=thr)
        return self._localizer

    def similarity_to_keyframes(self, frame_index: int):
        """The localization of one frame, compared with every keyframe (no shortlist)."""
        loc = self.localizer
        img = self.frames.read(frame_index)
        feats = (self.session.features(frame_index, loc.params)
                 if self.frames is self.session.frames else None)
        return loc.localize(img, frame_index=int(frame_index), shortlist=False, features=feats)

    def _true_pose(self, frame_index: int):
        gt = self.groundtruth
        if gt is None or not {"x", "y", "heading"} <= set(gt.columns):
            return None
        rows = gt[gt["index"] == frame_index] if "index" in gt.columns else gt.iloc[[frame_index]]
        if not len(rows):
            return None
        return rows[["x", "y", "heading"]].to_numpy(float)[0]

    def _nearest_keyframe(self, true_pose):
        kmap = self.maps.kmap
        if true_pose is None or kmap is None:
            return None
        return int(np.argmin(np.hypot(*(kmap.poses[:, :2] - true_pose[:2]).T)))

    def update_similarities(self):
        """Recompute :attr:`similarities` of :attr:`frame` (no map: cleared)."""
        if self.maps.kmap is None:
            self.param.update(similarities=None, best_keyframe=None, pose=None, reason="",
                              nearest_keyframe=None, true_pose=None)
            return
        try:
            res = self.similarity_to_keyframes(self.frame)
        except Exception as exc:
            self.param.update(similarities=None, best_keyframe=None, pose=None,
                              message=_message(exc))
            return
        truth = self._true_pose(self.frame)
        self.param.update(similarities=np.nan_to_num(res.similarities, nan=0.0),
                          best_keyframe=res.keyframe, pose=res.pose, reason=res.reason or "",
                          true_pose=truth, nearest_keyframe=self._nearest_keyframe(truth),
                          message="")

    # -- a whole run -------------------------------------------------------------
    def _table(self, run, groundtruth):
        import pandas as pd

        traj = pd.DataFrame({"index": run.frame_index, "x": run.poses[:, 0], "y": run.poses[:, 1],
                             "heading": run.poses[:, 2], "localized": run.localized,
                             "keyframe": run.keyframe, "similarity": run.similarity})
        if groundtruth is not None and {"x", "y"} <= set(groundtruth.columns):
            gt = groundtruth.copy()
            if "index" not in gt.columns:
                gt["index"] = np.arange(len(gt))
            keep = ["index", "x", "y"] + [c for c in ("region", "kidnapped") if c in gt.columns]
            gt = gt[keep].rename(columns={"x": "true_x", "y": "true_y"})
            traj = traj.merge(gt, on="index", how="left")
            traj["error_m"] = np.hypot(traj["x"] - traj["true_x"], traj["y"] - traj["true_y"])
        return traj

    def _run(self, frames, groundtruth, on_done):
        from kfcore.mapping.localize import localize_frames

        try:
            loc = self.localizer

            def source():
                for i in range(len(frames)):
                    yield i, frames.read(i)

            def progress(done, total):
                self.progress = min(1.0, done / max(len(frames), 1))

            run = localize_frames(loc, source(), progress=progress, cancel=self._cancel)
            if run.cancelled:
                raise Cancelled()
            traj = self._table(run, groundtruth)
            n_loc = int(traj["localized"].sum())
            msg = f"{n_loc} of {len(traj)} frames localized ({100 * n_loc / max(len(traj), 1):.1f} %)"
            if "error_m" in traj:
                err = traj.loc[traj["localized"], "error_m"].to_numpy(float)
                if len(err):
                    msg += f", position RMSE {float(np.sqrt(np.mean(err ** 2))):.3f} m"
            self.param.update(trajectory=traj, message=msg, progress=1.0)
        except Cancelled:
            self.message = "localization cancelled"
        except Exception as exc:
            self.message = _message(exc)
        finally:
            self.running = False
            if on_done is not None:
                on_done()

    def run(self, frames: FrameStore | None = None, *, groundtruth=None, wait: bool = False,
            on_done=None):
        """Localize every frame of ``frames`` (default: :attr:`frames`) in a thread."""
        if self.maps.kmap is None:
            self.message = "open a map first"
            return None
        if self.running:
            return self._thread
        frames = frames if frames is not None else self.frames
        gt = groundtruth if groundtruth is not None else (
            self.groundtruth if frames is self.frames else None)
        self._cancel.clear()
        self.param.update(running=True, progress=0.0, message="localizing...")
        return self._start_thread(self._run, (frames, gt, on_done), name="kf-localize",
                                  wait=wait)
