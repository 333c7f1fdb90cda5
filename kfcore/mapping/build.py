"""Assembling the global keyframe map (eq. 24) of a study video or image folder.

:func:`build_map` streams the frames once through the keyframe extraction
(:func:`kfcore.mapping.keyframes.extract_keyframes`), then
:func:`map_from_extraction` links consecutive keyframes, anchors later
segments and chains the global poses (:mod:`kfcore.mapping.chain`), refines
them with loop closures (:func:`kfcore.mapping.pose_graph.refine_poses`) and
returns a validated :class:`kfcore.keyframe_map.KeyframeMap` whose ``params``
(:func:`map_params`) and ``provenance`` say how it was made.
"""

from __future__ import annotations

from dataclasses import replace
import shlex
import sys

import numpy as np
from typing import Callable

from kfcore.camera import Camera, compose
from kfcore.keyframe_map import KeyframeMap, make_provenance
from kfcore.mapping.chain import chain_poses, check_pose, links_from_extraction, segment_anchors
from kfcore.mapping.frames import check_frames_rectified, single_threaded_opencv
from kfcore.mapping.health import map_health
from kfcore.mapping.keyframes import Cancelled, KeyframeExtraction, extract_keyframes
from kfcore.mapping.params import LinkCheckParams, PoseGraphParams
from kfcore.mapping.places import places_from_structure
from kfcore.mapping.pose_graph import refine_poses
from kfcore.mapping.wheel_odometry import (OdometryParams, OdometryPoses, link_scale,
                                           place_scales, scaled, verify_chain_with_odometry)
from kfcore.matching.params import MatchParams

__all__ = ["map_params", "map_from_extraction", "build_map"]


def map_params(params, *, window: int, ratio: float, pose_graph: PoseGraphParams | None = None,
               link_check: LinkCheckParams | None = None, extra: dict | None = None) -> dict:
    """The JSON parameters a map records.

    ``match`` (the :class:`kfcore.MatchParams`), ``keyframes`` (the rule's
    ``window`` and ``ratio``), ``pose_graph`` (the
    :class:`kfcore.mapping.params.PoseGraphParams` of the loop closures, None
    when the chained poses were kept), ``link_check`` (the
    :class:`kfcore.mapping.params.LinkCheckParams` the links were verified
    with), then ``extra``.
    """
    out = {"match": params.to_dict(), "keyframes": {"window": int(window), "ratio": float(ratio)},
           "pose_graph": None if pose_graph is None else pose_graph.to_dict(),
           "link_check": None if link_check is None else link_check.to_dict()}
    if extra:
        out.update(extra)
    return out


def _loop_share(loop_errors) -> dict | None:
    """Median and largest loop-closure error as a share of the distance travelled."""
    if not loop_errors:
        return None
    shares = [e["share"] for e in loop_errors]
    return {"closures": len(shares), "median": float(np.median(shares)),
            "max": float(np.max(shares)),
            "median_travel_m": float(np.median([e["travel_m"] for e in loop_errors]))}


def _apply_scale(extraction, camera, links, anchor_links, poses, origin, odometry,
                 odometry_params, n_rejected):
    """The metric scale of every place from the wheels, applied to the links (and re-chained)."""
    provisional = KeyframeMap(camera=camera, images=extraction.images,
                              frame_indices=extraction.frame_indices, poses=poses,
                              segments=extraction.segments, links=links + anchor_links)
    try:
        place_of = places_from_structure(provisional).place_of_keyframe
    except ValueError:                         # one keyframe: one place
        place_of = np.zeros(len(extraction), np.int64)
    scale, per_place = place_scales(place_of, links + anchor_links, extraction.frame_indices,
                                    odometry, odometry_params)
    links = [scaled(l, link_scale(l, scale)) for l in links]
    anchor_links = [scaled(l, link_scale(l, scale)) for l in anchor_links]
    anchors = {}
    for link in sorted((l for l in anchor_links if l.verified), key=lambda l: l.dst):
        before = chain_poses(link.dst, links, extraction.segments[:link.dst], origin=origin,
                             anchors=anchors)
        anchors[link.dst] = compose(before[link.src], link.relative_pose)
    poses = chain_poses(len(extraction), links, extraction.segments, origin=origin,
                        anchors=anchors)
    report = {"file": odometry.path, "params": odometry_params.to_dict(),
              "links_rejected": int(n_rejected), "place_scale": per_place,
              "keyframe_scale": [float(v) for v in scale]}
    return scale, links, anchor_links, anchors, poses, report


