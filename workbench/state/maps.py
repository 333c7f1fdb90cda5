"""State of the open map store: open, save as and build (in a thread) (no Panel here).

A served page sets :attr:`MapState.root`: every path it names (open, save as,
build from, build to) is then confined to that folder by
:func:`workbench.state.paths.confine`; a notebook leaves it None (its user is
the user of the files).
"""

from __future__ import annotations

from pathlib import Path
import threading

import param

from kfcore import Camera, Cancelled, build_map, load_map, make_mosaic, open_frames, save_map
from kfcore.io import rectified_frames
from workbench.frames import open_source
from workbench.state.background import BackgroundWork
from workbench.state.messages import cannot_message, error_message
from workbench.state.paths import confine
from workbench.state.session import Session

__all__ = ["MapState"]


class MapState(BackgroundWork, param.Parameterized):
    """The open map store; open / build / save as, never losing the open map.

    Every failure (bad path, foreign or corrupt store, build error) sets
    :attr:`message` and leaves :attr:`kmap` and :attr:`path` as they were.
    With :attr:`root` set, a path outside that folder is refused (the same
    message whether or not it exists); the session's own map (chosen by
    whoever started the server) opens wherever it is.
    """

    path = param.String(default=None, allow_None=True, doc="Path of the open map store.")
    kmap = param.Parameter(default=None, doc="The open kfcore KeyframeMap.")
    message = param.String(default="", doc="Result of the last action (error or success).")
    ok = param.Boolean(default=True, doc="Whether the last action succeeded.")
    building = param.Boolean(default=False)
    progress = param.Number(default=0.0, bounds=(0.0, 1.0))
    version = param.Integer(default=0, doc="Bumped whenever a new map is open.")
    root = param.String(default=None, allow_None=True, constant=True,
                        doc="Folder every path given to open / save as / build must be in "
                            "(None: anywhere).")

    def __init__(self, session: Session | None = None, **params):
        """The map of ``session`` (its ``map_path`` is opened), or no map without a session."""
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
            self._open(Path(str(session.map_path)).expanduser())

    def _path(self, text, what: str) -> Path | None:
        """The path ``text`` names (confined to :attr:`root` when set); None after a message."""
        text = str(text).strip()
        if self.root is None:
            return Path(text).expanduser()
        try:
            return confine(self.root, text)
        except ValueError as exc:
            self._fail(cannot_message(what, text, exc))
            return None

    def _fail(self, exc_or_text):
        text = exc_or_text if isinstance(exc_or_text, str) else error_message(exc_or_text)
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
        p = self._path(path, "open")
        return False if p is None else self._open(p)

    def _open(self, p: Path) -> bool:
        try:
            kmap = load_map(p)
        except Exception as exc:
            return self._fail(cannot_message("open", p, exc))
        self._set_map(kmap, p)
        self.param.update(message=f"opened {p} ({len(kmap)} keyframes)", ok=True)
        return True

    def save_as(self, path, *, overwrite: bool = False) -> bool:
        """Save the open map to ``path`` (atomic, by kfcore.io.store) and make it the open one."""
        if self.kmap is None:
            return self._fail("no map is open")
        if path is None or not str(path).strip():
            return self._fail("give the path to save the map to (MAP.zarr)")
        p = self._path(path, "save to")
        if p is None:
            return False
        if self.path is not None and p.resolve() == Path(self.path).resolve():
            return self._fail(f"{p} is the open map: it is already saved")
        try:
            save_map(self.kmap, p, overwrite=overwrite)
        except Exception as exc:
            return self._fail(cannot_message("save to", p, exc))
        self._set_map(self.kmap, p)
        self.param.update(message=f"saved as {p}", ok=True)
        return True

    def mosaic(self):
        """The ceiling mosaic of the open map (computed once per map), or None."""
        if self.kmap is None:
            return None
        if self._mosaic is None:
            self._mosaic = make_mosaic(self.kmap)
        return self._mosaic

    # -- build in the background ---------------------------------------------
    def _build(self, source_path, out_path, camera, params, overwrite):
        try:
            info = open_source(source_path, camera=camera)
            cam = camera or info.camera
            if cam is None:
                raise ValueError(f"no camera for {source_path}: put a camera.yaml or scene.yaml "
                                 "beside the frames")
            frames_path = info.frames_path
            source = rectified_frames(open_frames(frames_path), cam)   # level for optics

            def progress(done, total):
                self.progress = min(1.0, done / max(total, 1))

            origin = (0.0, 0.0, 0.0)
            gt = info.groundtruth
            if gt is not None and {"x", "y", "heading"} <= set(gt.columns) and len(gt):
                # first keyframe at the true start pose: map and ground truth share a frame
                origin = tuple(float(gt[c].iloc[0]) for c in ("x", "y", "heading"))
            kmap = build_map(source, cam, params, progress=progress, cancel=self._cancel,
                             origin=origin, source_path=frames_path)
            if self._cancel.is_set():
                raise Cancelled()
            save_map(kmap, out_path, overwrite=overwrite)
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
                self._fail(f"cannot build the map: {error_message(exc)}")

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
        src = self._path(source_path, "build from")
        out = None if src is None else self._path(out_path, "build")
        if src is None or out is None:
            return False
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
        self._start_thread(self._build, (src, out, camera, params, overwrite),
                           name="kf-map-build", wait=wait, busy="building", on_done=on_done)
        return True
