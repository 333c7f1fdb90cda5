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
"""

from __future__ import annotations

import math

import numpy as np

from kfcore.camera import compose, wrap_angle
from kfcore.keyframe_map import MapLink
from kfcore.mapping.keyframes import KeyframeExtraction
from kfcore.mapping.localization_evidence import different_place
from kfcore.mapping.params import DEFAULT_MIN_SIMILARITY
from kfcore.matching.features import compute_features
from kfcore.matching.match import match

__all__ = ["check_pose", "links_from_extraction", "chain_poses", "segment_anchors"]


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


def segment_anchors(extraction: KeyframeExtraction, camera, params, links, origin, *,
                    min_similarity: float = DEFAULT_MIN_SIMILARITY,
                    ambiguity_ratio: float = 0.7, confirm_m: float = 0.15,
                    confirm_deg: float = 3.0, separation_m: float = 0.5,
                    separation_deg: float = 30.0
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
    for n in starts:
        poses = chain_poses(n, links, seg[:n], origin=origin, anchors=anchors)
        placed = _placements(extraction, camera, params, f, n, poses, seg, main_frame)
        record = {"segment": int(seg[n]), "keyframe": int(n), "anchored_to": None,
                  "similarity": 0.0, "anchored": False}
        if not placed:
            record["note"] = ("no earlier keyframe matches: placed at the previous keyframe's "
                              "pose, this segment's poses are in a frame of their own")
            records.append(record)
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
        records.append(record)
    return anchors, records, anchor_links


def _placements(extraction, camera, params, f, target, poses, seg, main_frame, *,
                before=None) -> list:
    """Where each earlier keyframe of the map's frame places keyframe ``target``, best ``S`` first.

    Keyframes ``0 .. before - 1`` (default ``target - 1``) whose segment is in
    ``main_frame`` (an unanchored segment's poses are in another frame) are
    matched with ``target``; every fit with ``S > 0`` gives ``(S, keyframe,
    global pose of target, relative pose, match)``, sorted by decreasing ``S``
    (the earlier keyframe first on equal ``S``).
    """
    placed = []
    for m in range(target if before is None else before):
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
