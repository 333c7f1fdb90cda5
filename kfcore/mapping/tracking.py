"""Localizing a sequence by tracking pose hypotheses (``kf localize --track``).

Single-frame localization (:func:`kfcore.mapping.localize_run.localize_frames`)
cannot tell two identical rooms apart; the path can. :func:`track_frames`
follows a small set of pose *hypotheses* over the frames, in order (settings:
:class:`kfcore.mapping.params.TrackerParams`):

- **motion model**: constant pose, with a gate that grows with the time since
  the hypothesis was last placed (``step_m`` / ``step_deg`` per second, plus
  half the localizer's place separation for the placement noise);
- **places**: with the map's place graph (``places=``, ``kf places --write``),
  a hypothesis compares only keyframes of its own place or of a place joined
  to it, and a lost hypothesis is picked up only there: moves between rooms
  follow the graph (a kidnap elsewhere is found by the global search);
- **scoring**: each hypothesis matches the frame only against the
  ``candidates`` keyframes nearest to it (``Localizer.localize(candidates=)``,
  one subblock search, no search for another place: cheap); a placement
  inside its gate *explains* the frame. Each frame costs a hypothesis
  ``-log(S / S_best)`` (nothing when ``S`` reaches the localizer's
  ``ambiguity_ratio`` of the best: the same place twice), plus
  ``log(confident_points / n)`` for a placement on few ceiling points (weak
  evidence), at most ``miss_cost``, which a frame it does not explain costs.
  Hypotheses at the same place are merged (one track, its missed frames
  filled by the other), those whose summed cost falls ``prune_margin`` behind
  the best, whose costs run ``prune_margin`` above the lost state's (weak
  placements only) or that explain none of ``max_misses`` frames in a row are
  dropped; only a confident placement starts one;
- **global search** (the single-frame localizer over the whole map) on the
  first frame, on every frame no hypothesis explains or every hypothesis
  explains much worse than its last frames (``recheck_ratio``: a kidnap, a
  teleport; its placements start new hypotheses), and every ``global_every``
  frames (a place that looks as good as the tracked one starts a competitor,
  followed back over up to ``backtrack`` earlier frames: it may have been
  there all along). While no hypothesis is alive it runs on every
  ``lost_every``-th frame, on the vote shortlist only (no fall-back to every
  keyframe);
- **decision** (after the last frame): the cheapest path through the
  hypotheses and a "lost" state (``lost_cost`` per frame), where switching
  between them from a frame to the next ``dt`` seconds later costs
  ``-log(min(1, kidnap_rate * dt))`` (a pause in the frames makes a kidnap
  plausible). A frame gets the pose of the cheapest path through it when
  every path that places it elsewhere costs at least ``decide_margin`` more
  (min-sum forward-backward); otherwise it stays ambiguous (best guess kept),
  or not localized where that path is lost.

Ambiguous stretches are thus resolved after the fact, once the path decides:
an online user (one frame at a time) would see those frames as ambiguous until
then. A path of weak placements (a sequence from another building) or a lone
false match (two switches) loses to the lost state, so such a sequence ends
up ``not_localized``. Frames arrive in order and are processed in one process.
"""

from __future__ import annotations

from collections import deque
import copy
from dataclasses import dataclass, field, replace
import math
from typing import Callable

import numpy as np
from tqdm import tqdm

from kfcore.camera import wrap_angle
from kfcore.mapping.frames import (check_frames_rectified, iter_indexed_frames,
                                   single_threaded_opencv)
from kfcore.mapping.localization_evidence import (AMBIGUOUS, LOCALIZED, NOT_LOCALIZED,
                                                  different_place)
from kfcore.mapping.localize import FrameLocalization, Localizer
from kfcore.mapping.localize_run import LocalizationRun, run_from_localizations
from kfcore.mapping.params import TrackerParams
from kfcore.mapping.places import PlaceGraph
from kfcore.matching.features import compute_features

__all__ = ["Hypothesis", "track_frames"]

#: the "lost" state of the decision (no hypothesis holds)
_LOST = -1


