"""Loop closures and a least-squares SE(2) pose graph over the keyframes of a map.

Chaining consecutive links (eq. 24, :mod:`kfcore.mapping.chain`) accumulates
every link's error; a robot that sweeps a room or comes back along a corridor
sees again what earlier keyframes saw. :func:`refine_poses` matches each
keyframe with nearby earlier keyframes, accepts as loop closures only the
matches that agree with the chained poses within their uncertainty and are
confirmed by a neighbouring pair, fits all poses to all links with a robust
solve that switches wrong closures off, and returns the marginal covariance
of every pose (:mod:`kfcore.mapping.graph_solver`);
:class:`kfcore.mapping.params.PoseGraphParams` holds its tunables.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math

import numpy as np

from kfcore.camera import Camera, compose, wrap_angle
from kfcore.keyframe_map import MapLink, link_components
from kfcore.mapping.executor import Executor, as_executor
from kfcore.mapping.graph_solver import solve_pose_graph
from kfcore.mapping.params import PoseGraphParams
from kfcore.mapping.retrieval import VoteIndex
from kfcore.matching.features import compute_features
from kfcore.matching.match import match

__all__ = ["PoseGraphResult", "refine_poses", "loop_closure_errors"]


@dataclass
class PoseGraphResult:
    """What :func:`refine_poses` did.

    Attributes
    ----------
    poses : numpy.ndarray, (K, 3)
        Refined global poses.
    covariances : numpy.ndarray, (K, 3, 3)
        Marginal covariance of each pose (m^2, rad^2), relative to keyframe 0
        (or to the first keyframe of an unanchored segment).
    extra_links : list of MapLink
        Accepted loop closures (``kind="closure"``, ``verified=True``).
    rejected_links : list of MapLink
        Closure matches that had a fit but were not used, and closures or
        anchors the robust solve switched off (``verified=False``, ``note``
        says why).
    n_candidates : int
        Keyframe pairs compared.
    n_rejected : int
        Candidate pairs not used (no fit, or rejected by a check).
    reasons : dict
        Why candidates were rejected: reason -> count.
    switched_off : list of str
        One line per closure or anchor the robust solve turned off.
    loop_errors : list of dict
        :func:`loop_closure_errors` of the accepted closures.
    cost_before, cost_after : float
        Weighted squared residual of the links in use before and after.
    """

    poses: np.ndarray
    extra_links: list
    n_candidates: int
    n_rejected: int
    cost_before: float
    cost_after: float
    covariances: np.ndarray | None = None
    rejected_links: list = field(default_factory=list)
    reasons: dict = field(default_factory=dict)
    switched_off: list = field(default_factory=list)
    loop_errors: list = field(default_factory=list)


def _match_one(state, pair):
    """One candidate pair's ``match`` summary, where the executor runs it."""
    images, feats, camera, params = state
    i, j = pair
    res = match(images[i], images[j], camera, params, features_a=feats[i], features_b=feats[j])
    if res.relative_pose is None or res.fit is None:
        return None
    return (float(res.similarity), int(res.fit.n_points), float(res.fit.residual_px),
            np.asarray(res.relative_pose, dtype=np.float64))


def _match_pairs(images, feats, camera, params, pairs, *, workers=1):
    """``match`` summaries of keyframe pairs, serially or on the workers of an executor.

    ``workers``: a number of forked processes or an
    :class:`kfcore.mapping.executor.Executor`; fewer than 8 pairs are matched here.
    """
    state = (images, {n: feats[n] for n in sorted({n for p in pairs for n in p})}, camera, params)
    if len(pairs) < 8 or (not isinstance(workers, Executor) and workers <= 1):
        return [_match_one(state, p) for p in pairs]
    with as_executor(workers) as executor:
        return list(executor.map(_match_one, pairs, shared=state, chunksize=8))


