"""Room recognition: how often the place a frame is localized in is its true room.

The measure of seed 002 (Lee et al., section 4), made for a keyframe map:
every request image belongs to one learned scene; the recognition rate is the
share of requests whose winning scene is the true one, averaged over the
scenes. Here:

- a *scene* is a true region of the simulator (room or corridor, the
  ``region`` column of ``frames.csv``);
- a *place* of the map is named after a true region through its keyframes: the
  region most of its keyframes were taken in (:func:`place_regions`; a place
  found from the map's structure has no region name of its own, one from
  region labels has its label, but the same rule names both);
- a request is a frame of the localize run (carried frames of a kidnap,
  ``kidnapped == 2``, and frames outside every region are not counted); its
  reported place is the place of its best keyframe
  (:func:`kfcore.mapping.place_votes.places_of_run`), also for an ambiguous
  frame; a frame that is not localized reports no place and counts as not
  recognised (seed 002's voting always names a scene);
- ``rate`` is per region, averaged over the regions (seed 002's "average
  recognition rate"); ``frame_rate`` weighs every frame the same.

Reported beside it, to read the number: ``keyframe_rate`` (the best keyframe
itself was taken in the frame's true region: what any grouping of the
keyframes into places can at most reach), ``chance`` (always answering the
most common region) and the number of places and regions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kfcore.mapping.place_votes import places_of_run
from kfcore.mapping.places import PlaceGraph

__all__ = ["RoomRecognition", "keyframe_regions_from_frames", "place_regions",
           "room_recognition"]


def keyframe_regions_from_frames(frame_indices, frames) -> np.ndarray:
    """The true region of every keyframe: the ``region`` of its source frame in ``frames.csv``.

    Parameters
    ----------
    frame_indices : (K,) int array
        ``KeyframeMap.frame_indices``.
    frames : pandas.DataFrame
        The study run's ``frames.csv`` (columns ``index`` and ``region``).

    Raises
    ------
    ValueError
        A keyframe's source frame is not in the table (another run's table).
    """
    fi = np.asarray(frame_indices, np.int64).reshape(-1)
    if "index" not in frames.columns or "region" not in frames.columns:
        raise ValueError("the frames table needs the columns index and region (the study "
                         "run's frames.csv)")
    table = dict(zip(frames["index"].to_numpy(np.int64), frames["region"].astype(str)))
    missing = [int(i) for i in fi if int(i) not in table]
    if missing:
        raise ValueError(f"{len(missing)} keyframes' source frames are not in the frames table "
                         f"(first: frame {missing[0]}): is it the study run the map was built from?")
    return np.array([table[int(i)] for i in fi], dtype=object)


def place_regions(graph: PlaceGraph, keyframe_regions) -> list[str]:
    """The true region of every place: the region most of its keyframes were taken in.

    Ties go to the region name first in sorted order; a place whose keyframes
    are all outside every region is ``""``.
    """
    kr = np.asarray(keyframe_regions, dtype=object)
    if kr.shape != (graph.n_keyframes,):
        raise ValueError(f"keyframe_regions must have one region per keyframe "
                         f"({graph.n_keyframes}), got {kr.shape}")
    out = []
    for p in graph.places:
        names, counts = np.unique(np.array([str(r) for r in kr[p.keyframes]]), return_counts=True)
        inside = names != ""
        if not inside.any():
            out.append("")
            continue
        names, counts = names[inside], counts[inside]
        out.append(str(names[int(np.argmax(counts))]))
    return out


@dataclass
class RoomRecognition:
    """Room recognition of a localize run against the true regions.

    Attributes
    ----------
    rate : float
        Per-region share of counted frames whose reported place is their true
        region, averaged over the regions (seed 002's figure).
    frame_rate : float
        The same share over all counted frames.
    rate_given_place : float
        Over the frames that reported a place only.
    keyframe_rate : float
        Share of counted frames whose best keyframe was taken in their true
        region (the bound of any place grouping), frames without a keyframe wrong.
    chance : float
        Share of the most common true region (always answering it).
    n_frames, n_with_place, n_correct : int
    n_places, n_regions : int
    per_region : dict
        ``{region: {"frames": n, "correct": n, "rate": r}}``.
    mean_share_correct, mean_share_wrong : float
        Mean vote share of the reported place on right / wrong answers (NaN
        when there are none or no share was given).
    place_region : list of str
        The region each place is named after (:func:`place_regions`).
    true_region, reported_region : (M,) object arrays
        Of the counted frames (``""``: no place reported).
    share : (M,) float
        Vote share of the reported place (NaN: none).
    counted : (N,) bool
        Which frames of the run were counted.
    """

    rate: float
    frame_rate: float
    rate_given_place: float
    keyframe_rate: float
    chance: float
    n_frames: int
    n_with_place: int
    n_correct: int
    n_places: int
    n_regions: int
    per_region: dict
    mean_share_correct: float
    mean_share_wrong: float
    place_region: list
    true_region: np.ndarray = field(repr=False)
    reported_region: np.ndarray = field(repr=False)
    share: np.ndarray = field(repr=False)
    counted: np.ndarray = field(repr=False)

    def with_share(self, min_share: float) -> tuple[float, float]:
        """``(coverage, rate)``: the share of counted frames whose vote share is at least
        ``min_share``, and the share of those recognised (NaN when none)."""
        keep = np.isfinite(self.share) & (self.share >= min_share)
        coverage = float(keep.mean()) if keep.size else float("nan")
        rate = float((self.reported_region[keep] == self.true_region[keep]).mean()) \
            if keep.any() else float("nan")
        return coverage, rate

    def as_dict(self) -> dict:
        """The figures as plain JSON (no per-frame arrays); ``share_0.9`` is
        :meth:`with_share` ``(0.9)`` as ``{"coverage", "rate"}``."""
        keys = ("rate", "frame_rate", "rate_given_place", "keyframe_rate", "chance", "n_frames",
                "n_with_place", "n_correct", "n_places", "n_regions", "mean_share_correct",
                "mean_share_wrong")
        out = {k: (None if isinstance(getattr(self, k), float) and np.isnan(getattr(self, k))
                   else getattr(self, k)) for k in keys}
        coverage, rate = self.with_share(0.9)
        out["share_0.9"] = {"coverage": None if np.isnan(coverage) else coverage,
                            "rate": None if np.isnan(rate) else rate}
        out["per_region"] = self.per_region
        out["place_region"] = list(self.place_region)
        return out


def _mean(x) -> float:
    x = np.asarray(x, np.float64)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else float("nan")


def room_recognition(graph: PlaceGraph, keyframe_regions, keyframe, true_region, *,
                     similarities=None, status=None, kidnapped=None) -> RoomRecognition:
    """Room recognition of a localize run.

    Parameters
    ----------
    graph : PlaceGraph
        The places of the map the run localized against.
    keyframe_regions : (K,) str array
        True region of every keyframe (:func:`keyframe_regions_from_frames`).
    keyframe : (N,) int array
        Best keyframe of every frame (-1: none), ``LocalizationRun.keyframe``
        or the ``keyframe`` column of ``kf localize --csv``.
    true_region : (N,) str array
        True region of every frame (``frames.csv`` of the localize run).
    similarities : (N, K) array, optional
        ``LocalizationRun.similarities``, for the vote shares.
    status : (N,) str array, optional
        ``not_localized`` frames report no place.
    kidnapped : (N,) int array, optional
        ``frames.csv``'s column: carried frames (2) are not counted.

    Returns
    -------
    RoomRecognition
    """
    keyframe = np.asarray(keyframe).reshape(-1)
    n = keyframe.size
    true_region = np.array([str(r) for r in np.asarray(true_region, dtype=object).reshape(-1)],
                           dtype=object)
    if true_region.size != n:
        raise ValueError(f"true_region has {true_region.size} values but keyframe {n}")
    kr = np.array([str(r) for r in np.asarray(keyframe_regions, dtype=object)], dtype=object)
    sims = (np.full((n, graph.n_keyframes), np.nan) if similarities is None
            else np.asarray(similarities, np.float64))
    place, share = places_of_run(graph, sims, keyframe, status)
    if similarities is None:
        share = np.full(n, np.nan)
    names = np.array(place_regions(graph, kr) + [""], dtype=object)
    reported = names[np.where(place >= 0, place, len(names) - 1)]
    counted = true_region != ""
    if kidnapped is not None:
        kid = np.asarray(kidnapped).reshape(-1)
        if kid.size != n:
            raise ValueError(f"kidnapped has {kid.size} values but keyframe {n}")
        counted &= kid != 2
    tr, rep, sh = true_region[counted], reported[counted], share[counted]
    kf = keyframe[counted]
    correct = rep == tr
    kf_region = np.where(kf >= 0, kr[np.clip(kf, 0, None)], "")
    per_region = {}
    for r in sorted(set(tr)):
        m = tr == r
        per_region[r] = {"frames": int(m.sum()), "correct": int(correct[m].sum()),
                         "rate": float(correct[m].mean())}
    m_frames = int(counted.sum())
    with_place = rep != ""
    regions, counts = np.unique(np.array(list(tr), dtype=str), return_counts=True) \
        if m_frames else (np.zeros(0), np.zeros(0))
    return RoomRecognition(
        rate=float(np.mean([v["rate"] for v in per_region.values()])) if per_region else float("nan"),
        frame_rate=float(correct.mean()) if m_frames else float("nan"),
        rate_given_place=float(correct[with_place].mean()) if with_place.any() else float("nan"),
        keyframe_rate=float((kf_region == tr).mean()) if m_frames else float("nan"),
        chance=float(counts.max() / m_frames) if m_frames else float("nan"),
        n_frames=m_frames, n_with_place=int(with_place.sum()), n_correct=int(correct.sum()),
        n_places=len(graph), n_regions=int(regions.size), per_region=per_region,
        mean_share_correct=_mean(sh[correct]), mean_share_wrong=_mean(sh[~correct & with_place]),
        place_region=list(names[:-1]), true_region=tr, reported_region=rep, share=sh,
        counted=counted)
