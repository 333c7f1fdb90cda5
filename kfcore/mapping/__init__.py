"""Map building and use: keyframe extraction, the global map (chaining, pose graph, mosaic), localization and the baselines.

Layer: above :mod:`kfcore.matching` and :mod:`kfcore.keyframe_map`."""

from kfcore.mapping.baselines import (  # noqa: F401
    every_k_indices, every_k_map, FeatureOnlyLocalizer, DEFAULT_MIN_INLIERS,
)
from kfcore.mapping.global_map import (  # noqa: F401
    links_from_extraction, chain_poses, map_from_extraction, build_map,
    Mosaic, make_mosaic, keyframe_footprints, map_params,
    frame_coverage, refine_poses, PoseGraphResult,
)
from kfcore.mapping.keyframes import (  # noqa: F401
    KeyframeSelection, PairScore, WindowStep, KeyframeExtraction,
    Cancelled, select_next_keyframe, score_pair, iter_windows,
    extract_keyframes, as_gray_uint8, iter_indexed_frames, single_threaded_opencv,
)
from kfcore.mapping.localize import (  # noqa: F401
    DEFAULT_MIN_SIMILARITY, FrameLocalization, LocalizationRun, Localizer,
    localize_frames, shortlist_recall, ShortlistRecall, params_of_map,
)

__all__ = [
    "every_k_indices", "every_k_map", "FeatureOnlyLocalizer", "DEFAULT_MIN_INLIERS", "links_from_extraction",
    "chain_poses", "map_from_extraction", "build_map", "Mosaic", "make_mosaic",
    "keyframe_footprints", "map_params", "frame_coverage", "refine_poses", "PoseGraphResult",
    "KeyframeSelection", "PairScore", "WindowStep", "KeyframeExtraction", "Cancelled",
    "select_next_keyframe", "score_pair", "iter_windows", "extract_keyframes", "as_gray_uint8",
    "iter_indexed_frames", "single_threaded_opencv", "DEFAULT_MIN_SIMILARITY", "FrameLocalization", "LocalizationRun",
    "Localizer", "localize_frames", "shortlist_recall", "ShortlistRecall", "params_of_map",
]
