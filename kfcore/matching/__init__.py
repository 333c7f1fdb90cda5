"""The matching stages of one image pair (method.md, steps 1-7) and :func:`match`, which runs them.

Layer: above :mod:`kfcore.camera`; below mapping, io, evaluation and the CLI.
Modules import their siblings directly, never this package."""

from kfcore.matching.ceiling_points import (  # noqa: F401
    CeilingPoints, find_ceiling_points, isotropic_offsets, greedy_consistent_set,
)
from kfcore.matching.features import (  # noqa: F401
    Features, FeatureMatches, compute_features, match_features,
)
from kfcore.matching.images import (  # noqa: F401
    to_gray_float, working_size, working_image, check_same_size,
    check_frame_matches_camera, read_frame, MIN_SIDE,
)
from kfcore.matching.match import (  # noqa: F401
    MatchResult, PreparedMatch, align_match, complete_match,
    match, prepare_match, prepare_overlap, working_camera,
)
from kfcore.matching.mismatch import (  # noqa: F401
    mismatch_threshold, classify_blocks, block_thresholds,
)
from kfcore.matching.overlap import (  # noqa: F401
    Overlap, extract_overlap, coverage_mask, blocks_possibly_inside,
)
from kfcore.matching.params import (  # noqa: F401
    MatchParams, FEATURE_TYPES, MATCHERS, SAD_METHODS,
)
from kfcore.matching.rectify import (  # noqa: F401
    Rectifier, rectifier_for, level_homography,
)
from kfcore.matching.batch_matches import (  # noqa: F401
    match_features_many, batched_matching_applies,
)
from kfcore.matching.rigid_fit import (  # noqa: F401
    RigidFit, fit_rigid, fit_rigid_robust,
)
from kfcore.matching.sad import (  # noqa: F401
    BlockSearch, BlockSearcher, search_blocks, METHODS,
)
from kfcore.matching.sad_inputs import (  # noqa: F401
    candidate_positions_ok,
)
from kfcore.matching.sad_tables import (  # noqa: F401
    ImageTables,
)
from kfcore.matching.similarity import (  # noqa: F401
    Similarity, pearson, similarity,
)
from kfcore.matching.subblocks import (  # noqa: F401
    Subblocks, SearchableBlocks, block_grid, rebuild_subblocks,
    searchable_blocks, gather_blocks, STATUSES,
)
from kfcore.matching.trust import (  # noqa: F401
    FitTrust, ceiling_spread, block_correlations, check_fit_trust,
)

__all__ = [
    "Rectifier", "rectifier_for", "level_homography",
    "CeilingPoints", "find_ceiling_points", "isotropic_offsets", "greedy_consistent_set", "Features",
    "FeatureMatches", "compute_features", "match_features", "match_features_many",
    "batched_matching_applies", "to_gray_float", "working_size",
    "working_image", "check_same_size", "check_frame_matches_camera", "read_frame", "MIN_SIDE",
    "MatchResult", "PreparedMatch", "align_match", "complete_match", "match",
    "prepare_match", "prepare_overlap", "working_camera", "mismatch_threshold", "classify_blocks",
    "block_thresholds", "Overlap", "extract_overlap", "coverage_mask", "blocks_possibly_inside",
    "MatchParams", "FEATURE_TYPES", "MATCHERS", "SAD_METHODS", "RigidFit",
    "fit_rigid", "fit_rigid_robust", "BlockSearch", "BlockSearcher", "ImageTables",
    "search_blocks", "candidate_positions_ok", "METHODS", "Similarity", "pearson",
    "similarity", "Subblocks", "SearchableBlocks", "block_grid", "rebuild_subblocks",
    "searchable_blocks", "gather_blocks", "STATUSES", "FitTrust", "ceiling_spread", "block_correlations",
    "check_fit_trust",
]
