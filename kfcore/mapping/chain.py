"""Chaining the keyframes of a map: links, global poses (eq. 24) and segment anchors.

Consecutive keyframes of a segment are linked by their match: the relative
pose of keyframe ``n + 1`` in keyframe ``n``'s body frame, in metres, from
their ceiling points (:func:`kfcore.matching.match.match`). Global poses are
SE(2) compositions (:func:`kfcore.camera.compose`: the relative translation is
rotated by the *global* heading of keyframe ``n``, the reading of eq. 24 that
reproduces simulated ground truth). Every link keeps its quality: ceiling
points used, fit residual (pixels) and similarity ``S``.

The map's first keyframe sits at ``origin``. A break starts a new segment;
:func:`segment_anchors` anchors its first keyframe only by a verified link
(above the localization threshold, unambiguous, confirmed by a second
keyframe pair, like a relocalization that must be sure); otherwise it is
placed at the pose of the previous keyframe and the record says so: poses of
such a segment are then in a frame of their own.

Broken sequences heal (issue 10): when a segment's first keyframe cannot be
anchored, every other keyframe of the segment is tried the same way, against
the earlier keyframes of the map's frame that get the most descriptor votes
(:class:`kfcore.mapping.retrieval.VoteIndex`, the localizer's shortlist); and
once every segment was tried, the segments still unanchored are tried again
against every keyframe then in the map's frame (a later segment anchored
meanwhile may overlap them), until no more segment joins. The standard is
the anchor's: ``S`` above the threshold, no other place within
``ambiguity_ratio`` of it, confirmed by a neighbouring keyframe of the
segment. The anchor link then joins the segment's first keyframe (through
the segment's own chain links to the keyframe that matched) and says which
keyframe carried it.
"""

from __future__ import annotations

import math

import numpy as np

from kfcore.camera import compose, relative, wrap_angle
from kfcore.keyframe_map import MapLink
from kfcore.mapping.keyframes import KeyframeExtraction
from kfcore.mapping.localization_evidence import different_place
from kfcore.mapping.params import DEFAULT_MIN_SIMILARITY
from kfcore.mapping.retrieval import VoteIndex
from kfcore.matching.features import compute_features
from kfcore.matching.match import match

__all__ = ["check_pose", "links_from_extraction", "chain_poses", "segment_anchors",
           "vote_shortlist", "HEAL_SHORTLIST"]

#: Earlier keyframes (most descriptor votes) a keyframe of a broken segment is matched with
#: when healing (the localizer's default shortlist).
HEAL_SHORTLIST = 8
#: Strongest descriptors per keyframe in the votes, nearest neighbours per descriptor and the
#: largest Hamming distance of a vote (those of the pose graph's closure retrieval).
_VOTE_FEATURES, _VOTE_NEIGHBOURS, _VOTE_MAX_DISTANCE = 128, 4, 64


def check_pose(pose, what: str) -> np.ndarray:
    """``pose`` as a float64 ``(x, y, heading)`` array; a ValueError naming ``what`` otherwise."""
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ValueError(f"{what} must be 3 finite numbers (x m, y m, heading rad), got {pose!r}")
    return p


def links_from_extraction(extraction: KeyframeExtraction) -> list[MapLink]:
    """One :class:`MapLink` per pair of consecutive keyframes of the same segment."""
    links = []
    checks = {w.keyframe: w.check for w in extraction.windows}
    for n, score in enumerate(extraction.links):
        if score is None:
            continue
        if score.relative_pose is None:   # cannot happen: a chosen frame has S > 0
            raise ValueError(f"keyframe {n + 1} was chosen without a rigid fit to keyframe {n}")
        links.append(MapLink(src=n, dst=n + 1, relative_pose=score.relative_pose,
                             n_points=score.n_points,
                             residual_px=score.residual_px if math.isfinite(score.residual_px)
                             else 0.0,
                             similarity=score.similarity, kind="chain", verified=True,
                             note=checks.get(n)))
    return links


