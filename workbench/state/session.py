"""The workbench session: what the user works on (no Panel here).

One :class:`Session` holds the frames (a video, an image folder, or a
simulator preset), the camera, the matching parameters, the open map store
and the current frames A and B. The state of each view hangs off a session
(:mod:`workbench.state`). Usable headless: set a parameter or call a method,
then read the state.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
import threading

import numpy as np
import param

from kfcore import Camera, MatchParams, compute_features, load_map, match
from kfcore.mapping import params_of_map
from kfcore.sim import simulate
from workbench.frames import FrameStore, SourceInfo, open_source, source_from_run
from workbench.state.messages import error_message

__all__ = ["Session"]


class Session(param.Parameterized):
    """What the user works on: frames, camera, matching parameters, open map.

    Build one with :meth:`from_path`, :meth:`from_preset`, :meth:`from_source`
    or :meth:`from_map`. Features are computed once per (frame, feature
    parameters) and cached.

    Parameters
    ----------
    frames : workbench.frames.FrameStore
        The frames.
    camera : kfcore.Camera
        Their camera, with the ceiling height.
    groundtruth : pandas.DataFrame, optional
        True poses of the frames (index, x, y, heading, ...).
    source_label : str
        What the frames are (shown in the page).
    match_params : kfcore.MatchParams, optional
        Matching parameters (default ``MatchParams()``).
    map_path : str or Path, optional
        The open map store.
    scene : optional
        The simulator scene of the frames, when they are simulated.
    """

    source_label = param.String(default="", doc="What the frames are (path or preset).")
    camera = param.ClassSelector(class_=Camera, default=None, allow_None=True,
                                 doc="Camera of the frames (intrinsics and ceiling height).")
    match_params = param.ClassSelector(class_=MatchParams, default=None, allow_None=True,
                                       instantiate=False,
                                       doc="kfcore.MatchParams used everywhere.")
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
            raise ValueError("Session needs a kfcore.Camera (the frames' camera, with "
                             "the ceiling height)")
        mp = match_params if match_params is not None else MatchParams()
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
        """The frames, camera and ground truth of :func:`workbench.frames.open_source`'s result."""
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
        r = simulate(name, run=run, size=size, seed=seed)
        return cls.from_source(source_from_run(r, label=f"preset {name} ({run})"), **kwargs)

    @classmethod
    def from_map(cls, map_path, *, frames_path=None, **kwargs) -> "Session":
        """A session on a map store: frames from ``frames_path`` or the map's source.

        When the map's source video is not reachable, the keyframe images are
        the frames.
        """
        kmap = load_map(map_path)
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
        feats = compute_features(self.frame(index), params)
        with self._features_lock:
            self._features[key] = feats
            while len(self._features) > 400:
                self._features.popitem(last=False)
        return feats

    def match_frames(self, index_a: int, index_b: int, params=None):
        """:func:`kfcore.match` of two frames of the source, features cached."""
        params = self.match_params if params is None else params
        return match(self.frame(index_a), self.frame(index_b), self.camera, params,
                     features_a=self.features(index_a, params),
                     features_b=self.features(index_b, params))

    def set_match_param(self, name: str, value) -> bool:
        """Change one matching parameter; an invalid value sets :attr:`message`.

        The new parameters come from :meth:`kfcore.MatchParams.replace`, so
        MatchParams' own validation decides; a refused value (or an unknown
        name) keeps the parameters as they were.

        Returns
        -------
        bool
            True when the parameters changed.
        """
        try:
            new = self.match_params.replace(**{name: value})
        except ValueError as exc:
            self.message = error_message(exc)
            return False
        self.message = ""
        if new != self.match_params:
            self.match_params = new
            return True
        return False