def _segment_gauges(segments, anchor_links) -> list[int]:
    """The first keyframe of every segment no anchor link joins to an earlier one."""
    segments = np.asarray(segments)
    anchored = {int(l.dst) for l in anchor_links}
    starts = [0] + [n for n in range(1, len(segments)) if segments[n] != segments[n - 1]]
    return [n for n in starts if n not in anchored]


def _global_error(pose_i, pose_j, rel) -> np.ndarray:
    """Where the closure ``rel`` puts keyframe j minus where the chain has it (map frame)."""
    implied = compose(pose_i, rel)
    e = implied - pose_j
    e[2] = wrap_angle(e[2])
    return e


def _mahalanobis(e, cov_i, cov_j, pose_i, sigma_m, sigma_h) -> float:
    """Squared distance of a closure's error under the chain's and the closure's uncertainty.

    The chain between i and j contributes ``cov_j - cov_i`` (exact for a
    chain in the linearised problem; clipped to be positive semidefinite),
    the closure its own link uncertainty, rotated into the map frame.
    """
    h = float(pose_i[2])
    rot = np.array([[math.cos(h), -math.sin(h), 0.0], [math.sin(h), math.cos(h), 0.0],
                    [0.0, 0.0, 1.0]])
    own = rot @ np.diag([sigma_m ** 2, sigma_m ** 2, sigma_h ** 2]) @ rot.T
    between = np.asarray(cov_j) - np.asarray(cov_i)
    w, v = np.linalg.eigh(0.5 * (between + between.T))
    between = (v * np.clip(w, 0.0, None)) @ v.T
    return float(e @ np.linalg.solve(own + between, e))


def _confirmations(candidates, pose_graph: PoseGraphParams) -> np.ndarray:
    """For each gated closure, how many other gated closures of neighbouring keyframes agree."""
    n = len(candidates)
    counts = np.zeros(n, np.int64)
    reach = pose_graph.confirm_keyframes
    for a in range(n):
        ia, ja, ea = candidates[a]
        for b in range(n):
            if a == b:
                continue
            ib, jb, eb = candidates[b]
            if abs(ia - ib) > reach or abs(ja - jb) > reach:
                continue
            if (math.hypot(ea[0] - eb[0], ea[1] - eb[1]) <= pose_graph.confirm_m
                    and abs(math.degrees(float(wrap_angle(ea[2] - eb[2])))) <= pose_graph.confirm_deg):
                counts[a] += 1
    return counts


#: Rounds of closure gating, each against the poses solved with the closures accepted before.
CLOSURE_ROUNDS = 3

#: Strongest descriptors per keyframe and Hamming limits of the appearance votes.
RETRIEVAL_FEATURES, RETRIEVAL_NEIGHBOURS, RETRIEVAL_MAX_DISTANCE = 128, 4, 64


def _retrieved_pairs(images, f, component, taken, per_keyframe: int, params) -> list:
    """``(i, j)``: for each keyframe j, the earlier keyframes of its component it votes for most.

    Votes as the localizer's shortlist counts them (one per descriptor and
    keyframe among the nearest stacked descriptors,
    :class:`kfcore.mapping.retrieval.VoteIndex`), keyframes next to j left out.
    """
    k = len(images)
    if per_keyframe <= 0 or k < 4 or getattr(params, "feature_type", "orb") != "orb":
        return []
    descs, owners = [], []
    for n in range(k):
        feats = f(n)
        if feats.descriptors is None or not len(feats):
            continue
        keep = np.argsort(-feats.response, kind="stable")[:RETRIEVAL_FEATURES]
        descs.append(feats.descriptors[np.sort(keep)])
        owners.append(np.full(len(keep), n, np.int32))
    if not descs:
        return []
    stacked = np.ascontiguousarray(np.vstack(descs))
    index = VoteIndex(stacked, np.concatenate(owners), k, method="flat")
    out = []
    for j, (d, o) in enumerate(zip(descs, owners)):
        jj = int(o[0])
        votes = index.votes(d, neighbours=RETRIEVAL_NEIGHBOURS,
                            max_distance=RETRIEVAL_MAX_DISTANCE).astype(np.float64)
        votes[max(0, jj - 2):] = -1                         # itself, its neighbours, later ones
        votes[component != component[jj]] = -1
        for i in np.argsort(-votes, kind="stable")[:per_keyframe]:
            if votes[i] > 0 and (int(i), jj) not in taken:
                out.append((int(i), jj))
    return out


