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

import shlex
import sys
from typing import Callable

from kfcore.camera import Camera
from kfcore.keyframe_map import KeyframeMap, make_provenance
from kfcore.mapping.chain import chain_poses, check_pose, links_from_extraction, segment_anchors
from kfcore.mapping.frames import single_threaded_opencv
from kfcore.mapping.keyframes import Cancelled, KeyframeExtraction, extract_keyframes
from kfcore.mapping.params import PoseGraphParams
from kfcore.mapping.pose_graph import refine_poses
from kfcore.matching.params import MatchParams

__all__ = ["map_params", "map_from_extraction", "build_map"]


def map_params(params, *, window: int, ratio: float, pose_graph: PoseGraphParams | None = None,
               extra: dict | None = None) -> dict:
    """The JSON parameters a map records.

    ``match`` (the :class:`kfcore.MatchParams`), ``keyframes`` (the rule's
    ``window`` and ``ratio``), ``pose_graph`` (the
    :class:`kfcore.mapping.params.PoseGraphParams` of the loop closures, None
    when the chained poses were kept), then ``extra``.
    """
    out = {"match": params.to_dict(), "keyframes": {"window": int(window), "ratio": float(ratio)},
           "pose_graph": None if pose_graph is None else pose_graph.to_dict()}
    if extra:
        out.update(extra)
    return out


def map_from_extraction(extraction: KeyframeExtraction, camera: Camera, params, *,
                        origin=(0.0, 0.0, 0.0), provenance: dict | None = None,
                        anchor_segments: bool = True, loop_closure: bool = True,
                        pose_graph: PoseGraphParams = PoseGraphParams(),
                        workers: int = 1) -> KeyframeMap:
    """Links, global poses and the :class:`KeyframeMap` of an extraction result.

    With ``loop_closure`` (default) the chained poses are refined by
    :func:`kfcore.mapping.pose_graph.refine_poses` with ``pose_graph`` and the
    accepted extra links are added to the map's links (``dst != src + 1``);
    the map's ``params["pose_graph"]`` records ``pose_graph`` (None without
    ``loop_closure``) and its provenance the pose-graph figures under
    ``pose_graph`` (when it ran: three keyframes or more).
    """
    params = MatchParams() if params is None else params
    if not isinstance(pose_graph, PoseGraphParams):
        raise ValueError(f"pose_graph must be a PoseGraphParams, got {type(pose_graph).__name__}")
    origin = check_pose(origin, "origin")
    if len(extraction) == 0:
        raise ValueError("keyframe extraction found no keyframes")
    links = links_from_extraction(extraction)
    anchors, records = ({}, [])
    if anchor_segments:
        anchors, records = segment_anchors(extraction, camera, params, links, origin)
    poses = chain_poses(len(extraction), links, extraction.segments, origin=origin,
                        anchors=anchors)
    prov = dict(provenance or {})
    if loop_closure and len(extraction) >= 3:
        with single_threaded_opencv():
            graph = refine_poses(extraction.images, camera, params, poses, links,
                                 extraction.segments, pose_graph=pose_graph, workers=workers)
        poses = graph.poses
        links = links + graph.extra_links
        prov["pose_graph"] = {"extra_links": len(graph.extra_links),
                              "candidates": graph.n_candidates, "rejected": graph.n_rejected,
                              "cost_before": graph.cost_before, "cost_after": graph.cost_after}
    prov.setdefault("frames_read", int(extraction.frames_read))
    prov["origin"] = [float(v) for v in origin]
    prov["segment_anchors"] = records
    kmap = KeyframeMap(camera=camera, images=extraction.images,
                       frame_indices=extraction.frame_indices, poses=poses,
                       segments=extraction.segments, links=links, windows=extraction.windows,
                       params=map_params(params, window=extraction.window,
                                         ratio=extraction.ratio,
                                         pose_graph=pose_graph if loop_closure else None),
                       provenance=prov)
    return kmap.validate()


def build_map(source, camera: Camera, params=None, *, window: int = 50, ratio: float = 0.5,
              workers: int = 1, origin=(0.0, 0.0, 0.0),
              progress: Callable[[int, int | None], None] | None = None, cancel=None,
              tqdm_bar: bool = False, source_path=None, command: str | None = None,
              loop_closure: bool = True,
              pose_graph: PoseGraphParams = PoseGraphParams()) -> KeyframeMap:
    """Build a keyframe map from a study video or image folder.

    Parameters
    ----------
    source
        A :class:`kfcore.io.frame_source.FrameSource` (or anything
        :func:`kfcore.mapping.keyframes.iter_windows` accepts). Streamed once.
    camera : Camera
        The camera of the frames.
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
        For bad input (empty source, frames of another size than the camera...).
    """
    params = MatchParams() if params is None else params
    if not isinstance(pose_graph, PoseGraphParams):
        raise ValueError(f"pose_graph must be a PoseGraphParams, got {type(pose_graph).__name__}")
    origin = check_pose(origin, "origin")
    extraction = extract_keyframes(source, camera, params, window=window, ratio=ratio,
                                   workers=workers, progress=progress, cancel=cancel,
                                   tqdm_bar=tqdm_bar)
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
                               workers=workers)
