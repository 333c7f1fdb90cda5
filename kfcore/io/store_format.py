"""The format of the zarr 3 map store: its layout, its schema tag, and opening a store safely.

Layout (``docs/map-store.md`` has the full description and plain zarr / xarray
examples)::

    MAP.zarr/                      root group, attrs: kfmap, camera, params, provenance
      keyframes/image              (keyframe, row, col) uint8, one chunk per keyframe
      keyframes/frame_index        (keyframe,) int64
      keyframes/pose               (keyframe, pose_component) float64: x, y (m), heading (rad)
      keyframes/segment            (keyframe,) int32
      links/src, links/dst         (link,) int64
      links/relative_pose          (link, pose_component) float64: dx, dy (m), dheading (rad)
      links/n_points               (link,) int64
      links/residual_px            (link,) float64
      links/similarity             (link,) float64
      windows/keyframe             (window,) int64
      windows/s_max                (window,) float64
      windows/chosen_frame         (window,) int64, -1 = none
      windows/reason_code          (window,) int32, attrs["categories"] = the reason strings
      windows/offsets              (window_edge,) int64, W + 1 values
      windows/frame_index          (window_sample,) int64, all windows concatenated
      windows/similarity           (window_sample,) float64, all windows concatenated
      annotations/{labels,decisions,signs,notes}/<id>   one tiny group per item

Every array carries a CRC-32C checksum codec, so a damaged chunk is an error
and never silently wrong data, and every chunk is written (no implicit fill
values), so a missing chunk file means a truncated store.

This module holds what reading and writing share: the schema constants, the
array layout, :class:`StoreError`, where a store is (:func:`resolve_store`)
and the check that a folder is a kfmap store this software reads
(:func:`read_root_attributes`). Reading is :mod:`kfcore.io.store_read`,
writing :mod:`kfcore.io.store_write`; :mod:`kfcore.io.store` is the public
module that gathers them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from kfcore.io.atomic_swap import find_leftovers

__all__ = [
    "SCHEMA_NAME",
    "SCHEMA_VERSION",
    "POSE_COMPONENTS",
    "POSE_UNITS",
    "ARRAY_LAYOUT",
    "StoreError",
    "holds_zarr_group",
    "resolve_store",
    "read_root_attributes",
]

#: The ``kfmap`` root attribute of a store: schema name and the newest version this software reads.
SCHEMA_NAME = "kfmap.keyframe_map"
SCHEMA_VERSION = 1

#: The components of ``keyframes/pose`` and ``links/relative_pose``, and their units.
POSE_COMPONENTS = ["x", "y", "heading"]
POSE_UNITS = ["m", "m", "rad"]

#: Every array of schema version 1: (group, name) -> (dimension names, dtype).
ARRAY_LAYOUT = {
    ("keyframes", "image"): (("keyframe", "row", "col"), np.uint8),
    ("keyframes", "frame_index"): (("keyframe",), np.int64),
    ("keyframes", "pose"): (("keyframe", "pose_component"), np.float64),
    ("keyframes", "segment"): (("keyframe",), np.int32),
    ("links", "src"): (("link",), np.int64),
    ("links", "dst"): (("link",), np.int64),
    ("links", "relative_pose"): (("link", "pose_component"), np.float64),
    ("links", "n_points"): (("link",), np.int64),
    ("links", "residual_px"): (("link",), np.float64),
    ("links", "similarity"): (("link",), np.float64),
    ("windows", "keyframe"): (("window",), np.int64),
    ("windows", "s_max"): (("window",), np.float64),
    ("windows", "chosen_frame"): (("window",), np.int64),
    ("windows", "reason_code"): (("window",), np.int32),
    ("windows", "offsets"): (("window_edge",), np.int64),
    ("windows", "frame_index"): (("window_sample",), np.int64),
    ("windows", "similarity"): (("window_sample",), np.float64),
}


class StoreError(ValueError):
    """A map store that cannot be read or written; the message names the path and the problem."""


def holds_zarr_group(folder) -> bool:
    """Whether ``folder`` has zarr 3 root metadata (``zarr.json``): a complete copy of a store."""
    return (Path(folder) / "zarr.json").is_file()


def resolve_store(path) -> Path:
    """The folder that holds the map at ``path``.

    That is ``path`` itself, or, when ``path`` is missing because a save was
    interrupted between its two renames (systems without ``renameat2``), the
    complete copy that save had set aside.
    """
    path = Path(path)
    if path.exists() or path.is_symlink():
        return path
    asides = sorted(find_leftovers(path, "aside"), key=lambda e: e[0].stat().st_mtime, reverse=True)
    for aside, _pid in asides:
        if holds_zarr_group(aside):
            return aside
    return path


def read_root_attributes(path) -> tuple[Path, dict]:
    """Check that ``path`` is a kfmap store this software reads; return its root attributes.

    Returns
    -------
    (Path, dict)
        The folder holding the store (see :func:`resolve_store`) and the
        root group's attributes.

    Raises
    ------
    StoreError
        Missing path, a file, not a zarr store, a zarr v2 store, a foreign
        zarr store, a newer schema version, or an unreadable root.
    """
    given = Path(path)
    folder = resolve_store(given)
    if not folder.exists():
        raise StoreError(f"{given}: no such map store")
    if not folder.is_dir():
        raise StoreError(f"{given}: is a file, not a map store (a map is a folder, e.g. MAP.zarr)")
    meta = folder / "zarr.json"
    if not meta.is_file():
        if (folder / ".zgroup").exists() or (folder / ".zarray").exists():
            raise StoreError(f"{given}: is a zarr v2 store; kfmap maps are zarr 3 stores")
        raise StoreError(f"{given}: not a zarr store (no zarr.json in the folder)")
    try:
        doc = json.loads(meta.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise StoreError(f"{given}: corrupt map store: zarr.json is unreadable ({exc})") from None
    if not isinstance(doc, dict) or doc.get("zarr_format") != 3:
        raise StoreError(f"{given}: not a zarr 3 store (zarr.json has no zarr_format 3)")
    if doc.get("node_type") != "group":
        raise StoreError(f"{given}: is a zarr array, not a kfmap map (a zarr group)")
    attrs = doc.get("attributes") or {}
    tag = attrs.get("kfmap") if isinstance(attrs, dict) else None
    if not isinstance(tag, dict) or tag.get("schema") != SCHEMA_NAME:
        raise StoreError(f"{given}: a zarr store, but not a kfmap keyframe map "
                         f"(its root has no 'kfmap' attribute with schema {SCHEMA_NAME!r})")
    version = tag.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise StoreError(f"{given}: corrupt map store: schema_version is {version!r}")
    if version > SCHEMA_VERSION:
        raise StoreError(f"{given}: written with map schema version {version}, newer than this "
                         f"software reads ({SCHEMA_VERSION}); upgrade kfmap to read it")
    return folder, attrs
