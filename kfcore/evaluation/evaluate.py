"""Localization measured against ground truth: TUM files, RMSE, regions, kidnaps.

- TUM trajectories (``timestamp x y z qx qy qz qw``, one pose a line,
  ``#`` comments): :func:`read_tum`, :func:`write_tum`; the floor pose is
  ``(x, y, yaw)`` with ``z = 0`` and the yaw as a quaternion about ``+z``.
- Association by timestamp: every pose of the shorter trajectory is paired
  with the nearest timestamp of the other within ``max_diff`` seconds (the
  rule of ``evo``'s ``associate_trajectories``, default 0.01 s).
- Position error: the Euclidean distance between associated positions (no
  alignment: the map is anchored at the study run's starting pose); RMSE =
  ``sqrt(mean(e**2))``, the translation APE of ``evo_ape`` without ``--align``.
- Share localized: ground-truth frames (carried frames, ``kidnapped == 2``,
  excluded) that have an estimate. Always reported next to an error figure.
- Wrong room: a localized frame whose estimated position lies in another
  region (scene polygon) than its true one — or outside every region.
- Kidnap recovery: the first frame after each landing (``kidnapped == 1``)
  is localized within ``kidnap_tolerance`` metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from kfcore.io.inputs import read_frames_table
from kfcore.io.tum import Trajectory, read_tum

__all__ = [
    "associate",
    "Evaluation",
    "RegionStats",
    "evaluate",
    "evaluate_files",
    "read_frames_csv",
    "region_lookup",
]


def associate(t_a, t_b, *, max_diff: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Pair timestamps of two sorted sequences (nearest within ``max_diff``).

    Like ``evo.core.sync.associate_trajectories``: the shorter sequence is
    searched in the longer one, each of its stamps paired with the nearest
    stamp of the other (ties to the earlier one) when within ``max_diff``.

    Returns
    -------
    (ia, ib) : index arrays into ``t_a`` and ``t_b``.
    """
    t_a = np.asarray(t_a, dtype=np.float64)
    t_b = np.asarray(t_b, dtype=np.float64)
    # search the shorter in the longer; on equal lengths the second in the first,
    # as evo.core.sync.associate_trajectories does
    swap = t_a.size >= t_b.size
    short, long_ = (t_b, t_a) if swap else (t_a, t_b)
    if long_.size == 0 or short.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if (np.diff(long_) < 0).any():
        idx = np.array([int(np.argmin(np.abs(long_ - s))) for s in short], np.int64)
        ok = np.abs(long_[idx] - short) <= max_diff
        i_s, i_l = np.flatnonzero(ok), idx[ok]
    else:
        ins = np.clip(np.searchsorted(long_, short, side="right"), 0, long_.size - 1)
        up = long_[ins] - short
        lo = np.where(ins > 0, short - long_[np.maximum(ins - 1, 0)], np.inf)
        take_up = (up <= max_diff) & (up < lo)
        take_lo = ~take_up & (lo <= max_diff) & (lo <= up)
        inside = (short >= long_[0] - max_diff) & (short <= long_[-1] + max_diff)
        keep = (take_up | take_lo) & inside
        i_s = np.flatnonzero(keep)
        i_l = np.where(take_up, ins, ins - 1)[keep].astype(np.int64)
    return (i_l, i_s) if swap else (i_s, i_l)


def read_frames_csv(path):
    """The simulator's ``frames.csv`` (index, timestamp, x, y, heading, region, kidnapped).

    Read by :func:`kfcore.io.inputs.read_frames_table` (which needs ``timestamp``
    and ``region`` here); a missing ``kidnapped`` column is all zeros.
    """
    df = read_frames_table(path, required=("timestamp", "region"))
    if "kidnapped" not in df.columns:
        df["kidnapped"] = 0
    return df


def region_lookup(scene) -> Callable[[np.ndarray], np.ndarray]:
    """``f(xy (N, 2)) -> (N,)`` region names ("" outside) from a simulator scene."""
    names = np.array([s.name for s in scene.spaces] + [""], dtype=object)

    def f(xy):
        idx = np.asarray(scene.region_of(np.asarray(xy, dtype=np.float64)))
        return names[np.where(idx < 0, len(names) - 1, idx)]

    return f


