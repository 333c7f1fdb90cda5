"""Chaining the keyframes of a map: links, global poses (eq. 24) and segment anchors.

Consecutive keyframes of a segment are linked by their match: the relative
pose of keyframe ``n + 1`` in keyframe ``n``'s body frame, in metres, from
their ceiling points (:func:`kfcore.matching.match.match`). Global poses are
SE(2) compositions (:func:`kfcore.camera.compose`: the relative translation is
rotated by the *global* heading of keyframe ``n``, the reading of eq. 24 that
reproduces simulated ground truth). Every link keeps its quality: ceiling
points used, fit residual (pixels) and similarity ``S``.

The map's first keyframe sits at ``origin``. A break starts a new segment;
:func:`segment_anchors` anchors its first keyframe, when possible, by matching
it with every earlier keyframe (the best ``S > 0`` gives its pose, like a
relocalization); when nothing matches it is placed at the pose of the
previous keyframe and the record says so: poses of such a segment are then in
a frame of their own.
"""

from __future__ import annotations

import math

import numpy as np

from kfcore.camera import compose
from kfcore.keyframe_map import MapLink
from kfcore.mapping.keyframes import KeyframeExtraction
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
    for n, score in enumerate(extraction.links):
        if score is None:
            continue
        if score.relative_pose is None:   # cannot happen: a chosen frame has S > 0
            raise ValueError(f"keyframe {n + 1} was chosen without a rigid fit to keyframe {n}")
        links.append(MapLink(src=n, dst=n + 1, relative_pose=score.relative_pose,
                             n_points=score.n_points,
                             residual_px=score.residual_px if math.isfinite(score.residual_px)
                             else 0.0,
                             similarity=score.similarity))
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
    by_dst = {l.dst: l for l in links if l.dst == l.src + 1}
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


def segment_anchors(extraction: KeyframeExtraction, camera, params, links,
                    origin) -> tuple[dict[int, np.ndarray], list[dict]]:
    """Anchor each later segment on the earlier keyframe it matches best.

    Parameters
    ----------
    extraction : KeyframeExtraction
    camera : Camera
    params : kfcore.MatchParams
    links : list of MapLink
        The consecutive links (:func:`links_from_extraction`).
    origin : (3,)
        Pose of keyframe 0.

    Returns
    -------
    anchors : dict
        Keyframe index -> global pose of the first keyframe of each anchored
        segment (for :func:`chain_poses`).
    records : list of dict
        One per later segment: ``segment``, ``keyframe``, ``anchored_to``
        (None when nothing matched, with a ``note``) and ``similarity`` (the
        map's ``provenance["segment_anchors"]``).
    """
    seg = extraction.segments
    starts = [n for n in range(1, len(seg)) if seg[n] != seg[n - 1]]
    anchors, records = {}, []
    if not starts:
        return anchors, records
    feats = {}

    def f(n):
        if n not in feats:
            feats[n] = compute_features(extraction.images[n], params)
        return feats[n]

    for n in starts:
        poses = chain_poses(n, links, seg[:n], origin=origin, anchors=anchors)
        best, best_s, best_rel = None, 0.0, None
        for m in range(n):
            res = match(extraction.images[m], extraction.images[n], camera, params,
                        features_a=f(m), features_b=f(n))
            if res.relative_pose is not None and res.similarity > best_s:
                best, best_s, best_rel = m, float(res.similarity), np.asarray(res.relative_pose)
        if best is not None:
            anchors[n] = compose(poses[best], best_rel)
            records.append({"segment": int(seg[n]), "keyframe": int(n), "anchored_to": int(best),
                            "similarity": best_s})
        else:
            records.append({"segment": int(seg[n]), "keyframe": int(n), "anchored_to": None,
                            "similarity": 0.0,
                            "note": "no earlier keyframe matches: placed at the previous "
                                    "keyframe's pose, this segment's poses are in a frame "
                                    "of their own"})
    return anchors, records