@dataclass
class Hypothesis:
    """One pose hypothesis of the tracker.

    Attributes
    ----------
    id : int
    pose : numpy.ndarray, (3,)
        Its last placement ``(x, y, heading)``.
    covariance : numpy.ndarray or None
        That placement's covariance.
    last_time : float
        Timestamp of that placement.
    born, died : int
        Rows (positions in the sequence) of its first frame and of the frame
        it was dropped on (None while alive).
    merged_into : int or None
        The hypothesis it was merged into (same place).
    misses : int
        Frames in a row it did not explain.
    support : dict
        Row -> the :class:`FrameLocalization` that placed the frame inside its
        gate, with ``pose`` / ``guess_pose`` set to that placement (its history).
    costs : dict
        Row -> the cost of the frame for it (see the module docstring).
    score : float
        Its costs summed (what pruning compares).
    excess : float
        How far its costs ran above the lost state's, lately (a CUSUM: summed
        ``cost - lost_cost``, never below 0); dropped beyond ``prune_margin``.
    recent : collections.deque
        ``S`` of its last five placements.
    place : int or None
        Index (in the map's :class:`kfcore.mapping.places.PlaceGraph`) of the
        place of its last placement's keyframe; None without a place graph.
    """

    id: int
    pose: np.ndarray
    covariance: np.ndarray | None
    last_time: float
    born: int
    died: int | None = None
    merged_into: int | None = None
    misses: int = 0
    score: float = 0.0
    excess: float = 0.0
    recent: deque = field(default_factory=lambda: deque(maxlen=5))
    support: dict = field(default_factory=dict)
    costs: dict = field(default_factory=dict)
    place: int | None = None


def _timestamp_function(timestamps):
    if timestamps is None:
        return float
    if callable(timestamps):
        return lambda i: float(timestamps(int(i)))

    def lookup(i):
        try:
            return float(timestamps[int(i)])
        except (KeyError, IndexError):
            raise ValueError(f"the timestamps given do not cover frame {int(i)}") from None
    return lookup


