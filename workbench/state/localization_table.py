"""The table of a localization run (a row per frame: status, evidence, error) and one frame's evidence.

:func:`run_table` turns a :class:`kfcore.mapping.LocalizationRun` into the
``pandas.DataFrame`` the views draw; :func:`frame_evidence` reads one row of it
back as a :class:`FrameEvidence` (the best and the runner-up keyframe, their
``S``, the ratio, the status line). No Panel here.

Runs made before the frame status existed (``run.status`` None) get a status
from ``localized`` alone, so old and new runs show the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
import pandas as pd

from kfcore.mapping import AMBIGUOUS, LOCALIZED, NOT_LOCALIZED

__all__ = ["STATUS_ORDER", "STATUS_LABELS", "run_table", "complete_table", "FrameEvidence",
           "frame_evidence", "status_counts", "nearest_frame"]

#: The statuses in the order the legend lists them.
STATUS_ORDER = (LOCALIZED, AMBIGUOUS, NOT_LOCALIZED)
#: What the page calls each status.
STATUS_LABELS = {LOCALIZED: "localized", AMBIGUOUS: "ambiguous", NOT_LOCALIZED: "not localized"}


def _column(run, name, n, fill, dtype=float):
    values = getattr(run, name, None)
    if values is None:
        return np.full(n, fill, dtype=dtype)
    return np.asarray(values, dtype=dtype).reshape(n)


def run_table(run, groundtruth=None) -> pd.DataFrame:
    """A row per frame of ``run``: pose, status, evidence (and error with ground truth).

    Parameters
    ----------
    run : kfcore.mapping.LocalizationRun
        The localization (of :func:`kfcore.localize_frames` or tracking).
    groundtruth : pandas.DataFrame, optional
        True poses (``index``, ``x``, ``y``, ... ; ``region``, ``kidnapped`` when known).

    Returns
    -------
    pandas.DataFrame
        ``index, x, y, heading`` (the pose: NaN unless localized), ``localized``,
        ``status``, ``keyframe``, ``similarity``, ``guess_x, guess_y, guess_heading``
        (the best keyframe's placement, also for ambiguous frames), ``runner_up``
        (-1: none), ``runner_up_similarity``, ``similarity_ratio``,
        ``n_ceiling_points``, ``sigma_x_m``, ``sigma_y_m``, ``reason``, and
        ``plot_x, plot_y`` (where the frame is drawn: its pose, its guess when
        ambiguous, its true position when not localized, else NaN). With ground
        truth also ``true_x, true_y, error_m`` (localized frames) and
        ``guess_error_m`` (the guess's error), ``region`` and ``kidnapped``.
    """
    n = len(run.frame_index)
    localized = np.asarray(run.localized, bool).reshape(n)
    status = (np.asarray(run.status, dtype=object).reshape(n) if getattr(run, "status", None)
              is not None else np.where(localized, LOCALIZED, NOT_LOCALIZED).astype(object))
    poses = np.asarray(run.poses, float).reshape(n, 3)
    guess = getattr(run, "guess_poses", None)
    guess = poses.copy() if guess is None else np.asarray(guess, float).reshape(n, 3)
    cov = getattr(run, "covariance", None)
    cov = np.full((n, 3, 3), np.nan) if cov is None else np.asarray(cov, float).reshape(n, 3, 3)
    reasons = list(getattr(run, "reasons", None) or [None] * n)
    traj = pd.DataFrame({
        "index": np.asarray(run.frame_index, np.int64), "x": poses[:, 0], "y": poses[:, 1],
        "heading": poses[:, 2], "localized": localized, "status": status,
        "keyframe": np.asarray(run.keyframe, np.int64), "similarity": np.asarray(run.similarity,
                                                                                 float),
        "guess_x": guess[:, 0], "guess_y": guess[:, 1], "guess_heading": guess[:, 2],
        "runner_up": _column(run, "runner_up", n, -1, np.int64),
        "runner_up_similarity": _column(run, "runner_up_similarity", n, 0.0),
        "similarity_ratio": _column(run, "similarity_ratio", n, 0.0),
        "n_ceiling_points": _column(run, "n_ceiling_points", n, 0, np.int64),
        "sigma_x_m": np.sqrt(np.abs(cov[:, 0, 0])), "sigma_y_m": np.sqrt(np.abs(cov[:, 1, 1])),
        "reason": [r or "" for r in reasons]})
    if groundtruth is not None and {"x", "y"} <= set(groundtruth.columns):
        gt = groundtruth.copy()
        if "index" not in gt.columns:
            gt["index"] = np.arange(len(gt))
        keep = ["index", "x", "y"] + [c for c in ("region", "kidnapped") if c in gt.columns]
        gt = gt[keep].rename(columns={"x": "true_x", "y": "true_y"})
        traj = traj.merge(gt, on="index", how="left")
        traj["error_m"] = np.hypot(traj["x"] - traj["true_x"], traj["y"] - traj["true_y"])
        traj["guess_error_m"] = np.hypot(traj["guess_x"] - traj["true_x"],
                                         traj["guess_y"] - traj["true_y"])
    amb = (traj["status"] == AMBIGUOUS).to_numpy()
    px = np.where(localized, traj["x"], np.where(amb, traj["guess_x"], np.nan))
    py = np.where(localized, traj["y"], np.where(amb, traj["guess_y"], np.nan))
    if "true_x" in traj:
        lost = ~localized & ~amb
        px = np.where(lost, traj["true_x"], px)
        py = np.where(lost, traj["true_y"], py)
    traj["plot_x"], traj["plot_y"] = px.astype(float), py.astype(float)
    return traj


def complete_table(table: pd.DataFrame) -> pd.DataFrame:
    """A trajectory table with every column of :func:`run_table` (a copy when one was
    missing): a table made before the frame status (``index, x, y, localized, keyframe,
    similarity`` ...) gets its status from ``localized``, its guess from its pose, no
    runner-up and its drawing place."""
    need = {"status", "guess_x", "guess_y", "guess_heading", "runner_up", "runner_up_similarity",
            "similarity_ratio", "n_ceiling_points", "sigma_x_m", "sigma_y_m", "reason",
            "plot_x", "plot_y", "index", "keyframe", "similarity", "heading"}
    if need <= set(table.columns):
        return table
    t = table.copy()
    n = len(t)
    localized = (t["localized"].astype(bool).to_numpy() if "localized" in t
                 else np.isfinite(t["x"].to_numpy(float)))
    t["localized"] = localized
    defaults = {"index": np.arange(n), "heading": np.full(n, np.nan), "keyframe": -1,
                "similarity": np.nan, "runner_up": -1, "runner_up_similarity": 0.0,
                "similarity_ratio": 0.0, "n_ceiling_points": 0, "sigma_x_m": np.nan,
                "sigma_y_m": np.nan, "reason": ""}
    for name, value in defaults.items():
        if name not in t:
            t[name] = value
    if "status" not in t:
        t["status"] = np.where(localized, LOCALIZED, NOT_LOCALIZED).astype(object)
    for g, src in (("guess_x", "x"), ("guess_y", "y"), ("guess_heading", "heading")):
        if g not in t:
            t[g] = t[src]
    if "plot_x" not in t or "plot_y" not in t:
        amb = (t["status"] == AMBIGUOUS).to_numpy()
        px = np.where(localized, t["x"], np.where(amb, t["guess_x"], np.nan))
        py = np.where(localized, t["y"], np.where(amb, t["guess_y"], np.nan))
        if "true_x" in t:
            lost = ~localized & ~amb
            px, py = np.where(lost, t["true_x"], px), np.where(lost, t["true_y"], py)
        t["plot_x"], t["plot_y"] = px.astype(float), py.astype(float)
    if "error_m" in t and "guess_error_m" not in t:
        t["guess_error_m"] = t["error_m"]
    return t


def nearest_frame(table: pd.DataFrame, x: float, y: float, *, max_m: float = 1.0):
    """The frame drawn nearest ``(x, y)`` (m) in a :func:`run_table` table, or None when
    none is within ``max_m``."""
    if table is None or not len(table):
        return None
    table = complete_table(table)
    d = np.hypot(table["plot_x"].to_numpy(float) - x, table["plot_y"].to_numpy(float) - y)
    if not np.isfinite(d).any():
        return None
    j = int(np.nanargmin(d))
    return int(table["index"].iloc[j]) if d[j] <= max_m else None


def status_counts(table: pd.DataFrame) -> dict:
    """``{status: number of frames}`` for the three statuses (0 when absent)."""
    if table is None or "status" not in table:
        return {s: 0 for s in STATUS_ORDER}
    counts = table["status"].value_counts()
    return {s: int(counts.get(s, 0)) for s in STATUS_ORDER}


def _finite_or_none(*values):
    vals = [float(v) for v in values]
    return np.array(vals) if all(math.isfinite(v) for v in vals) else None


@dataclass(frozen=True)
class FrameEvidence:
    """What localization says about one frame (a row of :func:`run_table`).

    Attributes
    ----------
    row, frame_index : int
        Row of the table and source frame index.
    status : str
        ``localized`` / ``ambiguous`` / ``not_localized``.
    keyframe : int or None
        The best keyframe (None: nothing matched).
    similarity : float
        Its ``S``.
    runner_up : int or None
        The best keyframe placing the frame elsewhere (None: none matched).
    runner_up_similarity, ratio : float
        Its ``S`` and that over the best ``S``.
    pose, guess_pose : numpy.ndarray or None
        The pose (localized frames) and the best keyframe's placement.
    error_m : float or None
        Distance of the pose (or, when ambiguous, of the guess) to the truth.
    sigma_m : float or None
        The larger position standard deviation of the guess (m).
    n_ceiling_points : int
    reason : str
        Why the frame is not localized (empty when it is).
    """

    row: int
    frame_index: int
    status: str
    keyframe: int | None
    similarity: float
    runner_up: int | None
    runner_up_similarity: float
    ratio: float
    pose: np.ndarray | None
    guess_pose: np.ndarray | None
    error_m: float | None
    sigma_m: float | None
    n_ceiling_points: int
    reason: str

    @property
    def label(self) -> str:
        """The status as the page says it."""
        return STATUS_LABELS.get(self.status, str(self.status))

    def status_line(self) -> str:
        """One line of plain text: the status, where, and on what evidence."""
        head = f"frame {self.frame_index}: {self.label}"
        where = self.pose if self.pose is not None else self.guess_pose
        parts = [head]
        if where is not None:
            what = "at" if self.status == LOCALIZED else "best guess"
            parts.append(f"{what} x = {where[0]:.2f} m, y = {where[1]:.2f} m, heading "
                         f"{math.degrees(where[2]):.1f} deg"
                         + ("" if self.sigma_m is None else f" (sigma {self.sigma_m:.3f} m)"))
        if self.keyframe is not None:
            parts.append(f"best keyframe {self.keyframe} S = {self.similarity:.1f}")
        if self.runner_up is not None:
            parts.append(f"runner-up keyframe {self.runner_up} S = "
                         f"{self.runner_up_similarity:.1f} (ratio {self.ratio:.2f})")
        else:
            parts.append("no runner-up at another place")
        if self.error_m is not None:
            parts.append(f"error {self.error_m:.2f} m")
        if self.status != LOCALIZED and self.reason:
            parts.append(self.reason)
        return "; ".join(parts)


def frame_evidence(table: pd.DataFrame, frame_index: int) -> FrameEvidence:
    """The evidence of frame ``frame_index`` in a :func:`run_table` table.

    Raises
    ------
    ValueError
        When the frame is not in the table.
    """
    if table is None or not len(table):
        raise ValueError("no localization run yet: localize the frames first")
    table = complete_table(table)
    rows = np.flatnonzero(table["index"].to_numpy() == int(frame_index))
    if not rows.size:
        raise ValueError(f"frame {frame_index} is not in the localization run (frames "
                         f"{int(table['index'].min())}-{int(table['index'].max())})")
    j = int(rows[0])
    r = table.iloc[j]
    status = str(r["status"])
    kf = int(r["keyframe"])
    ru = int(r["runner_up"])
    pose = _finite_or_none(r["x"], r["y"], r["heading"]) if status == LOCALIZED else None
    guess = _finite_or_none(r["guess_x"], r["guess_y"], r["guess_heading"])
    err = None
    if "error_m" in table:
        e = float(r["error_m"]) if status == LOCALIZED else float(r["guess_error_m"])
        err = e if math.isfinite(e) else None
    sig = max(float(r["sigma_x_m"]), float(r["sigma_y_m"]))
    return FrameEvidence(
        row=j, frame_index=int(r["index"]), status=status, keyframe=None if kf < 0 else kf,
        similarity=float(r["similarity"]), runner_up=None if ru < 0 else ru,
        runner_up_similarity=float(r["runner_up_similarity"]),
        ratio=float(r["similarity_ratio"]), pose=pose, guess_pose=guess, error_m=err,
        sigma_m=sig if math.isfinite(sig) else None, n_ceiling_points=int(r["n_ceiling_points"]),
        reason=str(r["reason"]))
