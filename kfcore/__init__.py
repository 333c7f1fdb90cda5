"""kfcore: the engine of keyframe maps seen by an upward-looking camera.

Pure numpy + OpenCV (+ scikit-image). Public names are listed here; the
implementation lives in one module per stage of the method
(``../shared/docs/method.md``).
"""

__version__ = "0.1.0"

from kfcore.camera import (  # noqa: F401
    Camera,
    compose,
    motion_from_relative_pose,
    relative,
    relative_pose_from_motion,
    rotation,
    wrap_angle,
)

from kfcore.params import MatchParams  # noqa: F401,E402
from kfcore.features import Features, FeatureMatches, compute_features, match_features  # noqa: F401,E402
from kfcore.ceiling_points import CeilingPoints, find_ceiling_points  # noqa: F401,E402
from kfcore.rigid_fit import RigidFit, fit_rigid, fit_rigid_robust  # noqa: F401,E402
from kfcore.overlap import Overlap, extract_overlap  # noqa: F401,E402
from kfcore.subblocks import Subblocks, rebuild_subblocks  # noqa: F401,E402
from kfcore.mismatch import classify_blocks, mismatch_threshold  # noqa: F401,E402
from kfcore.similarity import Similarity, pearson, similarity  # noqa: F401,E402
from kfcore.match import MatchResult, match  # noqa: F401,E402
from kfcore.images import read_frame, to_gray_float  # noqa: F401,E402
from kfcore.realdata import ceiling_pairs_camera  # noqa: F401,E402
from kfcore.keyframe_map import KeyframeMap, MapLink, SimilarityWindow  # noqa: F401,E402
from kfcore.store import StoreError, load_map, read_store_info, save_map  # noqa: F401,E402
from kfcore.annotations import Annotations  # noqa: F401,E402
from kfcore.frame_source import open_frames  # noqa: F401,E402
from kfcore.keyframes import (  # noqa: F401,E402
    Cancelled, KeyframeExtraction, extract_keyframes, iter_windows, select_next_keyframe)
from kfcore.global_map import Mosaic, build_map, make_mosaic, refine_poses  # noqa: F401,E402
from kfcore.localize import (  # noqa: F401,E402
    FrameLocalization, LocalizationRun, Localizer, localize_frames)
from kfcore.evaluate import evaluate, evaluate_files, read_tum, write_tum  # noqa: F401,E402
from kfcore.baselines import FeatureOnlyLocalizer, every_k_map  # noqa: F401,E402
