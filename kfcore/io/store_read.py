"""Reading a map store: :func:`load_map` (the whole map, checked), :func:`verify_store` and
:func:`read_store_info`.

All three run the same full check, so whatever :func:`load_map` refuses,
``kf info`` refuses too: the root metadata (:func:`kfcore.io.store_format.read_root_attributes`),
every file and folder of the store (:func:`kfcore.io.store_format.check_store_tree`: no
symbolic links, every ``zarr.json`` zarr 3 metadata), every array of the layout (dtype,
dimensions, shapes that agree), every chunk file present and read (its CRC-32C checksum), and
the records (window offsets and reasons, link endpoints, :meth:`KeyframeMap.validate`).

Every problem is a :class:`kfcore.io.store_format.StoreError` naming the path the user gave,
the file or array that is wrong (relative to the store) and what is wrong: not a store,
foreign, newer version, truncated (missing metadata, arrays or chunks), inconsistent shapes
or records, corrupt (unreadable metadata or chunks, links). The layout is in
:mod:`kfcore.io.store_format`.
"""

from __future__ import annotations

from pathlib import Path
import warnings

import numpy as np
from tqdm.auto import tqdm
import zarr

from kfcore.camera import Camera
from kfcore.io.annotations import count_items
from kfcore.io.store_format import (ARRAY_LAYOUT, StoreError, array_layout, check_store_tree,
                                    read_root_attributes)
from kfcore.keyframe_map import KeyframeMap, MapLink, SimilarityWindow

__all__ = ["load_map", "verify_store", "read_store_info"]

#: The groups of the layout (besides the root and ``annotations``).
_GROUPS = sorted({group for group, _name in ARRAY_LAYOUT})


def _reason(exc: BaseException) -> str:
    """What went wrong inside zarr, in a few words on one line."""
    text = " ".join(str(exc).split())
    if "checksum" in text.lower():
        return "CRC-32C checksum mismatch: the file is damaged"
    return (text[:160] + "...") if len(text) > 160 else (text or type(exc).__name__)


def _open_group(folder: Path, given: Path):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return zarr.open_group(str(folder), mode="r")
    except Exception as exc:  # zarr raises many kinds of errors on broken metadata
        raise StoreError(f"{given}: corrupt map store: cannot open it with zarr "
                         f"({_reason(exc)})") from None


def _check_nodes(nodes: dict, given: Path, layout: dict = ARRAY_LAYOUT) -> None:
    """The groups of the layout are groups, its arrays arrays (when they are there)."""
    for group in _GROUPS:
        if nodes.get(group, "group") != "group":
            raise StoreError(f"{given}: corrupt map store: {group}/zarr.json describes an array, "
                             "not the group it must be")
    for group, name in layout:
        key = f"{group}/{name}"
        if nodes.get(key, "array") != "array":
            raise StoreError(f"{given}: corrupt map store: {key}/zarr.json describes a group, "
                             "not an array")
    for rel, node_type in sorted(nodes.items()):
        if (rel == "annotations" or rel.startswith("annotations/")) and node_type != "group":
            raise StoreError(f"{given}: corrupt map store: {rel}/zarr.json describes an array; "
                             "annotations and their items are groups")


def _get_arrays(root, given: Path, layout: dict = ARRAY_LAYOUT) -> dict:
    found, missing = {}, []
    for (group, name), (dims, dtype) in layout.items():
        key = f"{group}/{name}"
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                arr = root[key]
        except KeyError:
            missing.append(key)
            continue
        except Exception as exc:
            raise StoreError(f"{given}: corrupt map store: cannot open {key}/zarr.json "
                             f"({_reason(exc)})") from None
        if not isinstance(arr, zarr.Array):
            raise StoreError(f"{given}: corrupt map store: {key} is a group, not an array")
        if np.dtype(arr.dtype) != np.dtype(dtype):
            raise StoreError(f"{given}: corrupt map store: {key} has dtype {arr.dtype}, "
                             f"expected {np.dtype(dtype)} ({key}/zarr.json)")
        if arr.ndim != len(dims):
            raise StoreError(f"{given}: corrupt map store: {key} has {arr.ndim} dimensions, "
                             f"expected {len(dims)} {dims} ({key}/zarr.json)")
        found[key] = arr
    if missing:
        raise StoreError(f"{given}: truncated map store: missing {', '.join(missing)}")
    return found