class _Tracker:
    """The online part: hypotheses updated frame by frame (see the module docstring)."""

    def __init__(self, localizer: Localizer, settings: TrackerParams, places=None):
        self.loc = localizer
        # with a place graph, a hypothesis moves only to its own place or a joined one
        self.place_of_kf = None if places is None else np.asarray(places.place_of_keyframe,
                                                                   np.int64)
        self.reachable = None if places is None else places.adjacency()
        # the per-hypothesis comparisons need the best keyframe near it only: one subblock
        # search, no search for another place (the hypotheses are the other places)
        self.near_loc = copy.copy(localizer)
        self.near_loc.settings = localizer.settings.replace(max_searches=1, ambiguity_ratio=None)
        self.s = settings
        self.ls = localizer.settings
        self.ratio = self.ls.ambiguity_ratio if self.ls.ambiguity_ratio is not None else 1.0
        self.sep = dict(separation_m=self.ls.place_separation_m,
                        separation_deg=self.ls.place_separation_deg)
        self.confident_points = (settings.confident_points if settings.confident_points
                                 is not None else _automatic_points(localizer.kmap))
        self.alive: list[Hypothesis] = []
        self.all: list[Hypothesis] = []
        self.positions = np.asarray(localizer.kmap.poses, np.float64)[:, :2]
        self.last_global = None
        self.recent: deque = deque(maxlen=settings.backtrack)   # (row, idx, t, img, features)
        self.s_best: dict = {}
        self.merges: dict = {}          # row -> {merged id: id it merged into}

    def gate(self, last_time: float, t: float) -> tuple[float, float]:
        """The gate's radius (m) and turn (deg) ``t - last_time`` seconds after a placement."""
        elapsed = abs(t - last_time)
        return (0.5 * self.ls.place_separation_m + self.s.step_m * elapsed,
                min(180.0, 0.5 * self.ls.place_separation_deg + self.s.step_deg * elapsed))

    def inside(self, last_pose, last_time, pose, t: float) -> bool:
        radius, turn = self.gate(last_time, t)
        if math.hypot(pose[0] - last_pose[0], pose[1] - last_pose[1]) > radius:
            return False
        return abs(math.degrees(float(wrap_angle(pose[2] - last_pose[2])))) <= turn

    def explain(self, last_pose, last_time, idx, t, img, feats,
                place: int | None = None) -> FrameLocalization | None:
        """The placement of a frame by the keyframes near ``last_pose``, if inside its gate.

        With a place graph and the hypothesis's ``place``, only keyframes of that
        place or of a place joined to it are compared (moves follow the graph).
        """
        d = np.hypot(*(self.positions - last_pose[:2]).T)
        order = np.argsort(d, kind="stable")
        near = order[d[order] <= self.s.search_radius_m + self.gate(last_time, t)[0]]
        if place is not None and self.reachable is not None:
            near = near[self.reachable[place, self.place_of_kf[near]]]
        near = near[:self.s.candidates]
        if near.size == 0:
            return None
        loc = self.near_loc.localize(img, frame_index=idx, features=feats, candidates=near)
        if loc.guess_pose is None or loc.similarity < self.loc.min_similarity:
            return None
        if not self.inside(last_pose, last_time, loc.guess_pose, t):
            return None
        return loc

    @staticmethod
    def placements(loc: FrameLocalization):
        """``(pose, S, keyframe, as_runner_up)`` of a global localization: its best place, and
        the other place when it is ambiguous."""
        out = []
        if loc.guess_pose is not None:
            out.append((np.asarray(loc.guess_pose, np.float64), loc.similarity, loc.keyframe, False))
            if loc.status == AMBIGUOUS and loc.runner_up_pose is not None:
                out.append((np.asarray(loc.runner_up_pose, np.float64), loc.runner_up_similarity,
                            loc.runner_up, True))
        return out

    @staticmethod
    def placed(loc: FrameLocalization, pose, s, keyframe, as_runner_up) -> FrameLocalization:
        """``loc`` as the placement ``pose`` (its runner-up's when ``as_runner_up``)."""
        if not as_runner_up:
            return loc
        return replace(loc, pose=pose, guess_pose=pose, similarity=float(s), keyframe=keyframe,
                       runner_up=loc.keyframe, runner_up_similarity=loc.similarity,
                       runner_up_pose=loc.guess_pose, covariance=None,
                       n_ceiling_points=loc.n_ceiling_points)

    def place_of(self, loc: FrameLocalization) -> int | None:
        """The place of a placement's keyframe (None without a place graph)."""
        if self.place_of_kf is None or loc.keyframe is None:
            return None
        return int(self.place_of_kf[int(loc.keyframe)])

    def follows_graph(self, place: int | None, loc: FrameLocalization) -> bool:
        """Whether a move from ``place`` to ``loc``'s place follows the place graph
        (always without a graph or a place)."""
        to = self.place_of(loc)
        if place is None or to is None:
            return True
        return bool(self.reachable[place, to])

    def support(self, hyp: Hypothesis, row: int, t: float, loc: FrameLocalization):
        hyp.place = self.place_of(loc)
        hyp.support[row] = loc
        hyp.pose = np.asarray(loc.guess_pose, np.float64)
        hyp.covariance = loc.covariance
        hyp.last_time = t
        hyp.misses = 0
        hyp.recent.append(float(loc.similarity))

    def weak(self, loc: FrameLocalization) -> float:
        n = max(int(loc.n_ceiling_points), 1)
        return max(0.0, math.log(self.confident_points / n))

    def spawn(self, row: int, t: float, loc: FrameLocalization, *, score: float) -> Hypothesis:
        hyp = Hypothesis(id=len(self.all), pose=np.asarray(loc.guess_pose, np.float64),
                         covariance=loc.covariance, last_time=t, born=row, score=score,
                         place=self.place_of(loc))
        hyp.support[row] = loc
        self.all.append(hyp)
        self.alive.append(hyp)
        return hyp

    def backtrack(self, hyp: Hypothesis) -> None:
        """Follow a new competitor back over the recent frames (it may have been there all
        along: its twin was tracked alone), while it explains them."""
        pose, when, place = hyp.pose, hyp.last_time, hyp.place
        misses = 0
        for row, idx, t, img, feats in reversed(self.recent):
            if row >= hyp.born:
                continue
            loc = self.explain(pose, when, idx, t, img, feats, place)
            if loc is None:
                misses += 1
                if misses >= self.s.max_misses:
                    break
                continue
            misses = 0
            for r in range(row + 1, hyp.born):        # frames it skipped: not explained
                hyp.costs[r] = self.s.miss_cost
            hyp.support[row] = loc
            hyp.costs[row] = self.cost(loc, self.s_best.get(row, 0.0))
            hyp.born = row
            pose, when, place = np.asarray(loc.guess_pose, np.float64), t, self.place_of(loc)

    def cost(self, loc: FrameLocalization | None, s_best: float) -> float:
        if loc is None:
            return self.s.miss_cost
        s = loc.similarity
        rel = 0.0 if s >= self.ratio * s_best else -math.log(max(s, 1e-9) / s_best)
        return min(self.s.miss_cost, rel + self.weak(loc))

    def global_search(self, idx, img, feats) -> FrameLocalization:
        """The single-frame localization; while lost, of the vote shortlist only (no
        fall-back to every keyframe: the frames of another building do not pay for it,
        the next search has another chance)."""
        if self.alive or self.loc.shortlist is None:
            return self.loc.localize(img, frame_index=idx, features=feats)
        votes = self.loc.votes(feats)
        shortlist = np.argsort(-votes, kind="stable")[:self.loc.shortlist]
        return self.loc.localize(img, frame_index=idx, features=feats, candidates=shortlist)

    def step(self, row: int, idx: int, t: float, img) -> tuple[FrameLocalization | None, bool]:
        """Update the hypotheses with one frame; ``(global localization or None, searched)``."""
        with single_threaded_opencv():
            feats = compute_features(img, self.loc.params)
        for hyp in self.alive:
            loc = self.explain(hyp.pose, hyp.last_time, idx, t, img, feats, hyp.place)
            if loc is not None:
                self.support(hyp, row, t, loc)
        explained = [h for h in self.alive if row in h.support]
        periodic = (self.s.global_every is not None and self.last_global is not None
                    and row - self.last_global >= self.s.global_every)
        if self.s.recheck_ratio is not None and explained and all(
                len(h.recent) >= 3 and h.support[row].similarity
                < self.s.recheck_ratio * float(np.median(list(h.recent)[:-1]))
                for h in explained):
            periodic = True                 # every hypothesis explains it much worse than before
        found = None
        spawned = []
        best_score = min((h.score for h in self.alive), default=0.0)
        skip = (not self.alive and self.last_global is not None
                and row - self.last_global < self.s.lost_every)
        if (not explained or periodic) and not skip:
            self.last_global = row
            found = self.global_search(idx, img, feats)
            best_tracked = max((h.support[row].similarity for h in explained), default=0.0)
            for pose, s, kf, runner in self.placements(found):
                if s < self.loc.min_similarity or s < self.ratio * best_tracked \
                        or found.n_ceiling_points < self.confident_points:
                    continue                # too weak to start (or feed) a hypothesis
                if any(not different_place(pose, h.pose, **self.sep)
                       for h in self.alive if row in h.support):
                    continue                                # a hypothesis holds that place
                placed = self.placed(found, pose, s, kf, runner)
                lost = [h for h in self.alive if row not in h.support
                        and self.inside(h.pose, h.last_time, pose, t)
                        and self.follows_graph(h.place, placed)]
                if lost:                                    # its keyframes missed: the same track
                    self.support(lost[0], row, t, placed)
                else:
                    spawned.append(self.spawn(row, t, placed, score=best_score))
        self.s_best[row] = max((h.support[row].similarity for h in self.alive
                                if row in h.support), default=0.0)
        self._score(row)
        if explained:
            for hyp in spawned:
                if hyp.died is None:
                    self.backtrack(hyp)
        self.recent.append((row, idx, t, img, feats))
        return found, found is not None

    def _score(self, row: int) -> None:
        """Frame costs, merges, drops (misses, far behind, over the cap)."""
        alive = self.alive
        for h in alive:
            h.costs[row] = self.cost(h.support.get(row), self.s_best[row])
            h.score += h.costs[row]
            h.excess = max(0.0, h.excess + h.costs[row] - self.s.lost_cost)
            if row not in h.support:
                h.misses += 1
        merges = {}
        for i, a in enumerate(alive):           # the same place twice: the older one stays
            if a.died is not None or row not in a.support:
                continue
            for b in alive[i + 1:]:
                if b.died is None and row in b.support and not different_place(
                        a.pose, b.pose, **self.sep):
                    b.died, b.merged_into = row, a.id
                    merges[b.id] = a.id
                    del b.support[row]
                    del b.costs[row]
                    # one track: the frames the older one missed and the other explained
                    # are its frames too (a kidnap its gate only covered a frame later)
                    for r, loc in b.support.items():
                        if r not in a.support and r in a.costs:
                            a.score += b.costs[r] - a.costs[r]
                            a.support[r], a.costs[r] = loc, b.costs[r]
        self.merges[row] = merges
        live = sorted((h for h in alive if h.died is None), key=lambda h: h.score)
        if live:
            best = live[0].score
            for n, h in enumerate(live):
                if h.misses >= self.s.max_misses or h.score > best + self.s.prune_margin \
                        or h.excess > self.s.prune_margin or n >= self.s.max_hypotheses:
                    h.died = row + 1            # it held this frame; gone from the next
        self.alive = [h for h in alive if h.died is None]


