"""State of localization on the open map: a frame against every keyframe, a whole run (no Panel)."""

from __future__ import annotations

import threading

import numpy as np
import param

from kfcore import Cancelled, Localizer, localize_frames, track_frames
from kfcore.io import frame_timestamps, has_places, load_places
from kfcore.mapping import DEFAULT_MIN_SIMILARITY, PlaceGraph
from workbench.frames import FrameStore
from workbench.state.background import BackgroundWork
from workbench.state.localization_table import frame_evidence, run_table, status_counts
from workbench.state.maps import MapState
from workbench.state.messages import error_message
from workbench.state.session import Session

__all__ = ["LocalizationState"]


class LocalizationState(BackgroundWork, param.Parameterized):
    """Frames localized on the open map, and the similarity to every keyframe.

    Uses :class:`kfcore.mapping.localize.Localizer` (keyframe features computed once
    per map). :meth:`update_similarities` compares one frame with *every*
    keyframe (what localization sees, without the shortlist), so a wrong-room
    match is visible; :meth:`run` localizes a frame source in a background
    thread (:func:`kfcore.mapping.localize_run.localize_frames`, each frame independently)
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
                                 doc="pandas.DataFrame, a row per frame (workbench.state."
                                     "localization_table.run_table): index, x, y, heading, "
                                     "localized, status, keyframe, similarity, runner_up, ... "
                                     "(+ true_x, true_y, error_m, region, kidnapped with "
                                     "ground truth)")
    chosen = param.Integer(default=None, allow_None=True,
                           doc="Frame of the run whose evidence is shown (best and runner-up "
                               "keyframe); None: no run yet.")
    track = param.Boolean(default=False,
                          doc="Localize the run by tracking pose hypotheses over the frames in "
                              "order (kfcore.track_frames: the path tells identical places "
                              "apart) instead of each frame alone (kfcore.localize_frames).")
    #: frames per second assumed for tracking when the frames come without timestamps
    #: (as ``kf localize --fps``)
    DEFAULT_FPS = 3.0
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
        #: the frames of the last finished run (their images are shown with its evidence)
        self.run_frames = self.frames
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
        self.param.update(trajectory=None, chosen=None)
        self.scheduler(self.update_similarities)

    @property
    def localizer(self):
        """The :class:`kfcore.mapping.localize.Localizer` of the open map (built once per map)."""
        if self.maps.kmap is None:
            raise ValueError("open a map first")
        if self._localizer is None:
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
                              message=error_message(exc))
            return
        truth = self._true_pose(self.frame)
        self.param.update(similarities=np.nan_to_num(res.similarities, nan=0.0),
                          best_keyframe=res.keyframe, pose=res.pose, reason=res.reason or "",
                          true_pose=truth, nearest_keyframe=self._nearest_keyframe(truth),
                          message="")

    # -- a whole run -------------------------------------------------------------
    def _table(self, run, groundtruth):
        return run_table(run, groundtruth)

    @property
    def evidence(self):
        """The :class:`workbench.state.localization_table.FrameEvidence` of :attr:`chosen`
        (None without a run)."""
        if self.trajectory is None or self.chosen is None:
            return None
        return frame_evidence(self.trajectory, self.chosen)

    def choose(self, frame_index: int) -> bool:
        """Show the evidence of frame ``frame_index`` of the run; a frame not in it sets
        :attr:`message` and keeps the choice. True when chosen."""
        try:
            frame_evidence(self.trajectory, frame_index)
        except ValueError as exc:
            self.message = error_message(exc)
            return False
        self.chosen = int(frame_index)
        return True

    def _stored_places(self):
        """The open map's stored place graph (``kf places --write``) when it fits the map,
        else None: tracking then follows the place graph, as ``kf localize --track`` does."""
        path, kmap = self.maps.path, self.maps.kmap
        if path is None or kmap is None or not has_places(path):
            return None
        try:
            graph = PlaceGraph.from_record(load_places(path))
            graph.check_map(kmap)
        except (OSError, ValueError):
            return None         # kf info / kf places report a bad group; tracking goes on
        return graph

    def _timestamps(self, groundtruth):
        """Seconds per frame index for tracking: the frames table's ``timestamp`` column,
        else ``index / DEFAULT_FPS`` (the tracker's gates grow with time)."""
        if groundtruth is not None and "timestamp" in groundtruth.columns:
            return frame_timestamps(groundtruth)
        fps = self.DEFAULT_FPS
        return lambda i: i / fps

    def _run(self, frames, groundtruth):
        try:
            loc = self.localizer

            def source():
                for i in range(len(frames)):
                    yield i, frames.read(i)

            def progress(done, total):
                self.progress = min(1.0, done / max(len(frames), 1))

            if self.track:
                run = track_frames(loc, source(), timestamps=self._timestamps(groundtruth),
                                   places=self._stored_places(), progress=progress,
                                   cancel=self._cancel)
            else:
                run = localize_frames(loc, source(), progress=progress, cancel=self._cancel)
            if run.cancelled:
                raise Cancelled()
            traj = self._table(run, groundtruth)
            n_loc = int(traj["localized"].sum())
            msg = (("tracked: " if self.track else "")
                   + f"{n_loc} of {len(traj)} frames localized "
                     f"({100 * n_loc / max(len(traj), 1):.1f} %)")
            counts = status_counts(traj)
            msg += (f", {counts['ambiguous']} ambiguous, {counts['not_localized']} not "
                    "localized")
            if "error_m" in traj:
                err = traj.loc[traj["localized"], "error_m"].to_numpy(float)
                if len(err):
                    msg += f", position RMSE {float(np.sqrt(np.mean(err ** 2))):.3f} m"
            first = int(traj["index"].iloc[0]) if len(traj) else None
            self.run_frames = frames
            self.param.update(trajectory=traj, chosen=first, message=msg, progress=1.0)
        except Cancelled:
            self.message = "localization cancelled"
        except Exception as exc:
            self.message = error_message(exc)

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
        return self._start_thread(self._run, (frames, gt), name="kf-localize", wait=wait,
                                  on_done=on_done)