def _check_shapes(arrays: dict, camera: Camera, given: Path) -> None:
    def shape(key):
        return tuple(arrays[key].shape)

    k, h, w = shape("keyframes/image")
    try:
        camera.check_frame_size(w, h, name="keyframes/image", whose="the stored camera")
    except ValueError as exc:
        raise StoreError(f"{given}: inconsistent map store: {exc}") from None
    expect = {"keyframes/frame_index": (k,), "keyframes/pose": (k, 3), "keyframes/segment": (k,)}
    n_links = shape("links/src")[0]
    for name in ("dst", "n_points", "residual_px", "similarity"):
        expect[f"links/{name}"] = (n_links,)
    expect["links/relative_pose"] = (n_links, 3)
    n_windows = shape("windows/keyframe")[0]
    for name in ("s_max", "chosen_frame", "reason_code"):
        expect[f"windows/{name}"] = (n_windows,)
    expect["windows/offsets"] = (n_windows + 1,)
    n_samples = shape("windows/frame_index")[0]
    expect["windows/similarity"] = (n_samples,)
    if "links/verified" in arrays:               # schema version 2
        expect["keyframes/covariance"] = (k, 3, 3)
        for name in ("kind_code", "verified", "note_code"):
            expect[f"links/{name}"] = (n_links,)
        expect["windows/continuous"] = (n_samples,)
        expect["windows/check_code"] = (n_windows,)
    if "keyframes/session" in arrays:            # schema version 3
        expect["keyframes/session"] = (k,)
    for key, want in expect.items():
        if shape(key) != want:
            raise StoreError(f"{given}: inconsistent map store: {key} has shape {shape(key)}, "
                             f"expected {want}")


def _chunk_files(arr) -> list[tuple[tuple[int, ...], str]]:
    """``(chunk coordinates, chunk key)`` of every chunk of an array."""
    return [(coords, arr.metadata.encode_chunk_key(coords))
            for coords in np.ndindex(*arr.cdata_shape)]


def _check_chunks(arrays: dict, folder: Path, given: Path) -> None:
    """Every chunk file is there: the store writes every chunk, so a missing one is truncation."""
    for key, arr in arrays.items():
        try:
            chunks = _chunk_files(arr)
        except Exception as exc:
            raise StoreError(f"{given}: corrupt map store: cannot list the chunks of {key} "
                             f"({_reason(exc)})") from None
        missing = [name for _coords, name in chunks if not (folder / key / name).is_file()]
        if missing:
            raise StoreError(f"{given}: truncated map store: {key} has {len(chunks) - len(missing)} "
                             f"of its {len(chunks)} chunks: {key}/{missing[0]} is missing")


def _read_array(arr, key: str, given: Path, *, progress: bool = False) -> np.ndarray:
    """The whole array, read chunk by chunk so that a damaged chunk file is named."""
    out = np.empty(arr.shape, dtype=arr.dtype)
    chunks = _chunk_files(arr)
    for coords, name in tqdm(chunks, desc="reading map", unit="kf", leave=False,
                             disable=not progress):
        region = tuple(slice(c * n, min((c + 1) * n, size))
                       for c, n, size in zip(coords, arr.chunks, arr.shape))
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out[region] = arr[region]
        except Exception as exc:  # checksum, decompression, size: all mean a damaged file
            raise StoreError(f"{given}: corrupt map store: cannot read {key}/{name} "
                             f"({_reason(exc)})") from None
    return out


def _camera_from(attrs: dict, given: Path) -> Camera:
    try:
        return Camera.from_dict(attrs.get("camera") or {})
    except (TypeError, ValueError) as exc:
        raise StoreError(f"{given}: corrupt map store: bad camera attribute in zarr.json "
                         f"({exc})") from None


def _mapping_attribute(attrs: dict, name: str, given: Path) -> dict:
    value = attrs.get(name, {})
    if not isinstance(value, dict):
        raise StoreError(f"{given}: corrupt map store: the {name!r} attribute in zarr.json is a "
                         f"{type(value).__name__}, not a mapping")
    return value


