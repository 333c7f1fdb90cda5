"""The place graph of a map inside its store: the ``places`` group.

Layout::

    MAP.zarr/places/zarr.json     a zarr 3 group; its attributes are the record

The record is the plain JSON of
:meth:`kfcore.mapping.places.PlaceGraph.to_record` (``source``, ``params``,
``cuts``, ``frame_indices``, ``place_of_keyframe``, ``places``, ``edges``)
plus ``kfmap_places`` (schema version) and ``written`` (ISO 8601 UTC). Plain
zarr reads it: ``zarr.open_group("MAP.zarr")["places"].attrs``.

Writing is atomic, as the annotation items of :mod:`kfcore.io.annotations`
are: the group is first created at a hidden temporary name and renamed into
place, and a later write replaces ``places/zarr.json`` by ``os.replace`` of a
fully written, fsynced temporary file, so a reader sees the old graph or the
new one, never half of one, and nothing else of the store is touched.

Reading validates: a ``places`` group that is not JSON, not a group, of a
newer schema, with fields of the wrong type, or made for another map (its
``frame_indices`` are not the store's ``keyframes/frame_index``: the map was
rebuilt since) is a one-line :class:`kfcore.io.store_format.StoreError`.

This module stores the record only; it does not import the mapping layer
above it. ``PlaceGraph.from_record(load_places(MAP))`` gives the graph.
"""

from __future__ import annotations

from datetime import datetime, timezone
import json
import os
from pathlib import Path
import secrets
import shutil
import warnings

import numpy as np
import zarr

from kfcore.io.atomic_swap import fsync_dir, remove_entry
from kfcore.io.store_format import StoreError, read_root_attributes

__all__ = ["PLACES_GROUP", "PLACES_SCHEMA_VERSION", "save_places", "load_places",
           "remove_places", "has_places", "carry_places"]

#: The name of the group inside the store.
PLACES_GROUP = "places"
#: The newest version of the record this software reads and writes.
PLACES_SCHEMA_VERSION = 1
#: Largest ``places/zarr.json`` read (bytes): a place graph of 100,000 keyframes is far less.
_MAX_BYTES = 64 * 1024 * 1024
_RECORD_KEYS = ("source", "params", "cuts", "frame_indices", "place_of_keyframe", "places",
                "edges")


