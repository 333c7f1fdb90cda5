"""Map building and use: keyframe extraction, the global map (chaining, pose graph, assembly, mosaic), localization (with its status and evidence), the baselines and their parameters.

Layer: above :mod:`kfcore.matching`, :mod:`kfcore.keyframe_map` and :mod:`kfcore.io`; below evaluation, the CLI
and the workbench. Modules import their siblings directly, never this package."""

from kfcore.mapping.baselines import (  # noqa: F401
    every_k_indices, every_k_map, FeatureOnlyLocalizer, DEFAULT_MIN_INLIERS,
)
from kfcore.mapping.build import (  # noqa: F401
    map_params, map_from_extraction, build_map,
)
from kfcore.mapping.calibrate import (  # noqa: F401
    CalibrationParams, CalibrationPair, TiltCalibration, calibrate_tilt, rigidity_residuals,
)
from kfcore.mapping.chain import (  # noqa: F401
    check_pose, links_from_extraction, chain_poses, segment_anchors,
)
from kfcore.mapping.continuity import (  # noqa: F401
    ContinuityCheck, check_continuity, CHECK_VERIFIED,
)
from kfcore.mapping.executor import (  # noqa: F401
    Executor, SerialExecutor, ProcessExecutor, DaskExecutor, make_executor, FrameReference,
    frame_reference, FrameSelection, select_frames, CONNECT_TIMEOUT_S,
)
from kfcore.mapping.frames import (  # noqa: F401
    as_gray_uint8, iter_indexed_frames, single_threaded_opencv,
)
from kfcore.mapping.graph_solver import (  # noqa: F401
    GraphSolution, solve_pose_graph, link_residuals, link_jacobian, marginal_covariances,
    PRIOR_SIGMA,
)
from kfcore.mapping.wheel_odometry import (  # noqa: F401
    OdometryParams, OdometryPoses, read_odometry, LinkOdometryCheck, check_link_with_odometry,
    link_scale_ratios, scaled, link_scale, verify_chain_with_odometry, place_scales,
)
from kfcore.mapping.health import (  # noqa: F401
    MapHealth, map_health, position_sigma,
)
from kfcore.mapping.keyframe_selection import (  # noqa: F401
    KeyframeSelection, select_next_keyframe,
)
from kfcore.mapping.keyframes import (  # noqa: F401
    WindowStep, KeyframeExtraction, Cancelled, iter_windows,
    extract_keyframes,
)
from kfcore.mapping.localization_evidence import (  # noqa: F401
    LOCALIZED, AMBIGUOUS, NOT_LOCALIZED, STATUSES,
    MIN_POINT_SIGMA_PX, different_place, relative_pose_covariance, global_covariance,
)
from kfcore.mapping.localize import (  # noqa: F401
    FrameLocalization, Localizer, params_of_map, keyframe_scale_of_map,
)
from kfcore.mapping.localize_run import (  # noqa: F401
    LocalizationRun, localize_frames, run_from_localizations, ShortlistRecall, shortlist_recall,
)
from kfcore.mapping.mosaic import (  # noqa: F401
    Mosaic, make_mosaic, keyframe_footprints, frame_coverage, pose_frames, frame_of_segment,
    MOSAIC_MEMORY_BUDGET, MOSAIC_BYTES_PER_PIXEL,
)
from kfcore.mapping.pair_score import (  # noqa: F401
    PairScore, score_pair,
)
from kfcore.mapping.params import (  # noqa: F401
    LinkCheckParams, PoseGraphParams, LocalizerParams, DEFAULT_MIN_SIMILARITY, TrackerParams,
)
from kfcore.mapping.pose_graph import (  # noqa: F401
    PoseGraphResult, refine_poses, loop_closure_errors,
)
from kfcore.mapping.tracking import (  # noqa: F401
    Hypothesis, track_frames,
)
from kfcore.mapping.merge import (  # noqa: F401
    MergeParams, SessionPlacement, MergeResult, merge_maps, check_mergeable, camera_differences,
)
from kfcore.mapping.merge_candidates import (  # noqa: F401
    CandidatePair, CrossPair, Placement, find_placement,
)

from kfcore.mapping.places import (  # noqa: F401
    PlaceParams, Place, PlaceEdge, PlaceGraph, PLACE_KINDS, UNKNOWN_PLACE,
    places_from_labels, places_from_structure, link_weights,
)
from kfcore.mapping.place_votes import (  # noqa: F401
    place_of_localization, places_of_run, place_shares,
)

__all__ = [
    "CalibrationParams", "CalibrationPair", "TiltCalibration", "calibrate_tilt", "rigidity_residuals",
    "Executor", "SerialExecutor", "ProcessExecutor", "DaskExecutor", "make_executor",
    "FrameReference", "frame_reference", "FrameSelection", "select_frames", "CONNECT_TIMEOUT_S",
    "loop_closure_errors",
    "keyframe_scale_of_map",
    "OdometryParams", "OdometryPoses", "read_odometry", "LinkOdometryCheck",
    "check_link_with_odometry", "link_scale_ratios", "scaled", "link_scale",
    "verify_chain_with_odometry", "place_scales",
    "PlaceParams", "Place", "PlaceEdge", "PlaceGraph", "PLACE_KINDS", "UNKNOWN_PLACE", "places_from_labels", "places_from_structure", "link_weights", "place_of_localization", "places_of_run", "place_shares",
    "ContinuityCheck", "check_continuity", "CHECK_VERIFIED", "GraphSolution", "solve_pose_graph",
    "link_residuals", "link_jacobian", "marginal_covariances", "PRIOR_SIGMA", "MapHealth",
    "map_health", "position_sigma", "LinkCheckParams",
    "every_k_indices", "every_k_map", "FeatureOnlyLocalizer", "DEFAULT_MIN_INLIERS", "map_params",
    "map_from_extraction", "build_map", "check_pose", "links_from_extraction", "chain_poses",
    "segment_anchors", "as_gray_uint8", "iter_indexed_frames", "single_threaded_opencv", "KeyframeSelection",
    "select_next_keyframe", "WindowStep", "KeyframeExtraction", "Cancelled", "iter_windows",
    "extract_keyframes", "LOCALIZED", "AMBIGUOUS", "NOT_LOCALIZED", "STATUSES",
    "MIN_POINT_SIGMA_PX", "different_place", "relative_pose_covariance", "global_covariance", "FrameLocalization",
    "Localizer", "params_of_map", "LocalizationRun", "localize_frames", "ShortlistRecall",
    "shortlist_recall", "Mosaic", "make_mosaic", "keyframe_footprints", "frame_coverage", "pose_frames",
    "frame_of_segment",
    "MOSAIC_MEMORY_BUDGET", "MOSAIC_BYTES_PER_PIXEL", "PairScore", "score_pair", "PoseGraphParams",
    "LocalizerParams", "DEFAULT_MIN_SIMILARITY", "PoseGraphResult", "refine_poses",
    "run_from_localizations", "TrackerParams", "Hypothesis", "track_frames",
    "MergeParams", "SessionPlacement", "MergeResult", "merge_maps", "check_mergeable",
    "camera_differences", "CandidatePair", "CrossPair", "Placement", "find_placement",
]
