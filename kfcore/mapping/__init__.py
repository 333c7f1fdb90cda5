"""Map building and use: keyframe extraction, the global map (chaining, pose graph, assembly, mosaic), localization (with its status and evidence), the baselines and their parameters.

Layer: above :mod:`kfcore.matching`, :mod:`kfcore.keyframe_map` and :mod:`kfcore.io`; below evaluation, the CLI
and the workbench. Modules import their siblings directly, never this package."""

from kfcore.mapping.baselines import (  # noqa: F401
    every_k_indices, every_k_map, FeatureOnlyLocalizer, DEFAULT_MIN_INLIERS,
)
from kfcore.mapping.build import (  # noqa: F401
    map_params, map_from_extraction, build_map,
)
from kfcore.mapping.chain import (  # noqa: F401
    check_pose, links_from_extraction, chain_poses, segment_anchors,
)
from kfcore.mapping.frames import (  # noqa: F401
    as_gray_uint8, iter_indexed_frames, single_threaded_opencv,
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
    FrameLocalization, Localizer, params_of_map,
)
from kfcore.mapping.localize_run import (  # noqa: F401
    LocalizationRun, localize_frames, ShortlistRecall, shortlist_recall,
)
from kfcore.mapping.mosaic import (  # noqa: F401
    Mosaic, make_mosaic, keyframe_footprints, frame_coverage,
    MOSAIC_MEMORY_BUDGET, MOSAIC_BYTES_PER_PIXEL,
)
from kfcore.mapping.pair_score import (  # noqa: F401
    PairScore, score_pair,
)
from kfcore.mapping.params import (  # noqa: F401
    PoseGraphParams, LocalizerParams, DEFAULT_MIN_SIMILARITY,
)
from kfcore.mapping.pose_graph import (  # noqa: F401
    PoseGraphResult, refine_poses,
)

__all__ = [
    "every_k_indices", "every_k_map", "FeatureOnlyLocalizer", "DEFAULT_MIN_INLIERS", "map_params",
    "map_from_extraction", "build_map", "check_pose", "links_from_extraction", "chain_poses",
    "segment_anchors", "as_gray_uint8", "iter_indexed_frames", "single_threaded_opencv", "KeyframeSelection",
    "select_next_keyframe", "WindowStep", "KeyframeExtraction", "Cancelled", "iter_windows",
    "extract_keyframes", "LOCALIZED", "AMBIGUOUS", "NOT_LOCALIZED", "STATUSES",
    "MIN_POINT_SIGMA_PX", "different_place", "relative_pose_covariance", "global_covariance", "FrameLocalization",
    "Localizer", "params_of_map", "LocalizationRun", "localize_frames", "ShortlistRecall",
    "shortlist_recall", "Mosaic", "make_mosaic", "keyframe_footprints", "frame_coverage",
    "MOSAIC_MEMORY_BUDGET", "MOSAIC_BYTES_PER_PIXEL", "PairScore", "score_pair", "PoseGraphParams",
    "LocalizerParams", "DEFAULT_MIN_SIMILARITY", "PoseGraphResult", "refine_poses",
]