@dataclass
class RegionStats:
    """Figures of one region (or of all frames)."""

    region: str
    n_frames: int
    n_localized: int
    rmse: float
    mean: float
    median: float
    max: float
    n_wrong_room: int | None

    @property
    def share_localized(self) -> float:
        return self.n_localized / self.n_frames if self.n_frames else float("nan")

    def as_dict(self) -> dict:
        return {"region": self.region, "frames": self.n_frames, "localized": self.n_localized,
                "share_localized": self.share_localized, "rmse_m": self.rmse,
                "mean_m": self.mean, "median_m": self.median, "max_m": self.max,
                "wrong_room": self.n_wrong_room}


@dataclass
class Evaluation:
    """Localization measured against ground truth.

    Attributes
    ----------
    overall : RegionStats
    regions : list of RegionStats
        Per true region (empty without region information).
    gt_index, est_index : (M,) int64
        Associated pairs (indices into the ground truth and the estimate).
    errors : (M,) float64
        Position error of each pair, metres.
    heading_errors : (M,) float64
        Absolute heading error, radians.
    true_region, est_region : (M,) object or None
    wrong_room : (M,) bool or None
    kidnaps : list of dict
        One per landing: timestamp, localized, error (m), recovered.
    n_gt : int
        Ground-truth frames that should be localized.
    kidnap_tolerance : float
    """

    overall: RegionStats
    regions: list[RegionStats]
    gt_index: np.ndarray
    est_index: np.ndarray
    errors: np.ndarray
    heading_errors: np.ndarray
    true_region: np.ndarray | None
    est_region: np.ndarray | None
    wrong_room: np.ndarray | None
    kidnaps: list = field(default_factory=list)
    n_gt: int = 0
    kidnap_tolerance: float = 0.5

    @property
    def rmse(self) -> float:
        return self.overall.rmse

    @property
    def share_localized(self) -> float:
        return self.overall.share_localized

    @property
    def n_wrong_room(self) -> int | None:
        return self.overall.n_wrong_room

    @property
    def kidnaps_recovered(self) -> int:
        return sum(1 for k in self.kidnaps if k["recovered"])

    def as_dict(self) -> dict:
        return {"overall": self.overall.as_dict(),
                "regions": [r.as_dict() for r in self.regions],
                "kidnaps": self.kidnaps, "kidnaps_recovered": self.kidnaps_recovered,
                "n_kidnaps": len(self.kidnaps), "kidnap_tolerance_m": self.kidnap_tolerance}

    def table(self) -> str:
        """The per-region table as aligned text."""
        head = f"{'region':<14}{'frames':>7}{'localized':>11}{'RMSE m':>9}{'median m':>10}" \
               f"{'max m':>8}{'wrong room':>12}"
        lines = [head]
        for r in self.regions + [self.overall]:
            wr = "-" if r.n_wrong_room is None else str(r.n_wrong_room)
            lines.append(f"{r.region:<14}{r.n_frames:>7}{100 * r.share_localized:>10.1f}%"
                         f"{r.rmse:>9.3f}{r.median:>10.3f}{r.max:>8.3f}{wr:>12}")
        if self.kidnaps:
            lines.append(f"kidnaps recovered on the first frame after landing (within "
                         f"{self.kidnap_tolerance:g} m): {self.kidnaps_recovered}/{len(self.kidnaps)}")
        return "\n".join(lines)


def _check_one_pose_per_timestamp(estimate: Trajectory, what: str = "the estimate") -> None:
    """Refuse an estimate with two poses at one timestamp (each would count against the truth)."""
    stamps = np.asarray(estimate.timestamps, dtype=np.float64)
    order = np.argsort(stamps, kind="stable")
    same = np.flatnonzero(np.diff(stamps[order]) == 0)
    if same.size:
        first, second = sorted(int(i) for i in order[[same[0], same[0] + 1]])
        raise ValueError(f"{what} has {same.size} duplicated timestamp(s), e.g. "
                         f"{stamps[first]:.6f} s at poses {first + 1} and {second + 1}: an "
                         "estimate has one pose per timestamp")


def _stats(name, n_frames, err, wrong):
    if err.size:
        rmse = float(np.sqrt(np.mean(err ** 2)))
        mean, med, mx = float(err.mean()), float(np.median(err)), float(err.max())
    else:
        rmse = mean = med = mx = float("nan")
    return RegionStats(region=name, n_frames=int(n_frames), n_localized=int(err.size), rmse=rmse,
                       mean=mean, median=med, max=mx,
                       n_wrong_room=None if wrong is None else int(wrong.sum()))