def _automatic_points(kmap) -> float:
    points = [link.n_points for link in kmap.links if getattr(link, "kind", None) == "chain"]
    if not points:
        return 20.0
    return max(12.0, 0.25 * float(np.median(points)))


def _switch_cost(kidnap_rate: float, dt: float) -> float:
    return -math.log(min(1.0, max(kidnap_rate * max(dt, 0.0), 1e-12)))


def _decide(tracker: _Tracker, times: list[float], settings: TrackerParams) -> list[dict]:
    """Min-sum forward-backward over the hypotheses and the lost state (module docstring).

    Returns, per row, state -> cost of the cheapest whole path through it.
    """
    n = len(times)
    states = [[_LOST] for _ in range(n)]
    for h in tracker.all:
        for row in h.costs:
            states[row].append(h.id)
    hyps = {h.id: h for h in tracker.all}

    def cost(state, row):
        return settings.lost_cost if state == _LOST else hyps[state].costs[row]

    def transition(a, b, row):
        if a == b or tracker.merges.get(row, {}).get(a) == b:
            return 0.0
        return _switch_cost(settings.kidnap_rate, times[row] - times[row - 1])

    forward = [{b: cost(b, 0) for b in states[0]}]
    for row in range(1, n):
        prev = forward[-1]
        forward.append({b: min(prev[a] + transition(a, b, row) for a in prev) + cost(b, row)
                        for b in states[row]})
    backward = [None] * n
    backward[-1] = {b: 0.0 for b in states[-1]}
    for row in range(n - 2, -1, -1):
        nxt = backward[row + 1]
        backward[row] = {a: min(transition(a, b, row + 1) + cost(b, row + 1) + nxt[b]
                                for b in nxt) for a in states[row]}
    return [{b: forward[r][b] + backward[r][b] for b in states[r]} for r in range(n)]


