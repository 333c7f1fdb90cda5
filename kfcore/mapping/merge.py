"""Several maps in one: the keyframe maps of several robots, or of one robot on several days.

:func:`merge_maps` joins maps whose frames are unknown to each other, from
their keyframe images alone (seed 001, Hajjdiab & Laganiere: several robots,
one mosaic; ORB-SLAM3's Atlas, RTAB-Map's multi-session mode and maplab merge
maps the same way). The first map is the reference: the merged map is in its
frame. The others are placed one at a time, each on the maps placed before it
(so a map that overlaps only the second is placed after the second):

1. candidate keyframe pairs, a cheap histogram prefilter then descriptor
   retrieval, verified by the full match with the map's own thresholds
   (:mod:`kfcore.mapping.merge_candidates`);
2. a placement is accepted only when ``min_agreeing_pairs`` pairs of distinct
   neighbouring keyframes agree on it, no second placement is confirmed
   elsewhere, and the keyframes it puts over placed keyframes mostly match
   them there (the overlap check: a corridor of another building that looks
   like a stretch of this one is contradicted by the rest of it);
3. one joint pose graph: every map's links (chain links held, anchors and
   closures switchable) and the agreeing cross-map pairs (switchable) in the
   robust solve of the map itself
   (:func:`kfcore.mapping.graph_solver.solve_pose_graph`); a map whose cross-map
   links the solve switches off below ``min_agreeing_pairs`` is left out and
   the merge is done again without it.

The other maps' anchors (a build's ``--origin``) are ignored: placing them is
the merge's job. A map that cannot be placed is left out, with the reason; it
is never fused on a guess. Every keyframe keeps its frame index and records its
session (the index of its map in the order given; a merged map given as input
brings its own sessions), and ``session_info`` records each session's source,
provenance and placement.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import hashlib
import math
import time

import numpy as np

from kfcore.camera import compose, relative
from kfcore.keyframe_map import KeyframeMap, MapLink, link_components, make_provenance
from kfcore.mapping.graph_solver import solve_pose_graph
from kfcore.mapping.health import map_health
from kfcore.mapping.localize import params_of_map
from kfcore.mapping.merge_candidates import (CandidatePair, Placement, candidate_pairs,
                                             features_cache, find_placement, keyframe_histograms,
                                             placement_difference, placement_of_pair,
                                             verify_pairs)
from kfcore.mapping.params import DEFAULT_MIN_SIMILARITY, PoseGraphParams
from kfcore.parameters import Parameters, number

__all__ = ["MergeParams", "SessionPlacement", "MergeResult", "merge_maps", "check_mergeable",
           "camera_differences",
           "PLACED", "REFERENCE", "LEFT_OUT"]

#: Statuses of a map in a merge.
REFERENCE, PLACED, LEFT_OUT = "reference", "placed", "left out"

#: Relative tolerance of the camera comparison.
CAMERA_RTOL = 1e-3


@dataclass(frozen=True)
class MergeParams(Parameters):
    """The tunables of :func:`merge_maps` (recorded in the merged map's ``params["merge"]``).

    Parameters
    ----------
    histogram_bins : int
        Bins of the gray-level histogram of the prefilter.
    prefilter_keep : int
        Placed keyframes each keyframe of the map to place keeps by histogram
        distance (the cheap screen) ...
    max_retrieved : int
        ... of which the ones its descriptors vote for most are matched in full.
    min_similarity : float
        A pair is verified when its ``S`` reaches this (the localization
        threshold, as an anchor of the map itself) ...
    min_points : int or None
        ... and its fit has this many ceiling points (``None``: the first
        map's pose graph's ``min_points``).
    min_agreeing_pairs : int
        A placement needs this many agreeing pairs of as many distinct
        keyframes of the map to place (ORB-SLAM3 confirms in three
        neighbours); it must keep that many through the robust solve.
    neighbour_m : float
        Keyframes of the map to place within this distance (metres, in its
        own frame) confirm each other.
    confirm_m : float or None
        Two pairs agree when the placements they imply put a keyframe within
        this distance (metres; ``None``: the pose graph's ``confirm_m``) ...
    confirm_deg : float or None
        ... and heading (degrees; ``None``: the pose graph's ``confirm_deg``).
    separation_m : float
        A second confirmed placement farther than this from the best ...
    separation_deg : float
        ... or turned by more than this, confirmed by ...
    ambiguity_ratio : float
        ... pairs whose summed ``S`` reaches this share of the best
        placement's, makes the map ambiguous: not placed (the map's own
        anchor rule, on the summed ``S`` of the agreeing pairs).
    overlap_m : float or None
        The overlap check of a placement: every keyframe of the map that it
        puts within this distance of a placed keyframe (metres; ``None``: half
        the smaller side of the camera's ceiling footprint, the pose graph's
        closure distance) is matched with the nearest one ...
    min_overlap_share : float
        ... and at least this share of them must match there (verified, and
        within the pose graph's ``gate_m`` / ``gate_deg`` of the placement):
        a placement that puts keyframes over places that do not look like
        them is contradicted (another building whose corridor looks like a
        stretch of this one's), not placed.
    """

    histogram_bins: int = number(32, low=2, high=256, integer=True)
    prefilter_keep: int = number(16, low=1, integer=True)
    max_retrieved: int = number(3, low=1, integer=True)
    min_similarity: float = number(DEFAULT_MIN_SIMILARITY, low=0.0, low_open=True)
    min_points: int | None = number(None, low=0, integer=True, none_means="the pose graph's")
    min_agreeing_pairs: int = number(3, low=1, integer=True)
    neighbour_m: float = number(3.0, low=0.0, low_open=True, unit="m")
    confirm_m: float | None = number(None, low=0.0, low_open=True, none_means="the pose graph's",
                                     unit="m")
    confirm_deg: float | None = number(None, low=0.0, high=180.0, low_open=True,
                                       none_means="the pose graph's", unit="deg")
    separation_m: float = number(0.5, low=0.0, low_open=True, unit="m")
    separation_deg: float = number(30.0, low=0.0, high=180.0, low_open=True, unit="deg")
    ambiguity_ratio: float = number(0.7, low=0.0, high=1.0, low_open=True)
    overlap_m: float | None = number(None, low=0.0, low_open=True, none_means="automatic",
                                     unit="m")
    min_overlap_share: float = number(0.5, low=0.0, high=1.0)


@dataclass
class SessionPlacement:
    """What the merge did with one input map.

    Attributes
    ----------
    map_index : int
        Its position in the order given.
    source : str
        Where it came from (the path given, else ``"map <i>"``).
    status : str
        ``"reference"`` (the first map), ``"placed"`` or ``"left out"``.
    transform : numpy.ndarray or None
        SE(2) transform of its frame into the merged frame (after the joint solve:
        where the solve moved its first keyframe, from where its own frame had it).
    on_maps : list of int
        The maps its agreeing pairs join it to.
    n_pairs : int
        Agreeing cross-map pairs used as links (after the robust solve).
    n_keyframes : int
        Distinct keyframes of this map among them.
    reason : str
        Why it was placed or left out.
    sessions : list of int
        Its sessions in the merged map.
    """

    map_index: int
    source: str
    status: str
    transform: np.ndarray | None = None
    on_maps: list = field(default_factory=list)
    n_pairs: int = 0
    n_keyframes: int = 0
    reason: str = ""
    sessions: list = field(default_factory=list)

    def as_dict(self) -> dict:
        """Plain JSON (the merged map's ``session_info`` placement record)."""
        return {"map_index": self.map_index, "source": self.source, "status": self.status,
                "transform": None if self.transform is None
                else [float(v) for v in self.transform],
                "on_maps": [int(m) for m in self.on_maps], "n_pairs": int(self.n_pairs),
                "n_keyframes": int(self.n_keyframes), "reason": self.reason}

    def line(self) -> str:
        """One line for the report."""
        if self.status == REFERENCE:
            return f"map {self.map_index} ({self.source}): reference, the merged map's frame"
        if self.status == PLACED:
            t = self.transform
            return (f"map {self.map_index} ({self.source}): placed on map(s) "
                    f"{', '.join(str(m) for m in self.on_maps)} by {self.n_pairs} links of "
                    f"{self.n_keyframes} keyframes, at x {t[0]:.2f} m, y {t[1]:.2f} m, "
                    f"heading {math.degrees(t[2]):.1f} deg")
        return f"map {self.map_index} ({self.source}): left out, {self.reason}"


@dataclass
class MergeResult:
    """What :func:`merge_maps` did, with every intermediate.

    Attributes
    ----------
    kmap : KeyframeMap
        The merged map (the reference and every placed map).
    params : MergeParams
    placements : list of SessionPlacement
        One per input map, in the order given.
    candidates : list of CandidatePair
        Every pair the prefilter and the retrieval chose.
    pairs : list of CrossPair
        Every candidate matched, verified or not, with its note.
    switched_off : list of str
        Links the robust solve of the joint graph turned off.
    attempts : list of str
        One line per placement attempt (map, round, outcome).
    seconds : dict
        Time of each stage.
    """

    kmap: KeyframeMap
    params: MergeParams
    placements: list
    candidates: list
    pairs: list
    switched_off: list
    attempts: list
    seconds: dict

    @property
    def left_out(self) -> list:
        """The placements of the maps left out."""
        return [p for p in self.placements if p.status == LEFT_OUT]

    def lines(self) -> list[str]:
        """The report: one line per map, then the figures."""
        out = [p.line() for p in self.placements]
        n_ver = sum(1 for p in self.pairs if p.verified)
        out.append(f"{len(self.candidates)} candidate pairs, {n_ver} verified, "
                   f"{sum(p.n_pairs for p in self.placements)} cross-map links used, "
                   f"{len(self.switched_off)} link(s) switched off by the robust solve; "
                   f"{len(self.kmap)} keyframes in {self.kmap.n_sessions} session(s), "
                   f"{self.seconds.get('total', 0.0):.1f} s")
        return out


def _image_digest(kmap: KeyframeMap) -> str:
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(kmap.frame_indices).tobytes())
    h.update(np.ascontiguousarray(kmap.images).tobytes())
    return h.hexdigest()


def camera_differences(reference, other) -> list[str]:
    """``"field other vs reference"`` for every camera field that differs (relative 1e-3)."""
    ref, cam = reference.to_dict(), other.to_dict()
    diff = []
    for key in sorted(set(ref) | set(cam)):
        a, b = ref.get(key), cam.get(key)
        if isinstance(a, (int, float)) and isinstance(b, (int, float)):
            if abs(float(a) - float(b)) > CAMERA_RTOL * max(1.0, abs(float(a)), abs(float(b))):
                diff.append(f"{key} {b:g} vs {a:g}")
        elif a != b:
            diff.append(f"{key} {b!r} vs {a!r}")
    return diff


def check_mergeable(maps, sources) -> None:
    """Refuse maps that cannot be merged: one line naming the problem (ValueError).

    Fewer than two maps, a map that is not a :class:`KeyframeMap`, maps of
    different cameras, and the same map twice (the same path, or the same
    keyframes).
    """
    if len(maps) < 2:
        raise ValueError(f"a merge needs at least two maps, got {len(maps)}")
    for i, kmap in enumerate(maps):
        if not isinstance(kmap, KeyframeMap):
            raise ValueError(f"map {i} is a {type(kmap).__name__}, not a KeyframeMap")
        kmap.validate()
    for i, kmap in enumerate(maps[1:], start=1):
        diff = camera_differences(maps[0].camera, kmap.camera)
        if diff:
            raise ValueError(f"{sources[i]} and {sources[0]} were made with different cameras "
                             f"({'; '.join(diff)}); maps of different cameras cannot be merged")
    seen = {}
    for i, kmap in enumerate(maps):
        digest = _image_digest(kmap)
        if digest in seen:
            raise ValueError(f"{sources[i]} is the same map as {sources[seen[digest]]} (the same "
                             "keyframes); give each map once")
        seen[digest] = i


def _main_frame(kmap: KeyframeMap) -> np.ndarray:
    """``(K,)`` bool: the keyframes joined to keyframe 0 by verified links (the map's own frame)."""
    component = link_components(len(kmap), [link for link in kmap.links if link.verified])
    return component == component[0]


def _footprint_reach(camera) -> float:
    """Half the smaller side of the camera's ceiling footprint (metres): such keyframes overlap."""
    sx, sy = camera.pixels_per_metre
    return 0.5 * min(camera.width / sx, camera.height / sy)


def _pose_graph_of(kmap: KeyframeMap) -> PoseGraphParams:
    data = (kmap.params or {}).get("pose_graph")
    return PoseGraphParams.from_dict(dict(data)) if data else PoseGraphParams()


class _Pool:
    """The keyframes of every input map, their features and histograms, and the match cache."""

    def __init__(self, maps, match_params, bins):
        self.maps = maps
        self.match_params = match_params
        self.features_of = features_cache(self.image_of, match_params)
        self.histograms = {}
        for m, kmap in enumerate(maps):
            for n, h in enumerate(keyframe_histograms(kmap.images, bins)):
                self.histograms[(m, n)] = h
        self.main = [_main_frame(kmap) for kmap in maps]
        self.verified_cache: dict = {}

    def image_of(self, key):
        return self.maps[key[0]].images[key[1]]

    def own_pose(self, key):
        return self.maps[key[0]].poses[key[1]]


def _verify_uncached(pool, pairs, params, rules, executor) -> None:
    """S-verify the candidate pairs not verified yet; their results go to ``pool.verified_cache``."""
    todo = [c for c in pairs if (c.a, c.b) not in pool.verified_cache]
    for c, res in zip(todo, verify_pairs(todo, pool.image_of, pool.features_of,
                                         pool.maps[0].camera, pool.match_params,
                                         min_similarity=params.min_similarity,
                                         min_points=rules["min_points"], executor=executor)):
        pool.verified_cache[(c.a, c.b)] = res


def _attempt(pool, m, placed, params, rules, executor, record) -> Placement:
    """Try to place map ``m`` on the placed maps (``placed``: map index -> transform)."""
    kmap = pool.maps[m]
    placed_keys = [(pm, n, (lambda key=(pm, n): pool.features_of(key)))
                   for pm in sorted(placed) for n in np.flatnonzero(pool.main[pm]).tolist()]
    cands = candidate_pairs(m, kmap.images, lambda n: pool.features_of((m, n)), pool.main[m],
                            placed_keys, histograms=pool.histograms,
                            prefilter_keep=params.prefilter_keep,
                            max_retrieved=params.max_retrieved)
    _verify_uncached(pool, cands, params, rules, executor)
    record["candidates"] += cands
    pairs = []
    for c in cands:
        res = pool.verified_cache[(c.a, c.b)]
        if res.verified:
            pose_a = compose(placed[c.a[0]], pool.own_pose(c.a))
            res = replace(res, placement=placement_of_pair(pose_a, pool.own_pose(c.b),
                                                           res.relative_pose))
        pairs.append(res)
    record["pairs"] += pairs
    outcome = find_placement(pairs, pool.own_pose, min_agreeing_pairs=params.min_agreeing_pairs,
                             neighbour_m=params.neighbour_m, confirm_m=rules["confirm_m"],
                             confirm_deg=rules["confirm_deg"], separation_m=params.separation_m,
                             separation_deg=params.separation_deg,
                             ambiguity_ratio=params.ambiguity_ratio)
    if outcome.transform is None:
        return outcome
    expected, confirmed = _overlap_check(pool, m, placed, outcome.transform, params, rules,
                                         executor, record)
    share = confirmed / expected if expected else 1.0
    if share < params.min_overlap_share:
        return Placement(None, outcome.agreeing, outcome.n_keyframes,
                         f"contradicted: of the {expected} keyframes the placement "
                         f"({outcome.n_keyframes} agreeing keyframes) puts over placed ones, "
                         f"{confirmed} match there ({100 * share:.0f} % < "
                         f"{100 * params.min_overlap_share:.0f} %)")
    outcome.reason += f"; {confirmed} of {expected} overlapping keyframes match there"
    return outcome


def _overlap_check(pool, m, placed, transform, params, rules, executor, record):
    """``(expected, confirmed)``: keyframes of map ``m`` the placement puts over placed ones,
    and those of them that match the nearest there, within the gate of the placement."""
    kmap = pool.maps[m]
    reach = rules["overlap_m"]
    placed_keys = [(pm, int(n)) for pm in sorted(placed) for n in np.flatnonzero(pool.main[pm])]
    where = np.array([compose(placed[pm], pool.own_pose((pm, n)))[:2] for pm, n in placed_keys])
    checks = []
    for n in np.flatnonzero(pool.main[m]).tolist():
        at = compose(transform, kmap.poses[n])
        d = np.hypot(*(where - at[:2]).T)
        if d.size and d.min() <= reach:
            checks.append(CandidatePair(a=placed_keys[int(np.argmin(d))], b=(m, n),
                                        histogram_distance=float("nan"), votes=-1))
    _verify_uncached(pool, checks, params, rules, executor)
    confirmed = 0
    for c in checks:
        res = pool.verified_cache[(c.a, c.b)]
        if res.verified:
            pose_a = compose(placed[c.a[0]], pool.own_pose(c.a))
            implied = placement_of_pair(pose_a, pool.own_pose(c.b), res.relative_pose)
            d, a = placement_difference(transform, implied, pool.own_pose(c.b))
            agrees = d <= rules["gate_m"] and a <= rules["gate_deg"]
            confirmed += agrees
            res = replace(res, placement=implied, note=res.note + (
                "; overlap check: agrees" if agrees else
                f"; overlap check: {d:.2f} m / {a:.1f} deg off the placement"))
        record["candidates"].append(c)
        record["pairs"].append(res)
    return len(checks), confirmed


def _joint_solve(maps, order, transforms, cross, rules):
    """The robust solve of every placed map's links and the cross-map links."""
    sizes = [len(maps[m]) for m in order]
    off = dict(zip(order, np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(int).tolist()))
    poses = np.vstack([np.array([compose(transforms[m], p) for p in maps[m].poses])
                       for m in order])
    use, kinds, owners = [], [], []
    gauges = [0]
    for m in order:
        kmap, o = maps[m], off[m]
        for j, link in enumerate(kmap.links):
            if link.verified:
                use.append(replace(link, src=link.src + o, dst=link.dst + o))
                kinds.append(link.kind)
                owners.append(("map", m, j))
        main = _main_frame(kmap)
        seg = kmap.segments
        gauges += [o + n for n in range(1, len(kmap)) if seg[n] != seg[n - 1] and not main[n]]
    for j, pair in enumerate(cross):
        (ma, ia), (mb, ib) = pair.a, pair.b
        use.append(MapLink(src=off[ma] + ia, dst=off[mb] + ib, relative_pose=pair.relative_pose,
                           n_points=pair.n_points, residual_px=pair.residual_px,
                           similarity=pair.similarity, kind="closure"))
        kinds.append("merge")
        owners.append(("cross", j))
    sigma_h = math.radians(rules["sigma_deg"])
    edges = np.array([[l.src, l.dst] for l in use], np.int64).reshape(-1, 2)
    meas = np.array([l.relative_pose for l in use], np.float64).reshape(-1, 3)
    weights = np.tile([1.0 / rules["sigma_m"], 1.0 / sigma_h], (len(use), 1))
    graph = solve_pose_graph(poses, edges, meas, weights, gauges=gauges,
                             switchable=[k != "chain" for k in kinds],
                             chi2_gate=rules["chi2_gate"])
    off_owners = {owners[pos]: norm for pos, norm in graph.switched_off}
    return graph, off, off_owners, use


def merge_maps(maps, *, sources=None, params: MergeParams | None = None, executor=None,
               command: str | None = None) -> MergeResult:
    """Merge keyframe maps into one, in the frame of the first (module docstring).

    Parameters
    ----------
    maps : sequence of KeyframeMap
        Two or more maps of one camera; the first is the reference.
    sources : sequence of str, optional
        Where each map came from (its path), for the records and messages.
    params : MergeParams, optional
    executor : optional
        Runs the pair matches (``map(fn, items)`` in order); ``None``: this process.
    command : str, optional
        Recorded in the merged map's provenance.

    Returns
    -------
    MergeResult
        The merged map (the reference and the placed maps) and everything the merge did;
        ``left_out`` lists the maps that could not be placed.

    Raises
    ------
    ValueError
        Fewer than two maps, different cameras, the same map twice (:func:`check_mergeable`).
    """
    t0 = time.perf_counter()
    params = MergeParams() if params is None else params
    if not isinstance(params, MergeParams):
        raise ValueError(f"params must be a MergeParams, got {type(params).__name__}")
    maps = list(maps)
    sources = [f"map {i}" for i in range(len(maps))] if sources is None else \
        [str(s) for s in sources]
    if len(sources) != len(maps):
        raise ValueError(f"{len(sources)} sources for {len(maps)} maps")
    check_mergeable(maps, sources)
    pose_graph = _pose_graph_of(maps[0])
    rules = {"min_points": pose_graph.min_points if params.min_points is None
             else params.min_points,
             "confirm_m": pose_graph.confirm_m if params.confirm_m is None else params.confirm_m,
             "confirm_deg": pose_graph.confirm_deg if params.confirm_deg is None
             else params.confirm_deg,
             "sigma_m": pose_graph.sigma_m, "sigma_deg": pose_graph.sigma_deg,
             "chi2_gate": pose_graph.chi2_gate, "gate_m": pose_graph.gate_m,
             "gate_deg": pose_graph.gate_deg,
             "overlap_m": _footprint_reach(maps[0].camera) if params.overlap_m is None
             else params.overlap_m}
    pool = _Pool(maps, params_of_map(maps[0]), params.histogram_bins)
    seconds = {"prepare": time.perf_counter() - t0}
    excluded: dict[int, str] = {}
    attempts: list[str] = []
    record = {"candidates": [], "pairs": []}
    for _restart in range(len(maps)):
        placed = {0: np.zeros(3)}
        agreeing: dict[int, list] = {}
        reasons: dict[int, str] = dict(excluded)
        pending = [m for m in range(1, len(maps)) if m not in excluded]
        round_, tried_on = 0, {}
        while pending:
            round_ += 1
            progress = False
            for m in list(pending):
                if tried_on.get(m) == set(placed):
                    continue                       # nothing new to place it on
                tried_on[m] = set(placed)
                outcome = _attempt(pool, m, placed, params, rules, executor, record)
                attempts.append(f"map {m}, round {round_}, on maps "
                                f"{', '.join(str(p) for p in sorted(placed))}: {outcome.reason}")
                reasons[m] = outcome.reason
                if outcome.transform is not None:
                    placed[m] = outcome.transform
                    agreeing[m] = outcome.agreeing
                    pending.remove(m)
                    progress = True
            if not progress:
                break
        t_solve = time.perf_counter()
        order = sorted(placed)
        cross = [p for m in order[1:] for p in agreeing[m]]
        graph, off, off_owners, _use = _joint_solve(maps, order, placed, cross, rules)
        seconds["solve"] = seconds.get("solve", 0.0) + time.perf_counter() - t_solve
        failed = []
        for m in order[1:]:
            kept = [p for j, p in enumerate(cross) if p.b[0] == m and ("cross", j) not in off_owners]
            if min(len({p.b for p in kept}), len({p.a for p in kept})) < params.min_agreeing_pairs:
                failed.append(m)
        if not failed:
            break
        for m in failed:
            excluded[m] = (f"did not survive the robust solve: it switched off the links that "
                           f"placed it ({reasons.get(m, '')})")
    seconds["match"] = time.perf_counter() - t0 - seconds["prepare"] - seconds.get("solve", 0.0)
    result = _assemble(maps, sources, params, order, placed, cross, graph, off, off_owners,
                       reasons, record, command)
    result.attempts = attempts
    seconds["total"] = time.perf_counter() - t0
    result.seconds = seconds
    return result


def _assemble(maps, sources, params, order, placed, cross, graph, off, off_owners, reasons,
              record, command) -> MergeResult:
    """The merged KeyframeMap and the MergeResult."""
    ses_off = np.concatenate([[0], np.cumsum([m.n_sessions for m in maps])]).astype(int)
    placements, session_info = [], []
    kept_cross: dict[int, list] = {}
    for j, pair in enumerate(cross):
        if ("cross", j) not in off_owners:
            kept_cross.setdefault(pair.b[0], []).append(pair)
    for m, kmap in enumerate(maps):
        sessions = list(range(int(ses_off[m]), int(ses_off[m + 1])))
        if m == 0:
            pl = SessionPlacement(0, sources[0], REFERENCE, transform=np.zeros(3),
                                  reason="the reference: the merged map is in its frame",
                                  sessions=sessions)
        elif m in placed:
            used = kept_cross.get(m, [])
            first = int(off[m])
            t = compose(graph.poses[first], _inverse(kmap.poses[0]))
            pl = SessionPlacement(m, sources[m], PLACED, transform=t,
                                  on_maps=sorted({p.a[0] for p in used}), n_pairs=len(used),
                                  n_keyframes=len({p.b for p in used}), reason=reasons[m],
                                  sessions=sessions)
        else:
            pl = SessionPlacement(m, sources[m], LEFT_OUT, reason=reasons.get(m, "not placed"),
                                  sessions=sessions)
        placements.append(pl)
        own = kmap.session_info or [{"provenance": kmap.provenance}]
        counts = np.bincount(kmap.session_of_keyframe, minlength=kmap.n_sessions)
        for s_local, s in enumerate(sessions):
            rec = dict(own[s_local]) if s_local < len(own) else {"provenance": kmap.provenance}
            if "placement" in rec:        # a merged map merged again: its own merge's record
                rec["earlier_placements"] = (list(rec.get("earlier_placements", []))
                                             + [rec["placement"]])
            rec.update(session=s, source=rec.get("source", sources[m]) if len(sessions) > 1
                       else sources[m], map=sources[m],
                       n_keyframes=int(counts[s_local]) if m in placed else 0,
                       placement=pl.as_dict())
            session_info.append(rec)
    links, segments, seg_off = [], [], 0
    windows = []
    for m in order:
        kmap, o = maps[m], int(off[m])
        for j, link in enumerate(kmap.links):
            moved = replace(link, src=link.src + o, dst=link.dst + o)
            norm = off_owners.get(("map", m, j))
            if norm is not None and link.verified:
                moved = replace(moved, verified=False,
                                note=f"switched off by the robust solve of the merge (residual "
                                     f"{math.sqrt(norm):.1f} sigma)")
            links.append(moved)
        segments.append(kmap.segments.astype(np.int32) + seg_off)
        seg_off += int(kmap.segments.max()) + 1
        windows += [replace(w, keyframe=w.keyframe + o) for w in kmap.windows]
    for j, pair in enumerate(cross):
        (ma, ia), (mb, ib) = pair.a, pair.b
        norm = off_owners.get(("cross", j))
        note = (f"merge: places map {mb} on map {ma}, one of {len(kept_cross.get(mb, []))} "
                "agreeing cross-map pairs" if norm is None else
                f"merge: switched off by the robust solve (residual {math.sqrt(norm):.1f} sigma)")
        links.append(MapLink(src=int(off[ma]) + ia, dst=int(off[mb]) + ib,
                             relative_pose=pair.relative_pose, n_points=pair.n_points,
                             residual_px=pair.residual_px, similarity=pair.similarity,
                             kind="closure", verified=norm is None, note=note))
    sessions = np.concatenate([maps[m].session_of_keyframe + ses_off[m] for m in order])
    base = maps[0]
    summary = {"params": params.to_dict(), "sources": sources,
               "placements": [p.as_dict() for p in placements],
               "candidates": len(record["candidates"]),
               "verified_pairs": sum(1 for p in record["pairs"] if p.verified),
               "switched_off": len(off_owners)}
    prov = make_provenance(None, source_sha256=None, command=command, merge=summary)
    kmap = KeyframeMap(camera=base.camera,
                       images=np.concatenate([maps[m].images for m in order]),
                       frame_indices=np.concatenate([maps[m].frame_indices for m in order]),
                       poses=graph.poses, segments=np.concatenate(segments), links=links,
                       windows=windows, params={**base.params, "merge": params.to_dict()},
                       provenance=prov, covariances=graph.covariances, sessions=sessions,
                       session_info=session_info)
    kmap.validate()
    kmap.provenance["health"] = map_health(kmap).as_dict()
    switched = [f"{'cross-map' if owner[0] == 'cross' else 'map link'} {owner[1:]}: residual "
                f"{math.sqrt(norm):.1f} sigma" for owner, norm in off_owners.items()]
    return MergeResult(kmap=kmap, params=params, placements=placements,
                       candidates=record["candidates"], pairs=record["pairs"],
                       switched_off=switched, attempts=[], seconds={})


def _inverse(pose) -> np.ndarray:
    """The SE(2) inverse of a pose."""
    return relative(pose, np.zeros(3))
