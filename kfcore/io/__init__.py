"""Storage and input: the zarr map store, per-item annotations, frame sources, camera files and the real-data helpers.

Layer: above :mod:`kfcore.keyframe_map` and :mod:`kfcore.matching.images`; below mapping's users (CLI, workbench)."""

from kfcore.io.annotations import (  # noqa: F401
    Annotations, ANNOTATION_KINDS, CSV_COLUMNS, create_annotations_group,
    count_items, copy_items, merge_items,
)
from kfcore.io.frame_source import (  # noqa: F401
    FrameSource, VideoFrames, FolderFrames, open_frames,
    IMAGE_SUFFIXES, natural_key,
)
from kfcore.io.realdata import (  # noqa: F401
    ceiling_pairs_camera, CEILING_PAIRS, CEILING_FRAMES, README_ROTATION_DEG,
    default_ceiling_pairs_dir,
)
from kfcore.io.store import (  # noqa: F401
    SCHEMA_NAME, SCHEMA_VERSION, StoreError, save_map,
    load_map, read_store_info, resolve_store, read_root_attributes,
)

__all__ = [
    "Annotations", "ANNOTATION_KINDS", "CSV_COLUMNS", "create_annotations_group", "count_items",
    "copy_items", "merge_items", "FrameSource", "VideoFrames", "FolderFrames",
    "open_frames", "IMAGE_SUFFIXES", "natural_key", "ceiling_pairs_camera", "CEILING_PAIRS",
    "CEILING_FRAMES", "README_ROTATION_DEG", "default_ceiling_pairs_dir", "SCHEMA_NAME", "SCHEMA_VERSION",
    "StoreError", "save_map", "load_map", "read_store_info", "resolve_store",
    "read_root_attributes",
]
