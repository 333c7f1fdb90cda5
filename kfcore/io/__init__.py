"""Storage and input: the zarr map store, per-item annotations, frame sources, inputs, real data
(the one YAML reader, :mod:`kfcore.yaml_files`, sits below, beside the camera).

Layer: above :mod:`kfcore.keyframe_map` and :mod:`kfcore.matching.images`; below mapping's
users (CLI, workbench). :mod:`kfcore.io.store` is the public store module: it gathers the names
of store_format, store_read and store_write, which are imported here from where they are
defined."""

from kfcore.io.annotations import (  # noqa: F401
    Annotations, ANNOTATION_KINDS, CSV_COLUMNS, create_annotations_group,
    count_items, copy_items, merge_items,
)
from kfcore.io.atomic_swap import (  # noqa: F401
    replace_directory, find_leftovers, clean_leftovers, LEFTOVER_KINDS,
    fsync_dir,
)
from kfcore.io.frame_source import (  # noqa: F401
    FrameSource, VideoFrames, FolderFrames, open_frames,
    IMAGE_SUFFIXES, natural_key, decode_image_quietly,
)
from kfcore.io.inputs import (  # noqa: F401
    Input, CompanionFiles, open_input, find_companion_files,
    read_frames_table, frame_timestamps, CAMERA_FILE, SCENE_FILE,
    GROUNDTRUTH_FILE, FRAMES_TABLE_FILE,
)
from kfcore.io.rectified_frames import (  # noqa: F401
    RectifiedFrames, rectified_frames, raw_frames,
)
from kfcore.io.realdata import (  # noqa: F401
    ceiling_pairs_camera, CEILING_PAIRS, CEILING_FRAMES, README_ROTATION_DEG,
    default_ceiling_pairs_dir, CEILING_FRAME_SHA256, is_ceiling_pairs_photograph,
)
from kfcore.io.store_format import (  # noqa: F401
    SCHEMA_NAME, SCHEMA_VERSION, POSE_COMPONENTS, POSE_UNITS,
    ARRAY_LAYOUT, StoreError, holds_zarr_group, resolve_store,
    read_root_attributes, check_store_tree,
)
from kfcore.io.store_read import (  # noqa: F401
    load_map, read_store_info, verify_store,
)
from kfcore.io.store_write import (  # noqa: F401
    save_map,
)
from kfcore.io.tum import (  # noqa: F401
    Trajectory, read_tum, write_tum, yaw_to_quaternion, quaternion_to_yaw,
)

from kfcore.io.places_store import (  # noqa: F401
    PLACES_GROUP, PLACES_SCHEMA_VERSION, save_places, load_places, remove_places,
    has_places, carry_places,
)

__all__ = [
    "fsync_dir", "RectifiedFrames", "rectified_frames", "raw_frames",
    "PLACES_GROUP", "PLACES_SCHEMA_VERSION", "save_places", "load_places", "remove_places", "has_places", "carry_places",
    "Annotations", "ANNOTATION_KINDS", "CSV_COLUMNS", "create_annotations_group", "count_items",
    "copy_items", "merge_items", "replace_directory", "find_leftovers", "clean_leftovers",
    "LEFTOVER_KINDS", "FrameSource", "VideoFrames", "FolderFrames", "open_frames",
    "IMAGE_SUFFIXES", "natural_key", "decode_image_quietly", "Input", "CompanionFiles", "open_input",
    "find_companion_files", "read_frames_table", "frame_timestamps", "CAMERA_FILE", "SCENE_FILE",
    "GROUNDTRUTH_FILE", "FRAMES_TABLE_FILE", "ceiling_pairs_camera", "CEILING_PAIRS", "CEILING_FRAMES",
    "README_ROTATION_DEG", "default_ceiling_pairs_dir", "CEILING_FRAME_SHA256",
    "is_ceiling_pairs_photograph", "SCHEMA_NAME", "SCHEMA_VERSION", "POSE_COMPONENTS",
    "POSE_UNITS", "ARRAY_LAYOUT", "StoreError", "holds_zarr_group", "resolve_store",
    "read_root_attributes", "load_map", "read_store_info", "save_map",
    "Trajectory", "read_tum", "write_tum", "yaw_to_quaternion", "quaternion_to_yaw",
    "verify_store", "check_store_tree",
]