def _categories(arr, given: Path, key: str = "windows/reason_code") -> list[str]:
    categories = arr.attrs.get("categories")
    if categories is None:
        raise StoreError(f"{given}: corrupt map store: {key} has no 'categories' "
                         f"attribute ({key}/zarr.json)")
    if not isinstance(categories, list) or not all(isinstance(c, str) for c in categories):
        raise StoreError(f"{given}: corrupt map store: the 'categories' of {key} "
                         f"are not a list of strings ({key}/zarr.json)")
    return categories


def _decoded(data: dict, arrays: dict, key: str, given: Path) -> list[str]:
    """The strings of a ``*_code`` array through its categories."""
    categories = _categories(arrays[key], given, key)
    codes = data[key]
    bad = np.flatnonzero((codes < 0) | (codes >= len(categories)))
    if bad.size:
        j = int(bad[0])
        raise StoreError(f"{given}: corrupt map store: {key}[{j}] = {int(codes[j])} is not one "
                         f"of the {len(categories)} categories")
    return [categories[int(c)] for c in codes]


def _check_links(data: dict, k: int, given: Path) -> None:
    for end in ("src", "dst"):
        ends = data[f"links/{end}"]
        bad = np.flatnonzero((ends < 0) | (ends >= k))
        if bad.size:
            j = int(bad[0])
            raise StoreError(f"{given}: inconsistent map store: links/{end}[{j}] = {int(ends[j])} "
                             f"is not a keyframe (the map has {k}: 0..{k - 1})")


def _windows(data: dict, categories: list[str], given: Path,
             checks: list[str] | None = None) -> list[SimilarityWindow]:
    offsets = data["windows/offsets"]
    n_samples = data["windows/frame_index"].shape[0]
    if offsets[0] != 0 or offsets[-1] != n_samples or (np.diff(offsets) < 0).any():
        raise StoreError(f"{given}: inconsistent map store: windows/offsets do not split the "
                         f"{n_samples} window samples (first {int(offsets[0])}, last "
                         f"{int(offsets[-1])})")
    windows = []
    for j in range(len(offsets) - 1):
        code = int(data["windows/reason_code"][j])
        if not 0 <= code < len(categories):
            raise StoreError(f"{given}: corrupt map store: windows/reason_code[{j}] = {code} is "
                             f"not one of the {len(categories)} categories")
        a, b = int(offsets[j]), int(offsets[j + 1])
        chosen = int(data["windows/chosen_frame"][j])
        check = checks[j] if checks is not None else ""
        windows.append(SimilarityWindow(
            keyframe=int(data["windows/keyframe"][j]), frame_indices=data["windows/frame_index"][a:b],
            similarity=data["windows/similarity"][a:b], s_max=float(data["windows/s_max"][j]),
            chosen_frame=None if chosen < 0 else chosen, reason=str(categories[code]),
            continuous=data["windows/continuous"][a:b] if check else None,
            check=check or None))
    return windows


def _read_checked(path, *, progress: bool = False) -> tuple[Path, dict, KeyframeMap]:
    """The whole check of a store; ``(folder read, root attributes, the map)``."""
    given = Path(path)
    folder, attrs = read_root_attributes(given)
    layout = array_layout(attrs["kfmap"]["schema_version"])
    _check_nodes(check_store_tree(folder, given), given, layout)
    camera = _camera_from(attrs, given)
    params = _mapping_attribute(attrs, "params", given)
    provenance = _mapping_attribute(attrs, "provenance", given)
    root = _open_group(folder, given)
    arrays = _get_arrays(root, given, layout)
    _check_shapes(arrays, camera, given)
    _check_chunks(arrays, folder, given)
    categories = _categories(arrays["windows/reason_code"], given)
    data = {key: _read_array(arr, key, given, progress=progress and key == "keyframes/image")
            for key, arr in arrays.items()}
    k = data["keyframes/image"].shape[0]
    _check_links(data, k, given)
    v2 = "links/verified" in data
    n_links = len(data["links/src"])
    kinds = _decoded(data, arrays, "links/kind_code", given) if v2 else [None] * n_links
    notes = _decoded(data, arrays, "links/note_code", given) if v2 else [""] * n_links
    verified = data["links/verified"] if v2 else np.ones(n_links, bool)
    checks = _decoded(data, arrays, "windows/check_code", given) if v2 else None
    covariances = data["keyframes/covariance"] if v2 else None
    sessions = data.get("keyframes/session")     # schema version 3; before: all session 0
    session_info = attrs.get("sessions", []) if sessions is not None else []
    if not isinstance(session_info, list):
        raise StoreError(f"{given}: corrupt map store: the 'sessions' attribute in zarr.json is "
                         f"a {type(session_info).__name__}, not a list")
    if covariances is not None and np.isnan(covariances).all():
        covariances = None
    try:
        links = [MapLink(src=int(s), dst=int(d), relative_pose=rp, n_points=int(n),
                         residual_px=float(r), similarity=float(sim), kind=kind or None,
                         verified=bool(ok), note=note or None)
                 for s, d, rp, n, r, sim, kind, ok, note in zip(
                     data["links/src"], data["links/dst"], data["links/relative_pose"],
                     data["links/n_points"], data["links/residual_px"], data["links/similarity"],
                     kinds, verified, notes)]
        kmap = KeyframeMap(camera=camera, images=data["keyframes/image"],
                           frame_indices=data["keyframes/frame_index"],
                           poses=data["keyframes/pose"], segments=data["keyframes/segment"],
                           links=links, windows=_windows(data, categories, given, checks),
                           params=params, provenance=provenance, covariances=covariances,
                           sessions=sessions, session_info=session_info)
        kmap.validate()
    except StoreError:
        raise
    except ValueError as exc:
        raise StoreError(f"{given}: inconsistent map store: {exc}") from None
    return folder, attrs, kmap


