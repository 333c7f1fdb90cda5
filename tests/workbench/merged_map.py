"""A small merged map for the workbench tests: the `tiny` demo's study map and its localize run's.

The localize run's map is built in a frame of its own (origin 0, 0, 0), as another robot's
would be, and :func:`kfcore.mapping.merge_maps` places it on the study map (as
tests/mapping/test_merge.py does): two sessions, ``study.zarr`` (the reference) and
``localize.zarr`` (placed by its cross-map links).
"""

from __future__ import annotations

from pathlib import Path

from kfcore import build_map, load_map, open_frames, save_map
from kfcore.mapping import merge_maps

__all__ = ["SOURCES", "make_merged_map"]

#: The sources the merged map's sessions name.
SOURCES = ("study.zarr", "localize.zarr")


def make_merged_map(demo, folder) -> Path:
    """Merge the demo's study map with a map of its localize run into ``folder/merged.zarr``."""
    study = load_map(demo.map_path)
    other = build_map(open_frames(Path(demo.localize) / "frames"), study.camera,
                      origin=(0.0, 0.0, 0.0), command="test: the localize run in its own frame")
    result = merge_maps([study, other], sources=list(SOURCES), command="test merge")
    assert [p.status for p in result.placements] == ["reference", "placed"], result.lines()
    return save_map(result.kmap, Path(folder) / "merged.zarr")
