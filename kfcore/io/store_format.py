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
    schema version 2 adds (a version 1 store reads with their defaults):
      keyframes/covariance         (keyframe, pose_component, pose_component_2) float64, NaN = unknown
      links/kind_code              (link,) int32, attrs["categories"] = chain / closure / anchor
      links/verified               (link,) bool: the link constrains the poses
      links/note_code              (link,) int32, attrs["categories"] = the notes ("" = none)
      windows/continuous           (window_sample,) bool: the fit continues the path (continuity check)
      windows/check_code           (window,) int32, attrs["categories"] = the checks ("" = none)
      annotations/{labels,decisions,signs,notes}/<id>   one tiny group per item
    schema version 3 adds (a version 1 or 2 store reads as one session, session 0):
      keyframes/session            (keyframe,) int32: the session (source map) of each keyframe
      root attrs["sessions"]       one record per session (its source and provenance, its placement)

Every array carries a CRC-32C checksum codec, so a damaged chunk is an error
and never silently wrong data, and every chunk is written (no implicit fill
values), so a missing chunk file means a truncated store.

A store holds only its own regular files and folders: a symbolic link (or a
pipe, a device) anywhere inside it is refused, and so is a folder without its
``zarr.json`` or a ``zarr.json`` that is not zarr 3 metadata
(:func:`check_store_tree`).

This module holds what reading and writing share: the schema constants, the
array layout, :class:`StoreError`, where a store is (:func:`resolve_store`),
the check that a folder is a kfmap store this software reads
(:func:`read_root_attributes`) and the check of every file and folder in it
(:func:`check_store_tree`). Reading is :mod:`kfcore.io.store_read`,
writing :mod:`kfcore.io.store_write`; :mod:`kfcore.io.store` is the public
module that gathers them.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import stat

import numpy as np

from kfcore.io.atomic_swap import find_leftovers

__all__ = [
    "SCHEMA_NAME",
    "SCHEMA_VERSION",
    "ARRAY_LAYOUT_V2",
    "ARRAY_LAYOUT_V3",
    "array_layout",
    "POSE_COMPONENTS",
    "POSE_UNITS",
    "ARRAY_LAYOUT",
    "StoreError",
    "holds_zarr_group",
    "resolve_store",
    "read_root_attributes",
    "check_store_tree",
]

#: The ``kfmap`` root attribute of a store: schema name and the newest version this software reads.
SCHEMA_NAME = "kfmap.keyframe_map"
SCHEMA_VERSION = 3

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

#: The arrays schema version 2 adds: (group, name) -> (dimension names, dtype).
ARRAY_LAYOUT_V2 = {
    ("keyframes", "covariance"): (("keyframe", "pose_component", "pose_component_2"), np.float64),
    ("links", "kind_code"): (("link",), np.int32),
    ("links", "verified"): (("link",), np.bool_),
    ("links", "note_code"): (("link",), np.int32),
    ("windows", "continuous"): (("window_sample",), np.bool_),
    ("windows", "check_code"): (("window",), np.int32),
}


#: The arrays schema version 3 adds: (group, name) -> (dimension names, dtype).
ARRAY_LAYOUT_V3 = {
    ("keyframes", "session"): (("keyframe",), np.int32),
}


def array_layout(schema_version: int) -> dict:
    """Every array a store of ``schema_version`` holds."""
    if schema_version < 2:
        return dict(ARRAY_LAYOUT)
    if schema_version < 3:
        return {**ARRAY_LAYOUT, **ARRAY_LAYOUT_V2}
    return {**ARRAY_LAYOUT, **ARRAY_LAYOUT_V2, **ARRAY_LAYOUT_V3}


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
    if meta.is_symlink():
        raise StoreError(f"{given}: corrupt map store: zarr.json is a symbolic link (a map store "
                         "holds only its own files)")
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