def _frame_result(row, loc_global, hyps, through, settings, fallback) -> tuple:
    """The :class:`FrameLocalization` of a row from the path costs through its states."""
    ranked = sorted(through.items(), key=lambda kv: kv[1])
    best, cost = ranked[0]
    explained = [h for h in through if h != _LOST and row in hyps[h].support]
    several = len(explained) >= 2
    others = [c for st, c in ranked[1:] if st != best]
    margin = (others[0] - cost) if others else math.inf
    base = loc_global if loc_global is not None else fallback
    if best == _LOST or row not in hyps[best].support:
        if best != _LOST:
            why = f"the tracked hypothesis {best} does not explain this frame"
        elif explained:
            why = "a placement the path does not confirm (lost is cheaper)"
        else:
            why = base.reason or "no hypothesis explains the frame"
        loc = replace(base, localized=False, pose=None, guess_pose=None, status=NOT_LOCALIZED,
                      reason=why, covariance=None)
        return loc, False
    own = hyps[best].support[row]
    if margin >= settings.decide_margin:
        loc = replace(own, localized=True, pose=own.guess_pose, status=LOCALIZED, reason=None)
        return loc, several
    rival = next((st for st, _ in ranked[1:] if st != _LOST and row in hyps[st].support), None)
    extra = {}
    if rival is not None:
        r = hyps[rival].support[row]
        extra = dict(runner_up=r.keyframe, runner_up_similarity=r.similarity,
                     runner_up_pose=r.guess_pose,
                     similarity_ratio=r.similarity / own.similarity if own.similarity else 0.0)
    loc = replace(own, localized=False, pose=None, status=AMBIGUOUS,
                  reason=f"ambiguous: the path does not decide (another path costs only "
                         f"{margin:.2f} more)", **extra)
    return loc, False