def refine_poses(images, camera: Camera, params, poses, links, segments, *,
                 pose_graph: PoseGraphParams | None = None, features=None,
                 workers: int = 1, anchor_links=(), find_closures: bool = True,
                 keyframe_scale=None) -> PoseGraphResult:
    """Verified loop closures, a robust SE(2) pose graph and the marginal covariances.

    Candidates: each keyframe is matched with up to ``pose_graph.max_candidates``
    earlier, non-consecutive keyframes joined to it (same segment, or
    segments joined by an anchor) whose chained positions are within
    ``pose_graph.max_distance_m``, and with the ``pose_graph.max_retrieved``
    earlier ones its descriptors vote for most wherever they are (appearance
    retrieval). A match becomes a closure only when

    1. it has a fit with ``min_points`` ceiling points and a similarity of at
       least ``min_similarity_share`` of the median of the chain links;
    2. it agrees with the chained poses within ``gate_m`` / ``gate_deg`` and
       within ``chi2_gate`` under the chain's uncertainty (a closure that
       would move keyframes far beyond their uncertainty is rejected);
    3. ``min_confirmations`` other closures between neighbouring keyframes ask
       the same correction of the chain (a single lucky match on a repeated
       pattern cannot close a loop).

    All chain links, anchors and closures then constrain the poses in a
    Huber least-squares fit (:func:`kfcore.mapping.graph_solver.solve_pose_graph`)
    that switches off any closure or anchor whose residual stays above
    ``chi2_gate``; the first keyframe of every unanchored segment is held.
    Every rejected closure with a fit is returned as a ``verified=False``
    link whose note says why.

    Parameters
    ----------
    images : array_like, (K, H, W) uint8
    camera : Camera
    params : kfcore.MatchParams
    poses : array_like, (K, 3)
        The chained global poses.
    links : list of MapLink
        The chain links (``dst == src + 1``; others are ignored).
    segments : array_like, (K,)
    pose_graph : PoseGraphParams, optional
    features : dict, optional
        Keyframe index -> precomputed features (filled with those computed).
    workers : int or Executor
        Forked processes for the candidate matches, or an executor
        (:mod:`kfcore.mapping.executor`; same result).
    anchor_links : sequence of MapLink
        Verified links joining a later segment's first keyframe to an earlier one.
    find_closures : bool
        Look for loop closures (False: only the chain and anchors are solved,
        for the covariances).
    keyframe_scale : array_like, (K,), optional
        Metric scale of each keyframe's place (wheel odometry); a closure's
        translation is multiplied by the mean of its two keyframes' (the
        ``links`` and ``anchor_links`` given are scaled already).

    Returns
    -------
    PoseGraphResult
    """
    pose_graph = PoseGraphParams() if pose_graph is None else pose_graph
    if not isinstance(pose_graph, PoseGraphParams):
        raise ValueError(f"pose_graph must be a PoseGraphParams, got {type(pose_graph).__name__}")
    poses = np.asarray(poses, dtype=np.float64).copy()
    segments = np.asarray(segments)
    k = len(poses)
    sigma_h = math.radians(pose_graph.sigma_deg)
    base = [l for l in links if l.dst == l.src + 1 and l.verified]
    anchors = [l for l in anchor_links if l.verified]
    gauges = _segment_gauges(segments, anchors)
    fixed = base + anchors

    def solve(use, switchable):
        edges = np.array([[l.src, l.dst] for l in use], np.int64).reshape(-1, 2)
        meas = np.array([l.relative_pose for l in use], np.float64).reshape(-1, 3)
        weights = np.tile([1.0 / pose_graph.sigma_m, 1.0 / sigma_h], (len(use), 1))
        return solve_pose_graph(poses, edges, meas, weights, gauges=gauges,
                                switchable=switchable, chi2_gate=pose_graph.chi2_gate)

    chain = solve(fixed, [l.kind == "anchor" for l in fixed])
    if not find_closures or k < 3 or not base:
        return _result(chain, fixed, [], [], 0, 0, {})
    max_distance_m = pose_graph.max_distance_m
    if max_distance_m is None:
        # half the ceiling footprint's smaller side: such keyframes overlap a lot
        sx, sy = camera.pixels_per_metre
        max_distance_m = 0.5 * min(camera.width / sx, camera.height / sy)
    component = link_components(k, fixed)
    med_s = float(np.median([l.similarity for l in base]))
    feats = features if features is not None else {}

    def f(n):
        if n not in feats:
            feats[n] = compute_features(images[n], params)
        return feats[n]

    linked = {(l.src, l.dst) for l in fixed}
    pairs = []
    for j in range(2, k):
        same = np.flatnonzero(component[:j - 1] == component[j])
        if same.size == 0:
            continue
        d = np.hypot(*(chain.poses[same, :2] - chain.poses[j, :2]).T)
        near = same[d <= max_distance_m]
        near = near[np.argsort(d[d <= max_distance_m], kind="stable")][:pose_graph.max_candidates]
        pairs += [(i, j) for i in sorted(near.tolist()) if (i, j) not in linked]
    pairs += _retrieved_pairs(images, f, component, set(pairs) | linked,
                              pose_graph.max_retrieved, params)
    pairs = sorted(set(pairs), key=lambda p: (p[1], p[0]))
    for n in sorted({n for pair in pairs for n in pair}):
        f(n)
    outcomes = _match_pairs(images, feats, camera, params, pairs, workers=workers)
    reasons: dict = {}
    rejected = []

    def reject(link, why):
        reasons[why] = reasons.get(why, 0) + 1
        if link is not None:
            rejected.append(replace(link, verified=False, note=why))

    pending = []
    for (i, j), out in zip(pairs, outcomes):
        if out is None:
            reject(None, "no rigid fit")
            continue
        sim_, n_points, residual, rel = out
        if keyframe_scale is not None:
            rel = rel.copy()
            rel[:2] *= 0.5 * (float(keyframe_scale[i]) + float(keyframe_scale[j]))
        link = MapLink(src=i, dst=j, relative_pose=rel, n_points=n_points, residual_px=residual,
                       similarity=sim_, kind="closure")
        if sim_ < pose_graph.min_similarity_share * med_s:
            reject(link, "similarity below the share of the chain's median")
            continue
        if n_points < pose_graph.min_points:
            reject(link, "too few ceiling points")
            continue
        pending.append(link)
    # rounds: closures that agree with the current poses within their uncertainty and are
    # confirmed enter the graph; the solve with them moves the poses, and closures that
    # disagreed with the chain alone are looked at again (a long loop closes once the local
    # loops have taken the drift out), at most CLOSURE_ROUNDS times
    extra, reference, last_why = [], chain, {}
    for _round in range(CLOSURE_ROUNDS):
        gated = []
        for link in pending:
            i, j = link.src, link.dst
            e = _global_error(reference.poses[i], reference.poses[j], link.relative_pose)
            if (math.hypot(e[0], e[1]) > pose_graph.gate_m
                    or abs(math.degrees(float(e[2]))) > pose_graph.gate_deg):
                last_why[id(link)] = "disagrees with the chain beyond the gate"
                continue
            d2 = _mahalanobis(e, reference.covariances[i], reference.covariances[j],
                              reference.poses[i], pose_graph.sigma_m, sigma_h)
            if d2 > pose_graph.chi2_gate:
                last_why[id(link)] = "would move keyframes beyond their uncertainty"
                continue
            gated.append((link, e))
        accepted_errors = [(l.src, l.dst, _global_error(reference.poses[l.src],
                                                         reference.poses[l.dst],
                                                         l.relative_pose)) for l in extra]
        confirmations = _confirmations([(l.src, l.dst, e) for l, e in gated] + accepted_errors,
                                       pose_graph)[:len(gated)]
        newly = []
        for (link, _e), n_conf in zip(gated, confirmations):
            if n_conf < pose_graph.min_confirmations:
                last_why[id(link)] = "not confirmed by a neighbouring keyframe pair"
            else:
                newly.append(link)
        if not newly:
            break
        taken = {id(l) for l in newly}
        extra += [replace(l, verified=True,
                          note=f"closure: within the uncertainty, confirmed (round {_round + 1})")
                  for l in newly]
        pending = [l for l in pending if id(l) not in taken]
        use = fixed + extra
        reference = solve(use, [l.kind != "chain" for l in use])
    for link in pending:
        reject(link, last_why.get(id(link), "would move keyframes beyond their uncertainty"))
    use = fixed + extra
    graph = solve(use, [l.kind != "chain" for l in use])
    result = _result(graph, use, extra, rejected, len(pairs), sum(reasons.values()), reasons)
    result.loop_errors = loop_closure_errors(chain.poses, base, result.extra_links)
    return result


