"""kfcore: the engine of keyframe maps seen by an upward-looking camera.

Pure numpy + OpenCV (+ scikit-image, scipy); no GUI imports. The floor plan
(``docs/architecture.md``), from the bottom up:

- :mod:`kfcore.camera` -- sign conventions, SE(2) composition, :class:`Camera`;
- :mod:`kfcore.parameters` -- how a tunable is declared (frozen, validated,
  its rule in the field's metadata);
- :mod:`kfcore.matching` -- the stages of one pair (features, ceiling points,
  rigid fit, overlap, subblock SAD rebuild, mismatch check, similarity) and
  :func:`match`;
- :mod:`kfcore.keyframe_map` -- the map model the builders fill and the store
  serialises;
- :mod:`kfcore.io` -- the zarr store, annotations, frame sources, inputs;
- :mod:`kfcore.mapping` -- keyframes, the global map, localization, baselines;
- :mod:`kfcore.evaluation` -- evaluation against ground truth, the report;
- :mod:`kfcore.sim` -- the simulator; :mod:`kfcore.cli` -- the ``kf`` command.

The names below are the public API: the workbench, the notebooks and the
command line use kfcore through them (or through a subpackage's ``__all__``).
"""

from kfcore.version import __version__
from kfcore.parameters import Parameters, field_rule
from kfcore.yaml_files import YamlFileError, read_yaml
from kfcore.camera import (
    CAMERA_FIELDS, OPTICS_FIELDS, Camera, compose, motion_from_relative_pose, relative, relative_pose_from_motion,
    rotation, wrap_angle,
)
from kfcore.matching import (
    CeilingPoints, FeatureMatches, Features, MatchParams, MatchResult, Overlap, RigidFit,
    Similarity, Subblocks, classify_blocks, compute_features, extract_overlap,
    find_ceiling_points, fit_rigid, fit_rigid_robust, match, match_features,
    mismatch_threshold, pearson, read_frame, rebuild_subblocks, similarity, to_gray_float,
)
from kfcore.keyframe_map import KeyframeMap, MapLink, SimilarityWindow, make_provenance
from kfcore.io import (
    Annotations, Input, StoreError, Trajectory, ceiling_pairs_camera, load_map, open_frames,
    open_input, read_store_info, read_tum, save_map, write_tum,
)
from kfcore.mapping import (
    DEFAULT_MIN_SIMILARITY, Cancelled, FeatureOnlyLocalizer, FrameLocalization, KeyframeExtraction,
    LocalizationRun, Localizer, LocalizerParams, Mosaic, PoseGraphParams, build_map, every_k_map, extract_keyframes, iter_windows,
    localize_frames, make_mosaic, refine_poses, select_next_keyframe, TrackerParams, track_frames,
)
from kfcore.evaluation import evaluate, evaluate_files

__all__ = [
    "__version__", "Parameters", "field_rule", "read_yaml", "YamlFileError",
    # camera conventions
    "Camera", "compose", "motion_from_relative_pose", "relative", "relative_pose_from_motion",
    "rotation", "wrap_angle", "CAMERA_FIELDS", "OPTICS_FIELDS",
    # matching
    "MatchParams", "Features", "FeatureMatches", "compute_features", "match_features",
    "CeilingPoints", "find_ceiling_points", "RigidFit", "fit_rigid", "fit_rigid_robust",
    "Overlap", "extract_overlap", "Subblocks", "rebuild_subblocks", "classify_blocks",
    "mismatch_threshold", "Similarity", "pearson", "similarity", "MatchResult", "match",
    "read_frame", "to_gray_float",
    # map model
    "KeyframeMap", "MapLink", "SimilarityWindow", "make_provenance",
    # io
    "StoreError", "load_map", "read_store_info", "save_map", "Annotations", "open_frames",
    "open_input", "Input", "ceiling_pairs_camera", "Trajectory", "read_tum", "write_tum",
    # mapping
    "Cancelled", "KeyframeExtraction", "extract_keyframes", "iter_windows",
    "select_next_keyframe", "Mosaic", "build_map", "make_mosaic", "refine_poses",
    "FrameLocalization", "LocalizationRun", "Localizer", "localize_frames",
    "FeatureOnlyLocalizer", "every_k_map", "PoseGraphParams", "LocalizerParams",
    "DEFAULT_MIN_SIMILARITY", "TrackerParams", "track_frames",
    # evaluation
    "evaluate", "evaluate_files",
]