def _parse_node(meta: Path, rel: str, given: Path) -> str:
    """The ``node_type`` of one ``zarr.json``; StoreError naming it when it is not zarr 3 metadata."""
    def bad(why: str) -> StoreError:
        return StoreError(f"{given}: corrupt map store: cannot open {rel} ({why})")

    try:
        doc = json.loads(meta.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise bad(f"not JSON: {' '.join(str(exc).split())[:120]}") from None
    if not isinstance(doc, dict) or doc.get("zarr_format") != 3:
        raise bad("not zarr 3 metadata: no zarr_format 3") from None
    node_type = doc.get("node_type")
    if node_type not in ("group", "array"):
        raise bad(f"node_type is {node_type!r}, not 'group' or 'array'")
    if not isinstance(doc.get("attributes", {}), dict):
        raise bad("its attributes are not a mapping")
    return node_type


def _check_entry(entry: os.DirEntry, rel: str, given: Path) -> str:
    """``"dir"`` or ``"file"``; StoreError for a symbolic link or anything else."""
    if entry.is_symlink():
        raise StoreError(f"{given}: corrupt map store: {rel} is a symbolic link (a map store "
                         "holds only its own files)")
    mode = entry.stat(follow_symlinks=False).st_mode
    if stat.S_ISDIR(mode):
        return "dir"
    if stat.S_ISREG(mode):
        return "file"
    raise StoreError(f"{given}: corrupt map store: {rel} is not a regular file or folder")


def _entries(folder: Path) -> list[os.DirEntry]:
    try:
        with os.scandir(folder) as it:
            return sorted(it, key=lambda e: e.name)
    except FileNotFoundError:  # an annotation item removed while we walked
        return []


def _check_array_files(folder: Path, rel: str, given: Path) -> None:
    """Below an array: only regular files and folders (chunk keys may be nested)."""
    for entry in _entries(folder):
        if entry.name.startswith("."):
            continue
        sub = f"{rel}/{entry.name}"
        try:
            if _check_entry(entry, sub, given) == "dir":
                _check_array_files(Path(entry.path), sub, given)
        except FileNotFoundError:
            continue


def check_store_tree(folder, given=None) -> dict[str, str]:
    """Check every file and folder of a store; return its zarr nodes.

    Every folder (but those below an array, where chunk keys may nest) must
    hold a ``zarr.json`` that is zarr 3 metadata, and nothing in the store may
    be a symbolic link, a pipe or a device. Hidden entries (``.name``: an
    annotation write in progress) are not looked into, but may not be links.

    Parameters
    ----------
    folder : str or os.PathLike
        The store folder (see :func:`resolve_store`).
    given : str or os.PathLike, optional
        The path the user named, for messages (default ``folder``).

    Returns
    -------
    dict
        ``{relative folder: "group" or "array"}`` for every node (``""`` is
        the root).

    Raises
    ------
    StoreError
        Naming the file or folder, relative to the store, and what is wrong.
    """
    folder = Path(folder)
    given = folder if given is None else Path(given)
    nodes: dict[str, str] = {}
    todo = [(folder, "")]
    while todo:
        here, rel = todo.pop()
        prefix = f"{rel}/" if rel else ""
        subdirs, has_meta = [], False
        for entry in _entries(here):
            sub = prefix + entry.name
            try:
                kind = _check_entry(entry, sub, given)
            except FileNotFoundError:
                continue
            if entry.name.startswith("."):
                continue
            if kind == "dir":
                subdirs.append((Path(entry.path), sub))
            elif entry.name == "zarr.json":
                has_meta = True
        if not has_meta:
            if not here.exists():  # removed while we walked (an annotation item)
                continue
            raise StoreError(f"{given}: truncated map store: {prefix}zarr.json is missing "
                             f"({rel or 'the root'} is a folder without zarr metadata)")
        try:
            nodes[rel] = _parse_node(here / "zarr.json", prefix + "zarr.json", given)
        except FileNotFoundError:
            continue
        for sub_folder, sub in subdirs:
            if nodes[rel] == "array":
                _check_array_files(sub_folder, sub, given)
            else:
                todo.append((sub_folder, sub))
    return nodes