def loop_closure_errors(chain_poses, chain_links, closures, *, min_travel_m: float = 5.0
                        ) -> list[dict]:
    """How far the chain alone had drifted where each closure closes a loop (seed 003's figure).

    For every accepted closure ``i -> j`` whose keyframes are ``min_travel_m`` or
    more apart along the chain (distance travelled: the chain links' lengths
    between them), the distance between where the closure puts keyframe j and
    where the chain had it, and that distance as a share of the distance
    travelled.

    Returns
    -------
    list of dict
        ``src``, ``dst``, ``travel_m``, ``error_m``, ``share`` (error / travel).
    """
    step = np.zeros(len(chain_poses))
    for l in chain_links:
        if l.dst == l.src + 1:
            step[l.dst] = math.hypot(l.relative_pose[0], l.relative_pose[1])
    travelled = np.cumsum(step)
    out = []
    for l in closures:
        travel = float(travelled[l.dst] - travelled[l.src])
        if travel < min_travel_m:
            continue
        e = _global_error(chain_poses[l.src], chain_poses[l.dst], l.relative_pose)
        err = math.hypot(e[0], e[1])
        out.append({"src": int(l.src), "dst": int(l.dst), "travel_m": travel, "error_m": err,
                    "share": err / travel})
    return out


def _result(graph, use, extra, rejected, n_candidates, n_rejected, reasons) -> PoseGraphResult:
    """The PoseGraphResult of a solve: switched-off closures move to the rejected links."""
    off = {pos for pos, _norm in graph.switched_off}
    extra_ids = {id(link) for link in extra}
    lines = []
    kept = []
    for pos, link in enumerate(use):
        if pos in off:
            norm = dict(graph.switched_off)[pos]
            why = f"switched off by the robust solve (residual {math.sqrt(norm):.1f} sigma)"
            lines.append(f"{link.kind} {link.src}->{link.dst}: {why}")
            rejected = rejected + [replace(link, verified=False, note=why)]
            reasons = {**reasons, "switched off by the robust solve":
                       reasons.get("switched off by the robust solve", 0) + 1}
        elif id(link) in extra_ids:
            kept.append(link)
    return PoseGraphResult(graph.poses, kept, n_candidates, n_rejected + len(off),
                           graph.cost_before, graph.cost_after, covariances=graph.covariances,
                           rejected_links=rejected, reasons=reasons, switched_off=lines)
