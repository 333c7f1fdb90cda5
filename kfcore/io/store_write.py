"""Writing a map store: :func:`save_map`, atomic, keeping the replaced map's annotations.

:func:`save_map` writes the whole new store beside the target and swaps it
into place (:func:`kfcore.io.atomic_swap.replace_directory`: fsync,
``renameat2(RENAME_EXCHANGE)`` or the two-rename fallback, leftovers of
killed saves tidied by the next one). A crash, a ``kill -9`` or Ctrl-C at
any point leaves either the old map or the new map, complete, at
``MAP.zarr``.

Annotation carry-over: when a map replaces another, the old map's
``annotations`` items are copied into the new store before the swap
(:func:`kfcore.io.annotations.copy_items`), and items written to the old
store while the save ran (the workbench annotates while a build saves) are
merged over after it (:func:`kfcore.io.annotations.merge_items`), once the old
copy is at a name no writer resolves any more, so that no item can reach it
after the merge read it (:func:`kfcore.io.atomic_swap.replace_directory`).
The layout written is in :mod:`kfcore.io.store_format`.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm
import zarr
from zarr.codecs import Crc32cCodec, ZstdCodec

from kfcore.io.annotations import copy_items, create_annotations_group, merge_items
from kfcore.io.atomic_swap import clean_leftovers, replace_directory
from kfcore.io.places_store import carry_places
from kfcore.io.store_format import (POSE_COMPONENTS, POSE_UNITS, SCHEMA_NAME, SCHEMA_VERSION,
                                    StoreError, holds_zarr_group, read_root_attributes)
from kfcore.keyframe_map import KeyframeMap

__all__ = ["save_map"]


# Flat chunk files (keyframes/image/c.12.0.0): one file per keyframe, no folder per chunk.
_CHUNK_KEYS = {"name": "default", "separator": "."}


def _codecs():
    return [ZstdCodec(level=3), Crc32cCodec()]


def _write_array(group, name: str, data: np.ndarray, dims, *, chunks=None, attributes=None):
    data = np.ascontiguousarray(data)
    if chunks is None:
        chunks = tuple(max(1, n) for n in data.shape)
    arr = group.create_array(name, shape=data.shape, dtype=data.dtype, chunks=chunks,
                             compressors=_codecs(), dimension_names=dims,
                             chunk_key_encoding=_CHUNK_KEYS,
                             attributes=attributes or {}, config={"write_empty_chunks": True})
    if data.size:
        arr[...] = data
    return arr


def _write_codes(group, name: str, values: list[str], dims) -> None:
    """Strings as int32 codes into ``attrs["categories"]`` ("" = none)."""
    categories = sorted(set(values) | {""})
    _write_array(group, name, np.array([categories.index(v) for v in values], np.int32), dims,
                 attributes={"categories": categories,
                             "description": "index into attrs['categories']; '' = none"})


def _write_store(kmap: KeyframeMap, folder: Path, *, progress: bool) -> None:
    k, h, w = kmap.images.shape
    root = zarr.open_group(str(folder), mode="w-", zarr_format=3, attributes={
        "kfmap": {"schema": SCHEMA_NAME, "schema_version": SCHEMA_VERSION},
        "camera": kmap.camera.to_dict(),
        "params": kmap.params,
        "provenance": kmap.provenance,
        "sessions": kmap.session_info,
    })
    pose_attrs = {"components": POSE_COMPONENTS, "units": POSE_UNITS}

    kf = root.create_group("keyframes", attributes={"description": "keyframe images and global poses"})
    images = kf.create_array("image", shape=(k, h, w), dtype=np.uint8, chunks=(1, h, w),
                             compressors=_codecs(), dimension_names=("keyframe", "row", "col"),
                             chunk_key_encoding=_CHUNK_KEYS,
                             attributes={"description": "gray keyframe images, row = v, col = u"},
                             config={"write_empty_chunks": True})
    for i in tqdm(range(k), desc="saving map", unit="kf", disable=not progress, leave=False):
        images[i] = kmap.images[i]
    _write_array(kf, "frame_index", kmap.frame_indices.astype(np.int64), ("keyframe",),
                 attributes={"description": "source frame index of each keyframe"})
    _write_array(kf, "pose", kmap.poses.astype(np.float64), ("keyframe", "pose_component"),
                 attributes={"description": "global pose", **pose_attrs})
    _write_array(kf, "segment", kmap.segments.astype(np.int32), ("keyframe",),
                 attributes={"description": "map segment (a break starts a new one)"})
    _write_array(kf, "session", kmap.session_of_keyframe.astype(np.int32), ("keyframe",),
                 attributes={"description": "session (source map) of each keyframe; root "
                                            "attrs['sessions'] describes each"})
    cov = (np.full((k, 3, 3), np.nan) if kmap.covariances is None
           else kmap.covariances.astype(np.float64))
    _write_array(kf, "covariance", cov, ("keyframe", "pose_component", "pose_component_2"),
                 attributes={"description": "covariance of each pose from the pose graph, "
                                            "NaN = unknown", **pose_attrs})

    lk = root.create_group("links", attributes={
        "description": "relative pose of keyframe dst in keyframe src's body frame"})
    L = kmap.links
    _write_array(lk, "src", np.array([x.src for x in L], np.int64), ("link",))
    _write_array(lk, "dst", np.array([x.dst for x in L], np.int64), ("link",))
    _write_array(lk, "relative_pose",
                 np.array([x.relative_pose for x in L], np.float64).reshape(len(L), 3),
                 ("link", "pose_component"), attributes=pose_attrs)
    _write_array(lk, "n_points", np.array([x.n_points for x in L], np.int64), ("link",),
                 attributes={"description": "ceiling points used by the rigid fit"})
    _write_array(lk, "residual_px", np.array([x.residual_px for x in L], np.float64), ("link",),
                 attributes={"units": "px"})
    _write_array(lk, "similarity", np.array([x.similarity for x in L], np.float64), ("link",))
    _write_codes(lk, "kind_code", [x.kind for x in L], ("link",))
    _write_array(lk, "verified", np.array([x.verified for x in L], np.bool_), ("link",),
                 attributes={"description": "the link constrains the poses (False: rejected, "
                                            "kept for the record)"})
    _write_codes(lk, "note_code", [x.note or "" for x in L], ("link",))

    wg = root.create_group("windows", attributes={
        "description": "keyframe extraction windows; window j compared "
                       "frame_index[offsets[j]:offsets[j+1]]"})
    W = kmap.windows
    categories = sorted({win.reason for win in W})
    sizes = [win.frame_indices.size for win in W]
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    _write_array(wg, "keyframe", np.array([x.keyframe for x in W], np.int64), ("window",))
    _write_array(wg, "s_max", np.array([x.s_max for x in W], np.float64), ("window",))
    _write_array(wg, "chosen_frame",
                 np.array([-1 if x.chosen_frame is None else x.chosen_frame for x in W], np.int64),
                 ("window",), attributes={"description": "source frame of the next keyframe, -1 = none"})
    _write_array(wg, "reason_code", np.array([categories.index(x.reason) for x in W], np.int32),
                 ("window",), attributes={"categories": categories,
                                          "description": "index into attrs['categories']"})
    _write_array(wg, "offsets", offsets, ("window_edge",))
    cat = (lambda parts, dt: np.concatenate(parts).astype(dt) if parts else np.zeros(0, dt))
    _write_array(wg, "frame_index", cat([x.frame_indices for x in W], np.int64), ("window_sample",))
    _write_array(wg, "similarity", cat([x.similarity for x in W], np.float64), ("window_sample",))
    _write_array(wg, "continuous",
                 cat([np.ones(x.similarity.size, bool) if x.continuous is None else x.continuous
                      for x in W], np.bool_), ("window_sample",),
                 attributes={"description": "the frame's fit continues the path from the "
                                            "keyframe (the continuity check)"})
    _write_codes(wg, "check_code", [x.check or "" for x in W], ("window",))
    create_annotations_group(folder)


# ---------------------------------------------------------------------------
# annotation carry-over
# ---------------------------------------------------------------------------
def _copy_annotations(old: Path, new: Path) -> tuple:
    """Before the swap: the old map's annotation items and its place graph (when it still
    fits the new keyframes) into the new store; their snapshots."""
    return copy_items(old, new), carry_places(old, new)


def _merge_late_annotations(old: Path, new: Path, snapshot: tuple) -> None:
    """After the swap: items (and a place graph) that reached the old store while the save ran."""
    items, places = snapshot
    with contextlib.suppress(OSError):
        merge_items(old, new, items)
    with contextlib.suppress(OSError):
        carry_places(old, new, unless_same_as=places)


# ---------------------------------------------------------------------------
# saving
# ---------------------------------------------------------------------------
def save_map(kmap: KeyframeMap, path, *, overwrite: bool = False, progress: bool = False,
             keep_annotations: bool = True) -> Path:
    """Write a keyframe map to a zarr 3 store, atomically.

    Parameters
    ----------
    kmap : KeyframeMap
        The map; validated first.
    path : str or os.PathLike
        The ``.zarr`` folder to write (its parent folder is created).
    overwrite : bool, optional
        Replace an existing kfmap store at ``path``. Anything else at
        ``path`` (a file, a foreign folder) is never replaced.
    progress : bool, optional
        Show a tqdm bar while writing the keyframe images.
    keep_annotations : bool, optional
        When replacing a map, carry its ``annotations`` group over (default),
        and its ``places`` group when the keyframes are the same
        (:func:`kfcore.io.places_store.carry_places`).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ValueError
        The map is inconsistent (:meth:`KeyframeMap.validate`).
    StoreError
        ``path`` exists and ``overwrite`` is false, or is not a kfmap store.
    """
    if not isinstance(kmap, KeyframeMap):
        raise ValueError(f"save_map needs a KeyframeMap, got {type(kmap).__name__}")
    kmap.validate()
    path = Path(path)
    if path.name in ("", ".", ".."):
        raise StoreError(f"{path}: not a usable store name")
    path.parent.mkdir(parents=True, exist_ok=True)
    clean_leftovers(path, is_complete=holds_zarr_group)
    if path.exists() or path.is_symlink():
        if not overwrite:
            raise StoreError(f"{path}: already exists; pass overwrite=True (kf: --overwrite) to "
                             "replace it")
        if path.is_symlink() or not path.is_dir():
            raise StoreError(f"{path}: exists and is not a map store folder; not replacing it")
        try:
            read_root_attributes(path)
        except StoreError as exc:
            if "newer than this software" not in str(exc):
                raise StoreError(f"{exc}; not replacing it") from None
    return replace_directory(
        path, lambda folder: _write_store(kmap, folder, progress=progress),
        before_swap=_copy_annotations if keep_annotations else None,
        after_swap=_merge_late_annotations if keep_annotations else None)