def map_from_extraction(extraction: KeyframeExtraction, camera: Camera, params, *,
                        origin=(0.0, 0.0, 0.0), provenance: dict | None = None,
                        anchor_segments: bool = True, loop_closure: bool = True,
                        pose_graph: PoseGraphParams = PoseGraphParams(),
                        workers: int = 1, odometry: OdometryPoses | None = None,
                        odometry_params: OdometryParams = OdometryParams()) -> KeyframeMap:
    """Links, global poses and the :class:`KeyframeMap` of an extraction result.

    With ``loop_closure`` (default) the chained poses are refined by
    :func:`kfcore.mapping.pose_graph.refine_poses` with ``pose_graph`` and the
    accepted extra links are added to the map's links (``dst != src + 1``);
    the map's ``params["pose_graph"]`` records ``pose_graph`` (None without
    ``loop_closure``) and its provenance the pose-graph figures under
    ``pose_graph`` (when it ran: three keyframes or more).

    With ``odometry`` (:mod:`kfcore.mapping.wheel_odometry`) the chain links
    the wheels disagree with are rejected (the map breaks there) and every
    link is scaled by the metric scale of its place before the pose graph;
    ``provenance["odometry"]`` records the scales.
    """
    params = MatchParams() if params is None else params
    if not isinstance(pose_graph, PoseGraphParams):
        raise ValueError(f"pose_graph must be a PoseGraphParams, got {type(pose_graph).__name__}")
    origin = check_pose(origin, "origin")
    if len(extraction) == 0:
        raise ValueError("keyframe extraction found no keyframes")
    links = links_from_extraction(extraction)
    prov = dict(provenance or {})
    if odometry is not None:
        links, segments, windows, n_rejected = verify_chain_with_odometry(
            links, extraction.frame_indices, extraction.segments, extraction.windows, odometry,
            odometry_params)
        extraction = replace(extraction, segments=segments, windows=windows)
    anchors, records, anchor_links = ({}, [], [])
    if anchor_segments:
        anchors, records, anchor_links = segment_anchors(extraction, camera, params, links,
                                                         origin)
    poses = chain_poses(len(extraction), links, extraction.segments, origin=origin,
                        anchors=anchors)
    keyframe_scale = None
    if odometry is not None:
        keyframe_scale, links, anchor_links, anchors, poses, prov["odometry"] = _apply_scale(
            extraction, camera, links, anchor_links, poses, origin, odometry, odometry_params,
            n_rejected)
    with single_threaded_opencv():
        graph = refine_poses(extraction.images, camera, params, poses, links,
                             extraction.segments, pose_graph=pose_graph, workers=workers,
                             anchor_links=anchor_links, find_closures=loop_closure,
                             keyframe_scale=keyframe_scale)
    poses = graph.poses
    switched = {(l.src, l.dst, l.kind) for l in graph.rejected_links
                if l.kind == "anchor"}
    anchor_links = [l for l in anchor_links if (l.src, l.dst, l.kind) not in switched]
    links = links + anchor_links + graph.extra_links + graph.rejected_links
    if loop_closure and len(extraction) >= 3:
        prov["pose_graph"] = {"extra_links": len(graph.extra_links),
                              "candidates": graph.n_candidates, "rejected": graph.n_rejected,
                              "rejected_reasons": graph.reasons,
                              "switched_off": graph.switched_off,
                              "loop_error_share": _loop_share(graph.loop_errors),
                              "cost_before": graph.cost_before, "cost_after": graph.cost_after}
    prov.setdefault("frames_read", int(extraction.frames_read))
    prov["origin"] = [float(v) for v in origin]
    prov["segment_anchors"] = records
    kmap = KeyframeMap(camera=camera, images=extraction.images,
                       frame_indices=extraction.frame_indices, poses=poses,
                       segments=extraction.segments, links=links, windows=extraction.windows,
                       params=map_params(params, window=extraction.window,
                                         ratio=extraction.ratio,
                                         pose_graph=pose_graph if loop_closure else None,
                                         link_check=extraction.link_check),
                       provenance=prov, covariances=graph.covariances)
    kmap.validate()
    kmap.provenance["health"] = map_health(kmap).as_dict()
    return kmap