def chain_poses(n_keyframes: int, links: list[MapLink], segments, *, origin=(0.0, 0.0, 0.0),
                anchors: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """Global poses by SE(2) composition along the links.

    Parameters
    ----------
    n_keyframes : int
    links : list of MapLink
        Links ``n -> n + 1`` (other links are ignored).
    segments : array_like, (K,)
        Segment of each keyframe.
    origin : (3,)
        Pose of keyframe 0.
    anchors : dict, optional
        Pose of the first keyframe of each later segment (keyframe index ->
        pose); a segment start without an anchor gets the previous keyframe's pose.

    Returns
    -------
    numpy.ndarray, (K, 3)
    """
    segments = np.asarray(segments)
    by_dst = {l.dst: l for l in links if l.dst == l.src + 1 and l.verified}
    poses = np.zeros((n_keyframes, 3))
    if n_keyframes == 0:
        return poses
    poses[0] = check_pose(origin, "origin")
    anchors = anchors or {}
    for n in range(1, n_keyframes):
        if segments[n] == segments[n - 1] and n in by_dst:
            poses[n] = compose(poses[n - 1], by_dst[n].relative_pose)
        elif n in anchors:
            poses[n] = check_pose(anchors[n], f"anchor of keyframe {n}")
        else:
            poses[n] = poses[n - 1]
    return poses


def vote_shortlist(features_of, candidates, query, size: int) -> list[int]:
    """The ``size`` keyframes of ``candidates`` with the most descriptor votes from ``query``.

    Parameters
    ----------
    features_of : callable
        Keyframe index -> :class:`kfcore.matching.features.Features`.
    candidates : sequence of int
        The keyframes to choose from.
    query : Features
        The features of the keyframe looking for a match.
    size : int
        Shortlist size.

    Returns
    -------
    list of int
        Every candidate, in order, when there are at most ``size`` of them or
        the features are not binary (SIFT: no votes, every candidate is
        matched); otherwise the ``size`` with the most votes
        (:class:`kfcore.mapping.retrieval.VoteIndex`, exhaustive, one vote per
        descriptor and keyframe), the earlier keyframe first on equal votes,
        in keyframe order.
    """
    candidates = [int(m) for m in candidates]
    if len(candidates) <= size or query.descriptors.dtype != np.uint8 or not len(query):
        return candidates
    descs, owners = [], []
    for i, m in enumerate(candidates):
        fm = features_of(m)
        if not len(fm):
            continue
        keep = np.sort(np.argsort(-fm.response, kind="stable")[:_VOTE_FEATURES])
        descs.append(fm.descriptors[keep])
        owners.append(np.full(len(keep), i, np.int32))
    if not descs:
        return candidates[:size]
    index = VoteIndex(np.ascontiguousarray(np.vstack(descs)), np.concatenate(owners),
                      len(candidates), method="brute")
    keep = np.sort(np.argsort(-query.response, kind="stable")[:_VOTE_FEATURES])
    votes = index.votes(np.ascontiguousarray(query.descriptors[keep]),
                        neighbours=_VOTE_NEIGHBOURS, max_distance=_VOTE_MAX_DISTANCE)
    best = np.sort(np.argsort(-np.asarray(votes, np.float64), kind="stable")[:size])
    return [candidates[i] for i in best]


def segment_anchors(extraction: KeyframeExtraction, camera, params, links, origin, *,
                    min_similarity: float = DEFAULT_MIN_SIMILARITY,
                    ambiguity_ratio: float = 0.7, confirm_m: float = 0.15,
                    confirm_deg: float = 3.0, separation_m: float = 0.5,
                    separation_deg: float = 30.0, heal: bool = True,
                    heal_shortlist: int = HEAL_SHORTLIST
                    ) -> tuple[dict[int, np.ndarray], list[dict], list[MapLink]]:
    """Anchor each later segment on an earlier keyframe, only when the anchor is verified.

    The first keyframe ``n`` of a later segment is matched with every earlier
    keyframe. The best match anchors the segment only when

    1. its ``S`` reaches ``min_similarity`` (the localizer's threshold: an
       anchor is a relocalization and must be as sure as one);
    2. no earlier keyframe that places ``n`` at a different place (farther
       than ``separation_m`` or turned by more than ``separation_deg``)
       reaches ``ambiguity_ratio`` of that ``S`` (identical rooms, a corridor
       that looks the same turned around);
    3. the segment's second keyframe, matched with the earlier keyframes the
       same way, lands within ``confirm_m`` / ``confirm_deg`` of where the
       anchor and the segment's own chain link put it (a second, independent
       pair agrees).

    With ``heal`` (default), a segment whose first keyframe fails is healed
    when it can be (module docstring): its other keyframes are tried against
    the ``heal_shortlist`` earlier keyframes with the most votes, then every
    segment still unanchored against the whole map's frame, by the same three
    rules (the confirmation by the next keyframe of the segment, or the
    previous one for its last keyframe).

    Otherwise the segment stays unanchored: its poses are in a frame of their
    own (placed at the previous keyframe's pose), and the record says why.

    Returns
    -------
    anchors : dict
        Keyframe index -> global pose of the first keyframe of each anchored segment.
    records : list of dict
        One per later segment: ``segment``, ``keyframe``, ``anchored_to`` (None
        when not anchored), ``similarity``, ``anchored`` and ``note``.
    anchor_links : list of MapLink
        The verified anchors (``kind="anchor"``), and the best candidate of
        every segment left unanchored (``verified=False``).
    """
    seg = extraction.segments
    starts = [n for n in range(1, len(seg)) if seg[n] != seg[n - 1]]
    anchors, records, anchor_links = {}, [], []
    if not starts:
        return anchors, records, anchor_links
    feats = {}

    def f(n):
        if n not in feats:
            feats[n] = compute_features(extraction.images[n], params)
        return feats[n]

    by_dst = {l.dst: l for l in links if l.dst == l.src + 1 and l.verified}
    sep = dict(separation_m=separation_m, separation_deg=separation_deg)
    main_frame = {0}                      # segments whose poses are in keyframe 0's frame
    rules = dict(min_similarity=min_similarity, ambiguity_ratio=ambiguity_ratio,
                 confirm_m=confirm_m, confirm_deg=confirm_deg, sep=sep,
                 shortlist=heal_shortlist)
    for n in starts:
        poses = chain_poses(n, links, seg[:n], origin=origin, anchors=anchors)
        placed = _placements(extraction, camera, params, f, n, poses, seg, main_frame)
        record = {"segment": int(seg[n]), "keyframe": int(n), "anchored_to": None,
                  "similarity": 0.0, "anchored": False, "healed_by": None}
        if not placed:
            record["note"] = ("no earlier keyframe matches: placed at the previous keyframe's "
                              "pose, this segment's poses are in a frame of their own")
            records.append(record)
            if heal:
                _heal(extraction, camera, params, f, n, poses, seg, by_dst, main_frame, anchors,
                      record, anchor_links, skip_first=True, before=n, **rules)
            continue
        best_s, best_m, best_pose, best_rel, best_res = placed[0]
        record.update(anchored_to=int(best_m), similarity=best_s)
        other = next((p for p in placed[1:] if different_place(p[2], best_pose, **sep)), None)
        why = None
        if best_s < min_similarity:
            why = (f"best match S = {best_s:.1f} (keyframe {best_m}) is below the localization "
                   f"threshold {min_similarity:g}")
        elif other is not None and other[0] >= ambiguity_ratio * best_s:
            why = (f"ambiguous: keyframe {other[1]} places it elsewhere with S = {other[0]:.1f}, "
                   f"{other[0] / best_s:.2f} of the best")
        else:
            why = _confirm_anchor(extraction, camera, params, f, n, best_pose, by_dst, poses,
                                  seg, main_frame, confirm_m, confirm_deg)
        fit = best_res.fit
        link = MapLink(src=int(best_m), dst=int(n), relative_pose=best_rel,
                       n_points=int(fit.n_points) if fit is not None else 0,
                       residual_px=float(fit.residual_px) if fit is not None
                       and math.isfinite(fit.residual_px) else 0.0,
                       similarity=best_s, kind="anchor", verified=why is None,
                       note=why or "anchor verified: above the threshold, unambiguous, "
                                   "confirmed by the segment's second keyframe")
        anchor_links.append(link)
        if why is None:
            anchors[n] = best_pose
            main_frame.add(int(seg[n]))
            record.update(anchored=True, note=link.note)
        else:
            record["note"] = (f"not anchored ({why}): placed at the previous keyframe's pose, "
                              "this segment's poses are in a frame of their own")
            if heal:
                _heal(extraction, camera, params, f, n, poses, seg, by_dst, main_frame,
                      anchors, record, anchor_links, skip_first=True, before=n, **rules)
        records.append(record)
    if heal:
        # segments still unanchored, against every keyframe now in the map's frame
        changed = True
        while changed:
            changed = False
            for record in records:
                if record["anchored"]:
                    continue
                n = record["keyframe"]
                poses = chain_poses(len(seg), links, seg, origin=origin, anchors=anchors)
                changed |= _heal(extraction, camera, params, f, n, poses, seg, by_dst,
                                 main_frame, anchors, record, anchor_links, skip_first=False,
                                 before=None, **rules)
    return anchors, records, anchor_links


def _segment_keyframes(seg, n) -> list[int]:
    """The keyframes of the segment that starts at keyframe ``n``."""
    out = [n]
    while out[-1] + 1 < len(seg) and seg[out[-1] + 1] == seg[n]:
        out.append(out[-1] + 1)
    return out


def _heal(extraction, camera, params, f, n, poses, seg, by_dst, main_frame, anchors, record,
          anchor_links, *, skip_first, before, min_similarity, ambiguity_ratio, confirm_m,
          confirm_deg, sep, shortlist) -> bool:
    """Try the keyframes of the unanchored segment starting at ``n`` as its anchor.

    Candidates: the keyframes of the map's frame (``main_frame``), before
    ``n`` when ``before`` is given, else any outside the segment; each tried
    keyframe is matched with the ``shortlist`` candidates with the most votes.
    On success the segment's start is anchored (``anchors``, ``main_frame``,
    ``record`` and ``anchor_links`` updated: a verified ``kind="anchor"`` link
    from the matched keyframe to ``n``, through the segment's chain) and True
    is returned.
    """
    members = _segment_keyframes(seg, n)
    local = {members[0]: np.zeros(3)}                 # the segment's chain, in n's frame
    for k in members[1:]:
        if k not in by_dst:
            break
        local[k] = compose(local[k - 1], by_dst[k].relative_pose)
    limit = n if before is not None else len(seg)
    pool = [m for m in range(limit) if int(seg[m]) in main_frame and int(seg[m]) != int(seg[n])]
    if not pool:
        return False
    for k in (members[1:] if skip_first else members):
        if k not in local:
            break
        placed = _placements(extraction, camera, params, f, k, poses, seg, main_frame,
                             among=vote_shortlist(f, pool, f(k), shortlist))
        if not placed or placed[0][0] < min_similarity:
            continue
        best_s, best_m, pose_k, _, best_res = placed[0]
        other = next((p for p in placed[1:] if different_place(p[2], pose_k, **sep)), None)
        if other is not None and other[0] >= ambiguity_ratio * best_s:
            continue
        nb = k + 1 if (k + 1) in local else (k - 1 if k > n else None)
        if nb is None:
            continue
        expected = compose(pose_k, relative(local[k], local[nb]))
        check = _placements(extraction, camera, params, f, nb, poses, seg, main_frame,
                            among=vote_shortlist(f, pool, f(nb), shortlist))
        if not check:
            continue
        d = math.hypot(*(check[0][2][:2] - expected[:2]))
        a = abs(math.degrees(float(wrap_angle(check[0][2][2] - expected[2]))))
        if d > confirm_m or a > confirm_deg:
            continue
        start = compose(pose_k, relative(local[k], local[n]))
        fit = best_res.fit
        note = (f"anchor verified through keyframe {k} of the segment (matched keyframe "
                f"{best_m}, S = {best_s:.1f}; confirmed by keyframe {nb}): the segment "
                "healed")
        link = MapLink(src=int(best_m), dst=int(n), relative_pose=relative(poses[best_m], start),
                       n_points=int(fit.n_points) if fit is not None else 0,
                       residual_px=float(fit.residual_px) if fit is not None
                       and math.isfinite(fit.residual_px) else 0.0,
                       similarity=best_s, kind="anchor", verified=True, note=note)
        anchor_links[:] = [l for l in anchor_links if l.dst != n] + [link]
        anchors[n] = start
        main_frame.add(int(seg[n]))
        record.update(anchored=True, anchored_to=int(best_m), similarity=best_s, note=note,
                      healed_by=int(k))
        return True
    return False


def _placements(extraction, camera, params, f, target, poses, seg, main_frame, *,
                before=None, among=None) -> list:
    """Where each earlier keyframe of the map's frame places keyframe ``target``, best ``S`` first.

    Keyframes ``0 .. before - 1`` (default ``target - 1``), or the keyframes
    ``among`` when given, whose segment is in ``main_frame`` (an unanchored
    segment's poses are in another frame) are matched with ``target``; every
    fit with ``S > 0`` gives ``(S, keyframe, global pose of target, relative
    pose, match)``, sorted by decreasing ``S`` (the earlier keyframe first on
    equal ``S``).
    """
    placed = []
    for m in (range(target if before is None else before) if among is None else among):
        if int(seg[m]) not in main_frame:
            continue
        res = match(extraction.images[m], extraction.images[target], camera, params,
                    features_a=f(m), features_b=f(target))
        if res.relative_pose is not None and res.similarity > 0:
            rel = np.asarray(res.relative_pose, np.float64)
            placed.append((float(res.similarity), m, compose(poses[m], rel), rel, res))
    placed.sort(key=lambda item: -item[0])
    return placed


def _confirm_anchor(extraction, camera, params, f, n, anchor_pose, by_dst, poses, seg,
                    main_frame, confirm_m, confirm_deg) -> str | None:
    """None when the segment's second keyframe confirms the anchor, else why not."""
    if n + 1 >= len(seg) or seg[n + 1] != seg[n] or (n + 1) not in by_dst:
        return "cannot be confirmed: the segment has a single keyframe"
    expected = compose(anchor_pose, by_dst[n + 1].relative_pose)
    placed = _placements(extraction, camera, params, f, n + 1, poses, seg, main_frame, before=n)
    best = placed[0] if placed else None
    if best is None:
        return "not confirmed: the segment's second keyframe matches no earlier keyframe"
    d = math.hypot(*(best[2][:2] - expected[:2]))
    a = abs(math.degrees(float(wrap_angle(best[2][2] - expected[2]))))
    if d > confirm_m or a > confirm_deg:
        return (f"not confirmed: the segment's second keyframe lands {d:.2f} m / {a:.1f} deg "
                "from where the anchor puts it")
    return None