def _write_file(path: Path, data: bytes) -> None:
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def _store_frame_indices(folder: Path, given: Path) -> np.ndarray:
    """The store's ``keyframes/frame_index`` (read with zarr; StoreError when unreadable)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            arr = zarr.open_array(str(folder / "keyframes" / "frame_index"), mode="r")
            return np.asarray(arr[...]).astype(np.int64).reshape(-1)
    except Exception as exc:  # zarr raises many kinds of errors on broken metadata
        raise StoreError(f"{given}: cannot read keyframes/frame_index to check the places "
                         f"against ({' '.join(str(exc).split())[:120]})") from None


def _record_of(graph) -> dict:
    record = graph.to_record() if hasattr(graph, "to_record") else graph
    if not isinstance(record, dict):
        raise ValueError(f"save_places needs a PlaceGraph (or its record), got "
                         f"{type(graph).__name__}")
    return record


def _check_record(record, given: Path, frame_indices: np.ndarray) -> dict:
    """The record's fields of the right types, for this store's keyframes; StoreError else."""
    def bad(why: str) -> StoreError:
        return StoreError(f"{given}: bad places group: {why}")

    if not isinstance(record, dict):
        raise bad("its attributes are not a mapping")
    tag = record.get("kfmap_places")
    version = tag.get("schema_version") if isinstance(tag, dict) else None
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise bad(f"no kfmap_places schema_version (got {tag!r})")
    if version > PLACES_SCHEMA_VERSION:
        raise bad(f"written with places schema version {version}, newer than this software reads "
                  f"({PLACES_SCHEMA_VERSION}); upgrade kfmap")
    missing = [k for k in _RECORD_KEYS if k not in record]
    if missing:
        raise bad(f"missing {', '.join(missing)}")
    k = frame_indices.size
    for key in ("frame_indices", "place_of_keyframe"):
        value = record[key]
        if not isinstance(value, list) or any(isinstance(v, bool) or not isinstance(v, int)
                                              for v in value):
            raise bad(f"{key} is not a list of integers")
        if len(value) != k:
            raise bad(f"{key} has {len(value)} values but the map has {k} keyframes")
    if record["frame_indices"] != [int(x) for x in frame_indices]:
        raise bad("it was made for another map (its keyframes are not this map's source frames; "
                  "the map was rebuilt since): find the places again (kf places MAP --write)")
    places = record["places"]
    if not isinstance(places, list) or not places:
        raise bad("places is not a non-empty list")
    for i, p in enumerate(places):
        if not (isinstance(p, dict) and isinstance(p.get("name"), str)
                and isinstance(p.get("kind"), str)):
            raise bad(f"places[{i}] is not a {{name, kind}} record of strings")
    n = len(places)
    if any(not 0 <= v < n for v in record["place_of_keyframe"]):
        raise bad(f"place_of_keyframe holds a value outside 0..{n - 1}")
    edges = record["edges"]
    if not isinstance(edges, list) or not all(isinstance(e, dict) for e in edges):
        raise bad("edges is not a list of records")
    if not isinstance(record["source"], str):
        raise bad("source is not a string")
    if not isinstance(record["params"], dict) or not isinstance(record["cuts"], list):
        raise bad("params is not a mapping or cuts not a list")
    return {key: record[key] for key in _RECORD_KEYS}


def has_places(store_path) -> bool:
    """Whether the store holds a ``places`` group (valid or not)."""
    folder, _attrs = read_root_attributes(store_path)
    return (folder / PLACES_GROUP / "zarr.json").is_file()


def save_places(store_path, graph) -> Path:
    """Store a place graph in a map store's ``places`` group (replacing the one there).

    Parameters
    ----------
    store_path : str or os.PathLike
        A map store.
    graph : PlaceGraph or dict
        The graph (its :meth:`to_record` is stored) or that record.

    Returns
    -------
    pathlib.Path
        The ``places`` group folder.

    Raises
    ------
    StoreError
        Not a map store, or the graph is not one of this map's keyframes.
    ValueError
        Not a place graph.
    """
    given = Path(store_path)
    folder, _attrs = read_root_attributes(given)
    record = dict(_record_of(graph))
    record["kfmap_places"] = {"schema_version": PLACES_SCHEMA_VERSION}
    _check_record(record, given, _store_frame_indices(folder, given))
    record["written"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
    try:
        data = json.dumps({"zarr_format": 3, "node_type": "group", "attributes": record},
                          allow_nan=False).encode("utf-8")
    except (TypeError, ValueError) as exc:
        raise ValueError(f"the place graph is not plain JSON ({exc})") from None
    group = folder / PLACES_GROUP
    if group.is_symlink() or (group.exists() and not group.is_dir()):
        raise StoreError(f"{given}: {PLACES_GROUP} is not a folder; not replacing it")
    if not group.exists():
        tmp = folder / f".{PLACES_GROUP}.{secrets.token_hex(6)}.tmp"
        tmp.mkdir()
        try:
            _write_file(tmp / "zarr.json", data)
            os.rename(tmp, group)
            fsync_dir(folder)
            return group
        except OSError:
            shutil.rmtree(tmp, ignore_errors=True)
            if not group.is_dir():   # not a concurrent writer that got there first
                raise
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    tmp_file = group / f".zarr.json.{secrets.token_hex(6)}.tmp"
    try:
        _write_file(tmp_file, data)
        os.replace(tmp_file, group / "zarr.json")
    except BaseException:
        try:
            os.unlink(tmp_file)
        except OSError:
            pass
        raise
    fsync_dir(group)
    return group


def load_places(store_path) -> dict | None:
    """The place graph record of a map store, validated; ``None`` when it has none.

    Returns
    -------
    dict or None
        ``source``, ``params``, ``cuts``, ``frame_indices``,
        ``place_of_keyframe``, ``places``, ``edges`` (give it to
        ``PlaceGraph.from_record``).

    Raises
    ------
    StoreError
        Not a map store, or a ``places`` group that is not one this software
        writes for this map (the message names the problem, on one line).
    """
    given = Path(store_path)
    folder, _attrs = read_root_attributes(given)
    group = folder / PLACES_GROUP
    meta = group / "zarr.json"
    if group.is_symlink() or meta.is_symlink():
        raise StoreError(f"{given}: bad places group: a symbolic link (a map store holds only its "
                         "own files)")
    if not group.exists():
        return None
    if not meta.is_file():
        raise StoreError(f"{given}: bad places group: {PLACES_GROUP}/zarr.json is missing")
    if meta.stat().st_size > _MAX_BYTES:
        raise StoreError(f"{given}: bad places group: {PLACES_GROUP}/zarr.json is larger than "
                         f"{_MAX_BYTES // 2**20} MiB")
    try:
        doc = json.loads(meta.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise StoreError(f"{given}: bad places group: {PLACES_GROUP}/zarr.json is not JSON "
                         f"({' '.join(str(exc).split())[:100]})") from None
    if not isinstance(doc, dict) or doc.get("zarr_format") != 3 or doc.get("node_type") != "group":
        raise StoreError(f"{given}: bad places group: {PLACES_GROUP}/zarr.json is not zarr 3 "
                         "group metadata")
    return _check_record(doc.get("attributes"), given, _store_frame_indices(folder, given))


def carry_places(old_folder, new_folder, *, unless_same_as: bytes | None = None) -> bytes | None:
    """Copy the ``places`` group of a replaced map into its new store, when it still fits.

    For :func:`kfcore.io.store_write.save_map` (before the swap, and again after
    it for a write that reached the old store meanwhile): the group is copied
    only when it is valid and its keyframes are the new store's keyframes
    (same ``keyframes/frame_index``); a map rebuilt with other keyframes
    drops it, since its places would name the wrong keyframes.

    Parameters
    ----------
    old_folder, new_folder : path
        The store folders (the new one fully written).
    unless_same_as : bytes, optional
        Skip the copy when the old ``places/zarr.json`` is still these bytes
        (what an earlier call returned).

    Returns
    -------
    bytes or None
        The ``zarr.json`` copied (or found unchanged), ``None`` when nothing
        was carried (no group, a bad one, or made for other keyframes).
    """
    old_folder, new_folder = Path(old_folder), Path(new_folder)
    meta = old_folder / PLACES_GROUP / "zarr.json"
    try:
        data = meta.read_bytes()
    except OSError:
        return None
    if unless_same_as is not None and data == unless_same_as:
        return data
    try:
        doc = json.loads(data.decode("utf-8"))
        record = doc.get("attributes") if isinstance(doc, dict) else None
        _check_record(record, new_folder, _store_frame_indices(new_folder, new_folder))
    except (ValueError, UnicodeDecodeError, AttributeError):
        return None   # StoreError is a ValueError: a bad group, or other keyframes
    save_places(new_folder, {k: v for k, v in record.items()
                             if k not in ("kfmap_places", "written")})
    return data


def remove_places(store_path) -> bool:
    """Delete the ``places`` group of a store; ``False`` if it had none."""
    folder, _attrs = read_root_attributes(store_path)
    return remove_entry(folder, PLACES_GROUP)