def load_map(path, *, progress: bool = False) -> KeyframeMap:
    """Read a keyframe map written by :func:`save_map`, checking all of it.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.zarr`` folder.
    progress : bool, optional
        Show a tqdm bar while reading the keyframe images.

    Returns
    -------
    KeyframeMap
        The map, validated. Annotations are read with
        :class:`kfcore.io.annotations.Annotations`.

    Raises
    ------
    StoreError
        Naming the path, the file or array that is wrong (relative to the
        store) and what is wrong: not a store, foreign, newer version,
        truncated (missing metadata, arrays or chunks), inconsistent shapes or
        records, corrupt (unreadable metadata, damaged chunks, symbolic links).
    """
    return _read_checked(path, progress=progress)[2]


def verify_store(path) -> Path:
    """Check a map store as :func:`load_map` does (every file read); return the folder checked.

    The folder is ``path`` or, after a save interrupted between its two
    renames, the complete copy it set aside
    (:func:`kfcore.io.store_format.resolve_store`).

    Raises
    ------
    StoreError
        As :func:`load_map`.
    """
    return _read_checked(path)[0]


def _stats(values: np.ndarray) -> dict | None:
    if not values.size:
        return None
    return {"min": float(values.min()), "median": float(np.median(values)),
            "max": float(values.max())}


def read_store_info(path) -> dict:
    """A summary of a map store for ``kf info``, after the full check of :func:`load_map`.

    A store that :func:`load_map` refuses is refused here with the same
    :class:`StoreError`.

    Returns
    -------
    dict
        ``path``, ``schema``, ``schema_version``, ``n_keyframes``,
        ``image_size`` (width, height), ``n_segments``, ``frame_range``,
        ``camera``, ``params``, ``provenance``, ``n_links``, ``links`` (min,
        median, max of ``n_points``, ``residual_px``, ``similarity``),
        ``n_windows``, ``annotations`` (item count per kind) and
        ``recovered_from`` (the aside copy read when a save was interrupted).
    """
    given = Path(path)
    folder, attrs, kmap = _read_checked(given)
    links = {name: _stats(np.array([getattr(lk, name) for lk in kmap.links], np.float64))
             for name in ("n_points", "residual_px", "similarity")}
    tag = attrs["kfmap"]
    return {
        "path": str(given),
        "recovered_from": None if folder == given else str(folder),
        "schema": tag["schema"],
        "schema_version": tag["schema_version"],
        "n_keyframes": len(kmap),
        "image_size": [kmap.camera.width, kmap.camera.height],
        "n_segments": int(np.unique(kmap.segments).size),
        "frame_range": [int(kmap.frame_indices.min()), int(kmap.frame_indices.max())],
        "camera": kmap.camera.to_dict(),
        "params": kmap.params,
        "provenance": kmap.provenance,
        "n_links": len(kmap.links),
        "links": links,
        "n_windows": len(kmap.windows),
        "annotations": count_items(folder),
    }