def track_frames(localizer: Localizer, source, *, timestamps=None,
                 settings: TrackerParams = TrackerParams(), places=None,
                 progress: Callable[[int, int | None], None] | None = None, cancel=None,
                 tqdm_bar: bool = False) -> LocalizationRun:
    """Localize the frames of a sequence by tracking pose hypotheses (module docstring).

    Parameters
    ----------
    localizer : Localizer
        The single-frame localizer of the map (its ``ambiguity_ratio`` and
        place separation are used here too).
    source
        Frames in order (see :func:`kfcore.mapping.frames.iter_indexed_frames`), streamed.
    timestamps : callable or mapping or None
        Seconds of a frame index (``timestamps[idx]`` / ``timestamps(idx)``);
        default: the frame index. The gates and the cost of a kidnap use them.
    settings : TrackerParams
    places : kfcore.mapping.places.PlaceGraph, optional
        The map's rooms and corridors (``kf places --write``): a hypothesis then
        moves only within its place or into a place the graph joins to it (a
        move through a wall is not a move; a kidnap still starts a new
        hypothesis through the global search).
    progress, cancel, tqdm_bar
        ``progress(done, total)`` per frame; ``cancel.is_set()`` stops early
        (``cancelled=True``, the frames so far decided); a tqdm bar.

    Returns
    -------
    LocalizationRun
        As :func:`kfcore.mapping.localize_run.localize_frames`, plus
        ``hypotheses``, ``resolved_by_track``, ``global_search``, ``track`` (the
        hypothesis of the cheapest path, -1 lost) per frame, ``tracker_settings``
        and ``place_graph_used``. Decided after the last frame: an online user
        would see a frame ambiguous until the path decides.
    """
    if not isinstance(localizer, Localizer):
        raise ValueError(f"track_frames needs a Localizer, got {type(localizer).__name__}")
    if not isinstance(settings, TrackerParams):
        raise ValueError(f"settings must be a TrackerParams, got {type(settings).__name__}")
    if places is not None:
        if not isinstance(places, PlaceGraph):
            raise ValueError(f"places must be a PlaceGraph, got {type(places).__name__}")
        places.check_map(localizer.kmap)
    check_frames_rectified(source, localizer.kmap.camera, what="track_frames")
    stamp = _timestamp_function(timestamps)
    try:
        total = len(source)
    except TypeError:
        total = None
    bar = tqdm(total=total, unit="frame", desc="track", dynamic_ncols=True) if tqdm_bar else None
    tracker = _Tracker(localizer, settings, places)
    rows = []           # (frame index, timestamp, global localization or None, searched, alive)
    cancelled = False
    last_t = -math.inf
    try:
        for row, (idx, img) in enumerate(iter_indexed_frames(source)):
            img = localizer.check_frame(img, name=f"frame {idx}")
            t = stamp(idx)
            if not math.isfinite(t) or t < last_t:
                raise ValueError(f"timestamps must increase with the frames: frame {idx} has "
                                 f"{t!r} after {last_t!r}")
            last_t = t
            found, searched = tracker.step(row, idx, t, img)
            rows.append((idx, t, found, searched, len(tracker.alive)))
            if bar is not None:
                bar.update(1)
            if progress is not None:
                progress(row + 1, total)
            if cancel is not None and cancel.is_set():
                cancelled = True
                break
    finally:
        if bar is not None:
            bar.close()
    if not rows:
        if cancelled:
            raise ValueError("tracking was cancelled before the first frame")
        raise ValueError("the frame source is empty: no frames to localize")
    through = _decide(tracker, [r[1] for r in rows], settings)
    hyps = {h.id: h for h in tracker.all}
    k = len(localizer.kmap)
    out, resolved = [], []
    for row, (idx, t, found, searched, alive) in enumerate(rows):
        fallback = FrameLocalization(frame_index=int(idx), localized=False, pose=None,
                                     keyframe=None, similarity=0.0, relative_pose=None,
                                     similarities=np.full(k, np.nan),
                                     compared=np.zeros(0, np.int64), status=NOT_LOCALIZED)
        loc, by_track = _frame_result(row, found, hyps, through[row], settings, fallback)
        loc.match = None
        out.append(loc)
        resolved.append(by_track)
    result = run_from_localizations(out, localizer, timestamps=timestamps, cancelled=cancelled)
    result.hypotheses = np.array([r[4] for r in rows], np.int64)
    result.resolved_by_track = np.array(resolved, bool)
    result.global_search = np.array([r[3] for r in rows], bool)
    result.tracker_settings = settings.to_dict()
    result.place_graph_used = places is not None
    # the hypothesis of the cheapest path through each frame (-1: the lost state)
    result.track = np.array([min(costs, key=costs.get) for costs in through], np.int64)
    return result