def build_map(source, camera: Camera, params=None, *, window: int = 50, ratio: float = 0.5,
              workers: int = 1, origin=(0.0, 0.0, 0.0),
              progress: Callable[[int, int | None], None] | None = None, cancel=None,
              tqdm_bar: bool = False, source_path=None, command: str | None = None,
              loop_closure: bool = True,
              pose_graph: PoseGraphParams = PoseGraphParams(),
              link_check: LinkCheckParams = LinkCheckParams(),
              odometry: OdometryPoses | None = None,
              odometry_params: OdometryParams = OdometryParams()) -> KeyframeMap:
    """Build a keyframe map from a study video or image folder.

    Parameters
    ----------
    source
        A :class:`kfcore.io.frame_source.FrameSource` (or anything
        :func:`kfcore.mapping.keyframes.iter_windows` accepts). Streamed once.
    camera : Camera
        The camera of the frames. A camera with lens distortion or a tilt needs
        the frames rectified for it (:func:`kfcore.io.rectified_frames`).
    params : kfcore.MatchParams, optional
    window, ratio, workers
        The keyframe rule's ``W`` and ratio, and processes for the similarities.
    origin : (3,)
        Pose of the first keyframe (x m, y m, heading rad).
    progress, cancel, tqdm_bar
        As in :func:`kfcore.mapping.keyframes.extract_keyframes`.
    source_path : path, optional
        Recorded in the provenance; defaults to ``source.path`` when present.
    command : str, optional
        Recorded in the provenance; defaults to this process's command line.
    loop_closure : bool
        Refine the chained poses with loop closures
        (:func:`kfcore.mapping.pose_graph.refine_poses`).
    pose_graph : PoseGraphParams
        The tunables of the loop closures; recorded in the map's
        ``params["pose_graph"]`` (None without ``loop_closure``).
    link_check : LinkCheckParams
        The continuity check of the links (:mod:`kfcore.mapping.continuity`),
        recorded in ``params["link_check"]``.
    odometry : OdometryPoses, optional
        Wheel odometry, one pose per frame of ``source``
        (:func:`kfcore.mapping.wheel_odometry.read_odometry`): verifies the
        links and measures the metric scale of every place.
    odometry_params : OdometryParams

    Returns
    -------
    KeyframeMap
        Validated; its provenance records source path and sha256 (when the
        source can hash itself), software version, creation time and command.

    Raises
    ------
    Cancelled
        When ``cancel`` was set before the extraction finished (nothing is built).
    ValueError
        For bad input (empty source, frames of another size than the camera, the raw
        frames of a camera with optics...).
    """
    params = MatchParams() if params is None else params
    if not isinstance(pose_graph, PoseGraphParams):
        raise ValueError(f"pose_graph must be a PoseGraphParams, got {type(pose_graph).__name__}")
    origin = check_pose(origin, "origin")
    check_frames_rectified(source, camera, what="build_map")
    extraction = extract_keyframes(source, camera, params, window=window, ratio=ratio,
                                   workers=workers, progress=progress, cancel=cancel,
                                   tqdm_bar=tqdm_bar, link_check=link_check)
    if extraction.cancelled:
        raise Cancelled(f"map building cancelled after {extraction.frames_read} frames")
    if source_path is None:
        source_path = getattr(source, "path", None)
    sha = None
    if hasattr(source, "sha256"):
        try:
            sha = source.sha256()
        except (OSError, ValueError):
            sha = None
    if command is None:
        command = " ".join(shlex.quote(a) for a in sys.argv)
    prov = make_provenance(source_path, source_sha256=sha, command=command)
    return map_from_extraction(extraction, camera, params, origin=origin, provenance=prov,
                               loop_closure=loop_closure, pose_graph=pose_graph,
                               workers=workers, odometry=odometry,
                               odometry_params=odometry_params)
