"""The in-memory keyframe map: what keyframe extraction and the global map produce.

A :class:`KeyframeMap` holds the keyframe images, their source frame indices,
their global poses (metres, radians), the map segment of each keyframe (a
break in the video starts a new segment), the quality of every link between
consecutive keyframes, the similarity curve of every extraction window, the
camera, all parameters and the provenance of the map. :mod:`kfcore.io.store`
writes it to a zarr 3 store and reads it back.

Contract checked by :meth:`KeyframeMap.validate`
--------------------------------------------------
- ``images`` is ``(K, H, W)`` uint8 with ``(H, W) == (camera.height, camera.width)``.
- ``frame_indices`` is ``(K,)`` int64, non-negative and strictly increasing
  within each session (a merged map's sessions each keep their own video's
  frame indices).
- ``sessions`` (when not ``None``) is ``(K,)`` int32, starting at 0 and never
  decreasing (a session left out of a merge leaves its number unused);
  ``session_info`` (when not empty) has one JSON record per session number.
- ``poses`` is ``(K, 3)`` float64, finite.
- ``segments`` is ``(K,)`` int32, starting at 0 and growing by 0 or 1 from one
  keyframe to the next.
- a verified chain link joins two keyframes of the same segment (anchors and
  closures may join segments an anchor put in one frame), with a finite relative pose,
  ``n_points >= 0``, finite non-negative ``residual_px`` and finite
  ``similarity``.
- a window refers to an existing keyframe, its ``frame_indices`` and
  ``similarity`` have one value per compared frame, ``s_max`` is finite and the
  ``chosen_frame`` (when not ``None``) is one of the compared frames.
- ``params`` and ``provenance`` are strict JSON (no NaN, string keys).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime, timezone
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from kfcore.camera import Camera, compose, relative
from kfcore.version import __version__

__all__ = [
    "SimilarityWindow",
    "MapLink",
    "Keyframe",
    "KeyframeMap",
    "make_provenance",
    "link_components",
    "WINDOW_REASONS",
    "LINK_KINDS",
    "synthetic_keyframe_map",
]

#: The kinds of link a map holds.
LINK_KINDS = ("chain", "closure", "anchor")

#: The reasons keyframe extraction gives for its choice (other strings are allowed).
WINDOW_REASONS = (
    "last >= 0.5 S_max after S_max",
    "window end",
    "break: S_max = 0",
    "end of video",
)


def _int_or_none(value, what: str):
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{what} must be an integer or None, got {value!r}")
    return int(value)


def _as_int(value, what: str) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{what} must be an integer, got {value!r}")
    return int(value)


def _as_float(value, what: str) -> float:
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{what} must be a number, got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number, got {value!r}") from None


@dataclass
class SimilarityWindow:
    """One step of keyframe extraction: a keyframe against the next frames.

    Parameters
    ----------
    keyframe : int
        Index (into the map's keyframes) of the keyframe the window starts from.
    frame_indices : numpy.ndarray, shape (n,)
        Source frame indices compared with the keyframe.
    similarity : numpy.ndarray, shape (n,)
        Similarity ``S`` (eq. 23) of each compared frame against the keyframe.
    s_max : float
        Largest similarity in the window (0 when nothing matched).
    chosen_frame : int or None
        Source frame index of the next keyframe; ``None`` at a break or at the
        end of the video.
    reason : str
        Why that frame was chosen, e.g. ``"last >= 0.5 S_max after S_max"``,
        ``"window end"``, ``"break: S_max = 0"``, ``"end of video"``.
    continuous : numpy.ndarray, shape (n,) bool, or None
        Whether each frame's fit continues the path from the keyframe
        (:mod:`kfcore.mapping.continuity`); the rule chose only among those.
        ``None``: not checked (a map made before the check, or with it off).
    check : str or None
        The verification decision of the window: ``"verified: ..."`` when the
        chosen frame is continuous with the frames it spans, otherwise what
        the check rejected (``None``: not checked).
    """

    keyframe: int
    frame_indices: np.ndarray
    similarity: np.ndarray
    s_max: float
    chosen_frame: int | None
    reason: str
    continuous: np.ndarray | None = None
    check: str | None = None

    def __post_init__(self):
        self.keyframe = _as_int(self.keyframe, "SimilarityWindow.keyframe")
        fi = np.asarray(self.frame_indices).reshape(-1)
        if fi.size == 0:
            fi = np.zeros(0, np.int64)
        elif fi.dtype.kind not in "iu":
            raise ValueError(f"SimilarityWindow.frame_indices must be integers, got {fi.dtype}")
        self.frame_indices = fi.astype(np.int64, copy=False)
        self.similarity = np.asarray(self.similarity, dtype=np.float64).reshape(-1)
        self.s_max = _as_float(self.s_max, "SimilarityWindow.s_max")
        self.chosen_frame = _int_or_none(self.chosen_frame, "SimilarityWindow.chosen_frame")
        if not isinstance(self.reason, str):
            raise ValueError(f"SimilarityWindow.reason must be a string, got {self.reason!r}")
        if self.continuous is not None:
            self.continuous = np.asarray(self.continuous, dtype=bool).reshape(-1)
        if self.check is not None and not isinstance(self.check, str):
            raise ValueError(f"SimilarityWindow.check must be a string or None, got {self.check!r}")


@dataclass
class MapLink:
    """Relative pose of keyframe ``dst`` in keyframe ``src``'s body frame.

    Parameters
    ----------
    src, dst : int
        Keyframe indices.
    relative_pose : numpy.ndarray, shape (3,)
        ``(dx, dy, dheading)`` in metres and radians, such that
        ``compose(poses[src], relative_pose) == poses[dst]``.
    n_points : int
        Ceiling points used by the rigid fit.
    residual_px : float
        RMS residual of the rigid fit, pixels.
    similarity : float
        Similarity ``S`` of the two keyframes.
    kind : str
        ``"chain"`` (consecutive keyframes, from extraction), ``"closure"``
        (a loop closure) or ``"anchor"`` (joins a segment to an earlier one).
    verified : bool
        The link passed its checks and constrains the poses; a link that did
        not is kept in the map (``False``) with ``note`` saying why, and is
        not used.
    note : str or None
        How it was verified, or why it was rejected.
    """

    src: int
    dst: int
    relative_pose: np.ndarray
    n_points: int
    residual_px: float
    similarity: float
    kind: str | None = None
    verified: bool = True
    note: str | None = None

    def __post_init__(self):
        self.src = _as_int(self.src, "MapLink.src")
        self.dst = _as_int(self.dst, "MapLink.dst")
        self.relative_pose = np.asarray(self.relative_pose, dtype=np.float64)
        self.n_points = _as_int(self.n_points, "MapLink.n_points")
        self.residual_px = _as_float(self.residual_px, "MapLink.residual_px")
        self.similarity = _as_float(self.similarity, "MapLink.similarity")
        if self.kind is None:
            self.kind = "chain" if self.dst == self.src + 1 else "closure"
        if self.kind not in LINK_KINDS:
            raise ValueError(f"MapLink.kind must be one of {LINK_KINDS}, got {self.kind!r}")
        if not isinstance(self.verified, (bool, np.bool_)):
            raise ValueError(f"MapLink.verified must be True or False, got {self.verified!r}")
        self.verified = bool(self.verified)
        if self.note is not None and not isinstance(self.note, str):
            raise ValueError(f"MapLink.note must be a string or None, got {self.note!r}")


@dataclass(frozen=True)
class Keyframe:
    """One keyframe of a map (a view into :class:`KeyframeMap`'s arrays)."""

    index: int
    image: np.ndarray
    frame_index: int
    pose: np.ndarray
    segment: int


def make_provenance(source_path, *, source_sha256: str | None, command: str | None = None,
                    software_version: str | None = None, created: str | None = None,
                    **extra: Any) -> dict:
    """The provenance dictionary of a map.

    Parameters
    ----------
    source_path : str or os.PathLike
        Video file or image folder the map was built from (stored as given, resolved).
    source_sha256 : str or None
        :meth:`kfcore.io.frame_source.FrameSource.sha256` of the source.
    command : str, optional
        The command line or call that built the map.
    software_version : str, optional
        Defaults to ``kfcore.__version__``.
    created : str, optional
        ISO 8601 UTC time; defaults to now.
    **extra
        Further JSON-able fields.

    Returns
    -------
    dict
        ``source_path``, ``source_sha256``, ``software``, ``software_version``,
        ``created``, ``command`` and the extra fields.
    """
    if software_version is None:
        software_version = __version__
    prov = {
        "source_path": str(Path(source_path).resolve()) if source_path is not None else None,
        "source_sha256": source_sha256,
        "software": "kfmap",
        "software_version": software_version,
        "created": created or datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "command": command,
    }
    prov.update(extra)
    return prov


def link_components(n_keyframes: int, links) -> np.ndarray:
    """Connected component of every keyframe through ``links`` (``src``/``dst`` pairs).

    Returns
    -------
    numpy.ndarray, (n_keyframes,) int64
        The smallest keyframe index of each keyframe's component: keyframes
        ``a`` and ``b`` are joined exactly when their labels are equal, and
        ``labels == labels[0]`` are the keyframes joined to the first.
    """
    parent = list(range(int(n_keyframes)))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for link in links:
        ra, rb = find(int(link.src)), find(int(link.dst))
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    return np.array([find(a) for a in range(int(n_keyframes))], np.int64)


def _check_json(value, what: str) -> None:
    if not isinstance(value, dict):
        raise ValueError(f"{what} must be a dict, got {type(value).__name__}")
    try:
        text = json.dumps(value, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} is not plain JSON ({exc}); use str/int/float/bool/list/dict "
                         "values, string keys and no NaN or infinity") from None
    if json.loads(text) != value:
        raise ValueError(f"{what} does not survive a JSON round trip (non-string keys or tuples?); "
                         "use string keys and lists")


@dataclass
class KeyframeMap:
    """A keyframe map: keyframes, global poses, links, extraction windows.

    Parameters
    ----------
    camera : kfcore.camera.Camera
        The camera of the keyframe images.
    images : numpy.ndarray, shape (K, H, W), uint8
        Gray keyframe images.
    frame_indices : numpy.ndarray, shape (K,), int64
        Source frame index of each keyframe.
    poses : numpy.ndarray, shape (K, 3), float64
        Global ``(x, y, heading)`` of each keyframe, metres and radians.
    segments : numpy.ndarray, shape (K,), int32
        Map segment of each keyframe (a break starts a new one).
    links : list of MapLink
        Relative poses between keyframes with their quality.
    windows : list of SimilarityWindow
        Every keyframe-extraction window.
    params : dict
        All parameters (matching and keyframe), plain JSON.
    provenance : dict
        Source path and sha256, software version, creation time, command
        (see :func:`make_provenance`), plain JSON.
    covariances : numpy.ndarray, shape (K, 3, 3), float64, or None
        Covariance of each keyframe pose (x, y, heading; m^2, rad^2) from the
        pose graph, relative to the first keyframe of its segment's anchor
        (:mod:`kfcore.mapping.pose_graph`); ``None``: not known (maps made
        before it was computed).
    sessions : numpy.ndarray, shape (K,), int32, or None
        Session of each keyframe: the index of the source map (robot, day) it
        came from in a merged map (:mod:`kfcore.mapping.merge`); ``None``: one
        session (every keyframe in session 0).
    session_info : list of dict
        One plain-JSON record per session (source map, its provenance, how it
        was placed); empty for a map of one video.
    """

    camera: Camera
    images: np.ndarray
    frame_indices: np.ndarray
    poses: np.ndarray
    segments: np.ndarray
    links: list[MapLink] = field(default_factory=list)
    windows: list[SimilarityWindow] = field(default_factory=list)
    params: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    covariances: np.ndarray | None = None
    sessions: np.ndarray | None = None
    session_info: list = field(default_factory=list)

    def __post_init__(self):
        self.images = np.asarray(self.images)
        self.frame_indices = np.asarray(self.frame_indices)
        if self.frame_indices.dtype.kind in "iu":
            self.frame_indices = self.frame_indices.astype(np.int64, copy=False)
        self.poses = np.asarray(self.poses)
        if self.poses.dtype.kind in "fiu":
            self.poses = self.poses.astype(np.float64, copy=False)
        self.segments = np.asarray(self.segments)
        if self.segments.dtype.kind in "iu":
            self.segments = self.segments.astype(np.int32, copy=False)
        self.links = list(self.links)
        self.windows = list(self.windows)
        if self.covariances is not None:
            self.covariances = np.asarray(self.covariances, dtype=np.float64)
        if self.sessions is not None:
            self.sessions = np.asarray(self.sessions)
            if self.sessions.dtype.kind in "iu":
                self.sessions = self.sessions.astype(np.int32, copy=False)
        self.session_info = list(self.session_info)

    # -- convenience ------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.images.shape[0]) if self.images.ndim else 0

    @property
    def session_of_keyframe(self) -> np.ndarray:
        """``(K,)`` int32: the session of each keyframe (all 0 for a map of one video)."""
        if self.sessions is None:
            return np.zeros(len(self), np.int32)
        return self.sessions

    @property
    def n_sessions(self) -> int:
        """Number of sessions (source maps) in the map; 1 for a map of one video."""
        used = int(self.session_of_keyframe.max()) + 1 if len(self) else 1
        return max(used, len(self.session_info))

    @property
    def n_segments(self) -> int:
        """Number of map segments (1 + number of breaks)."""
        return int(np.unique(self.segments).size)

    def keyframe(self, i: int) -> Keyframe:
        """Keyframe ``i`` (negative indices count from the end)."""
        n = len(self)
        i = _as_int(i, "keyframe index")
        if not -n <= i < n:
            raise IndexError(f"keyframe {i} out of range: the map has {n} keyframes")
        i %= n
        return Keyframe(index=i, image=self.images[i], frame_index=int(self.frame_indices[i]),
                        pose=self.poses[i], segment=int(self.segments[i]))

    # -- checks -------------------------------------------------------------------
    def validate(self) -> "KeyframeMap":
        """Check every array and record against the others.

        Returns
        -------
        KeyframeMap
            ``self``, so ``kmap.validate()`` can be chained.

        Raises
        ------
        ValueError
            Naming the first inconsistency found.
        """
        if not isinstance(self.camera, Camera):
            raise ValueError(f"camera must be a kfcore.camera.Camera, got {type(self.camera).__name__}")
        img = self.images
        if img.ndim != 3:
            raise ValueError(f"images must be (K, H, W) gray, got shape {img.shape}")
        if img.dtype != np.uint8:
            raise ValueError(f"images must be uint8, got {img.dtype}")
        k, h, w = img.shape
        if k == 0:
            raise ValueError("the map has no keyframes (images is empty)")
        self.camera.check_frame_size(w, h, name="each keyframe image")
        fi = self.frame_indices
        if fi.shape != (k,) or fi.dtype.kind not in "iu":
            raise ValueError(f"frame_indices must be ({k},) integers, got shape {fi.shape} {fi.dtype}")
        if (fi < 0).any():
            raise ValueError(f"frame_indices must be non-negative, keyframe {int(np.argmax(fi < 0))} "
                             f"has {int(fi[fi < 0][0])}")
        ses = self.sessions
        if ses is not None:
            if ses.shape != (k,) or ses.dtype.kind not in "iu":
                raise ValueError(f"sessions must be ({k},) integers, got shape {ses.shape} "
                                 f"{ses.dtype}")
            if int(ses[0]) != 0:
                raise ValueError(f"sessions must start at 0, got {int(ses[0])}")
            if k > 1 and (np.diff(ses) < 0).any():
                bad = int(np.argmax(np.diff(ses) < 0)) + 1
                raise ValueError(f"sessions must not decrease: keyframe {bad} has "
                                 f"session {int(ses[bad])} after {int(ses[bad - 1])}")
        new_session = np.zeros(max(k - 1, 0), bool) if ses is None else np.diff(ses) != 0
        if k > 1 and ((np.diff(fi) <= 0) & ~new_session).any():
            bad = int(np.argmax((np.diff(fi) <= 0) & ~new_session)) + 1
            raise ValueError(f"frame_indices must be strictly increasing: keyframe {bad} has frame "
                             f"{int(fi[bad])} after {int(fi[bad - 1])}")
        if self.session_info:
            n_ses = 1 if ses is None else int(ses.max()) + 1
            if len(self.session_info) < n_ses:
                raise ValueError(f"session_info has {len(self.session_info)} records for "
                                 f"{n_ses} session(s)")
            for j, record in enumerate(self.session_info):
                _check_json(record, f"session_info[{j}]")
        p = self.poses
        if p.shape != (k, 3) or p.dtype.kind != "f":
            raise ValueError(f"poses must be ({k}, 3) floats, got shape {p.shape} {p.dtype}")
        if not np.isfinite(p).all():
            raise ValueError(f"poses of keyframe {int(np.argmax(~np.isfinite(p).all(1)))} "
                             "are not finite")
        s = self.segments
        if s.shape != (k,) or s.dtype.kind not in "iu":
            raise ValueError(f"segments must be ({k},) integers, got shape {s.shape} {s.dtype}")
        if int(s[0]) != 0:
            raise ValueError(f"segments must start at 0, got {int(s[0])}")
        if k > 1 and not np.isin(np.diff(s), (0, 1)).all():
            bad = int(np.argmax(~np.isin(np.diff(s), (0, 1)))) + 1
            raise ValueError(f"segments must grow by 0 or 1 per keyframe: keyframe {bad} has "
                             f"segment {int(s[bad])} after {int(s[bad - 1])}")
        for j, link in enumerate(self.links):
            if not isinstance(link, MapLink):
                raise ValueError(f"links[{j}] is a {type(link).__name__}, not a MapLink")
            for end in ("src", "dst"):
                idx = getattr(link, end)
                if not 0 <= idx < k:
                    raise ValueError(f"links[{j}].{end} = {idx} is not a keyframe (0..{k - 1})")
            if link.src == link.dst:
                raise ValueError(f"links[{j}] joins keyframe {link.src} to itself")
            if s[link.src] != s[link.dst] and link.verified and link.kind == "chain":
                raise ValueError(f"links[{j}] joins keyframes {link.src} and {link.dst} of "
                                 f"different segments ({int(s[link.src])} and {int(s[link.dst])})")
            if link.relative_pose.shape != (3,) or not np.isfinite(link.relative_pose).all():
                raise ValueError(f"links[{j}].relative_pose must be 3 finite numbers, got "
                                 f"{link.relative_pose!r}")
            if link.n_points < 0:
                raise ValueError(f"links[{j}].n_points must be >= 0, got {link.n_points}")
            if not (math.isfinite(link.residual_px) and link.residual_px >= 0):
                raise ValueError(f"links[{j}].residual_px must be finite and >= 0, "
                                 f"got {link.residual_px}")
            if not math.isfinite(link.similarity):
                raise ValueError(f"links[{j}].similarity must be finite, got {link.similarity}")
        for j, win in enumerate(self.windows):
            if not isinstance(win, SimilarityWindow):
                raise ValueError(f"windows[{j}] is a {type(win).__name__}, not a SimilarityWindow")
            if not 0 <= win.keyframe < k:
                raise ValueError(f"windows[{j}].keyframe = {win.keyframe} is not a keyframe "
                                 f"(0..{k - 1})")
            if win.frame_indices.shape != win.similarity.shape:
                raise ValueError(f"windows[{j}] has {win.frame_indices.size} frame indices but "
                                 f"{win.similarity.size} similarities")
            if not np.isfinite(win.similarity).all():
                raise ValueError(f"windows[{j}].similarity has non-finite values")
            if not math.isfinite(win.s_max):
                raise ValueError(f"windows[{j}].s_max must be finite, got {win.s_max}")
            if win.chosen_frame is not None and win.chosen_frame not in set(win.frame_indices.tolist()):
                raise ValueError(f"windows[{j}].chosen_frame = {win.chosen_frame} is not one of the "
                                 "frames the window compared")
        for j, win in enumerate(self.windows):
            if win.continuous is not None and win.continuous.shape != win.similarity.shape:
                raise ValueError(f"windows[{j}].continuous has {win.continuous.size} values for "
                                 f"{win.similarity.size} frames")
        cov = self.covariances
        if cov is not None:
            if cov.shape != (k, 3, 3):
                raise ValueError(f"covariances must be ({k}, 3, 3), got shape {cov.shape}")
            finite = np.isfinite(cov).all(axis=(1, 2))
            diag = np.diagonal(cov, axis1=1, axis2=2)
            if (diag[finite] < 0).any():
                raise ValueError("covariances have a negative variance at keyframe "
                                 f"{int(np.flatnonzero(finite & (diag < 0).any(1))[0])}")
        _check_json(self.params, "params")
        _check_json(self.provenance, "provenance")
        return self

    # -- what the map's links say --------------------------------------------------
    @property
    def used_links(self) -> list:
        """The links that constrain the poses (``verified``)."""
        return [link for link in self.links if link.verified]

    @property
    def rejected_links(self) -> list:
        """The links kept for the record but not used (not ``verified``)."""
        return [link for link in self.links if not link.verified]


def synthetic_keyframe_map(n_keyframes: int = 12, *, camera: Camera | None = None,
                           n_segments: int = 1, window: int = 25, seed: int = 0) -> KeyframeMap:
    """A random but fully consistent map, for tests and for drawing before a real map exists.

    Keyframe images are random texture, poses a random walk; links carry the
    exact relative poses of consecutive keyframes of a segment (so
    ``compose(poses[src], link.relative_pose) == poses[dst]``), and every
    keyframe has a window whose chosen frame is the next keyframe (a break
    window with ``S = 0`` ends each segment but the last, an
    ``"end of video"`` window ends the map).

    Parameters
    ----------
    n_keyframes : int
        Number of keyframes ``K >= 1``.
    camera : Camera, optional
        Defaults to ``Camera.from_fov(64, 48)``.
    n_segments : int
        Number of map segments, ``1 <= n_segments <= K``.
    window : int
        Frames per extraction window.
    seed : int
        Random seed.
    """
    if not isinstance(n_keyframes, int) or n_keyframes < 1:
        raise ValueError(f"n_keyframes must be a positive integer, got {n_keyframes!r}")
    if not isinstance(n_segments, int) or not 1 <= n_segments <= n_keyframes:
        raise ValueError(f"n_segments must be between 1 and n_keyframes, got {n_segments!r}")
    if not isinstance(window, int) or window < 2:
        raise ValueError(f"window must be an integer >= 2, got {window!r}")
    camera = camera or Camera.from_fov(64, 48)
    rng = np.random.default_rng(seed)
    k = n_keyframes
    images = rng.integers(0, 256, (k, camera.height, camera.width), dtype=np.uint8)
    starts = np.sort(rng.choice(np.arange(1, k), size=n_segments - 1, replace=False)) \
        if n_segments > 1 else np.zeros(0, int)
    segments = np.zeros(k, np.int32)
    for s in starts:
        segments[s:] += 1
    gaps = rng.integers(2, window + 1, size=k)
    frame_indices = np.concatenate([[0], np.cumsum(gaps[:-1])]).astype(np.int64)
    steps = np.column_stack([rng.uniform(0.2, 1.0, k), rng.uniform(-0.3, 0.3, k),
                             rng.uniform(-0.5, 0.5, k)])
    poses = np.zeros((k, 3))
    poses[0] = [0.0, 0.0, rng.uniform(-np.pi, np.pi)]
    links, windows = [], []
    for i in range(1, k):
        if segments[i] != segments[i - 1]:
            poses[i] = [rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-np.pi, np.pi)]
        else:
            poses[i] = compose(poses[i - 1], steps[i])
    for i in range(k):
        start = int(frame_indices[i]) + 1
        if i == k - 1:
            frames = np.arange(start, start + int(rng.integers(0, window)))
            sim = rng.uniform(0, 50, frames.size)
            windows.append(SimilarityWindow(i, frames, sim, float(sim.max()) if sim.size else 0.0,
                                            None, "end of video"))
            continue
        frames = np.arange(start, start + window)
        if segments[i + 1] != segments[i]:
            windows.append(SimilarityWindow(i, frames, np.zeros(window), 0.0, None,
                                            "break: S_max = 0"))
            continue
        sim = np.sort(rng.uniform(0, 100, window))[::-1].copy()
        chosen = int(frame_indices[i + 1])
        reason = "window end" if chosen == frames[-1] else "last >= 0.5 S_max after S_max"
        windows.append(SimilarityWindow(i, frames, sim, float(sim.max()), chosen, reason))
        links.append(MapLink(i, i + 1, relative(poses[i], poses[i + 1]),
                             n_points=int(rng.integers(3, 200)),
                             residual_px=float(rng.uniform(0, 2)),
                             similarity=float(sim[chosen - start])))
    params = {"window": window, "ratio": 0.5, "features": "orb", "seed": seed}
    provenance = make_provenance(None, source_sha256=None, command="synthetic_keyframe_map",
                                 created="2026-01-01T00:00:00+00:00")
    return KeyframeMap(camera=camera, images=images, frame_indices=frame_indices, poses=poses,
                       segments=segments, links=links, windows=windows, params=params,
                       provenance=provenance)