def evaluate(estimate: Trajectory, groundtruth: Trajectory, *, frames=None,
             region_of: Callable | None = None, max_diff: float = 0.01,
             kidnap_tolerance: float = 0.5) -> Evaluation:
    """Measure an estimated trajectory against ground truth.

    Parameters
    ----------
    estimate : Trajectory
        Localized frames only (not-localized frames are absent).
    groundtruth : Trajectory
        Every frame.
    frames : pandas.DataFrame, optional
        The simulator's ``frames.csv``: true region and kidnap flag per
        timestamp (associated with the ground truth by timestamp).
    region_of : callable, optional
        ``f(xy) -> names`` (see :func:`region_lookup`): enables wrong-room counts.
    max_diff : float
        Association tolerance, seconds.
    kidnap_tolerance : float
        Largest error (m) of a recovered kidnap.

    Returns
    -------
    Evaluation

    Raises
    ------
    ValueError
        An empty ground truth, or an estimate with two poses at one timestamp.
    """
    if len(groundtruth) == 0:
        raise ValueError("the ground truth has no poses")
    _check_one_pose_per_timestamp(estimate)
    n_gt_all = len(groundtruth)
    true_region_gt = None
    kidnap_flag = np.zeros(n_gt_all, np.int64)
    if frames is not None:
        ig, ifr = associate(groundtruth.timestamps, frames["timestamp"].to_numpy(float),
                            max_diff=max_diff)
        true_region_gt = np.full(n_gt_all, "", dtype=object)
        true_region_gt[ig] = frames["region"].astype(str).to_numpy()[ifr]
        kidnap_flag[ig] = frames["kidnapped"].to_numpy(np.int64)[ifr]
    counted = kidnap_flag != 2            # carried frames are not to be localized
    ie, ig = associate(estimate.timestamps, groundtruth.timestamps, max_diff=max_diff)
    keep = counted[ig]
    ie, ig = ie[keep], ig[keep]
    d = estimate.xy[ie] - groundtruth.xy[ig]
    err = np.hypot(d[:, 0], d[:, 1])
    herr = np.abs((estimate.poses[ie, 2] - groundtruth.poses[ig, 2] + np.pi) % (2 * np.pi) - np.pi)
    est_region = wrong = true_region = None
    if true_region_gt is not None:
        true_region = true_region_gt[ig]
    elif region_of is not None:
        true_region = np.asarray(region_of(groundtruth.xy[ig]), dtype=object)
    if region_of is not None and true_region is not None:
        est_region = np.asarray(region_of(estimate.xy[ie]), dtype=object)
        wrong = est_region != true_region
    n_gt = int(counted.sum())
    overall = _stats("all", n_gt, err, wrong)
    regions = []
    if true_region is not None:
        all_true = true_region_gt if true_region_gt is not None else \
            np.asarray(region_of(groundtruth.xy), dtype=object)
        for name in sorted({str(r) for r in all_true[counted]}):
            m = true_region == name
            n = int(((all_true == name) & counted).sum())
            regions.append(_stats(name or "(outside)", n, err[m],
                                  None if wrong is None else wrong[m]))
    kidnaps = []
    pos_of_gt = {int(g): j for j, g in enumerate(ig)}
    for g in np.flatnonzero(kidnap_flag == 1):
        j = pos_of_gt.get(int(g))
        e = float(err[j]) if j is not None else None
        kidnaps.append({"timestamp": float(groundtruth.timestamps[g]), "gt_index": int(g),
                        "localized": j is not None, "error_m": e,
                        "recovered": e is not None and e <= kidnap_tolerance})
    return Evaluation(overall=overall, regions=regions, gt_index=ig, est_index=ie, errors=err,
                      heading_errors=herr, true_region=true_region, est_region=est_region,
                      wrong_room=wrong, kidnaps=kidnaps, n_gt=n_gt,
                      kidnap_tolerance=float(kidnap_tolerance))


def evaluate_files(estimate_path, groundtruth_path, *, frames_path=None, scene=None,
                   max_diff: float = 0.01, kidnap_tolerance: float = 0.5) -> Evaluation:
    """:func:`evaluate` on files: a TUM estimate, TUM ground truth, optional frames.csv / scene."""
    est = read_tum(estimate_path)
    _check_one_pose_per_timestamp(est, str(estimate_path))
    gt = read_tum(groundtruth_path)
    frames = read_frames_csv(frames_path) if frames_path is not None else None
    region_of = region_lookup(scene) if scene is not None else None
    return evaluate(est, gt, frames=frames, region_of=region_of, max_diff=max_diff,
                    kidnap_tolerance=kidnap_tolerance)
