"""Reading a map store: :func:`load_map` (the whole map, checked) and :func:`read_store_info`.

Every problem is a :class:`kfcore.io.store_format.StoreError` naming the path
and what is wrong: not a store, foreign, newer version, truncated (missing
arrays or chunks), inconsistent shapes or records, corrupt (unreadable
metadata or chunks). The layout is in :mod:`kfcore.io.store_format`.
"""

from __future__ import annotations

from pathlib import Path
import warnings

import numpy as np
from tqdm.auto import tqdm
import zarr

from kfcore.camera import Camera
from kfcore.io.annotations import count_items
from kfcore.io.store_format import ARRAY_LAYOUT, StoreError, read_root_attributes
from kfcore.keyframe_map import KeyframeMap, MapLink, SimilarityWindow

__all__ = ["load_map", "read_store_info"]


def _open_group(folder: Path, given: Path):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return zarr.open_group(str(folder), mode="r")
    except Exception as exc:  # zarr raises many kinds of errors on broken metadata
        raise StoreError(f"{given}: corrupt map store: cannot open it with zarr ({exc})") from None


def _get_arrays(root, given: Path) -> dict:
    found, missing = {}, []
    for (group, name), (dims, dtype) in ARRAY_LAYOUT.items():
        key = f"{group}/{name}"
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                arr = root[key]
        except KeyError:
            missing.append(key)
            continue
        except Exception as exc:
            raise StoreError(f"{given}: corrupt map store: cannot open {key} ({exc})") from None
        if not isinstance(arr, zarr.Array):
            raise StoreError(f"{given}: corrupt map store: {key} is a group, not an array")
        if np.dtype(arr.dtype) != np.dtype(dtype):
            raise StoreError(f"{given}: corrupt map store: {key} has dtype {arr.dtype}, "
                             f"expected {np.dtype(dtype)}")
        if arr.ndim != len(dims):
            raise StoreError(f"{given}: corrupt map store: {key} has {arr.ndim} dimensions, "
                             f"expected {len(dims)} {dims}")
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
    for key, want in expect.items():
        if shape(key) != want:
            raise StoreError(f"{given}: inconsistent map store: {key} has shape {shape(key)}, "
                             f"expected {want}")


def _check_chunks(arrays: dict, given: Path) -> None:
    for key, arr in arrays.items():
        try:
            have, want = arr.nchunks_initialized, arr.nchunks
        except Exception as exc:
            raise StoreError(f"{given}: corrupt map store: cannot list the chunks of {key} "
                             f"({exc})") from None
        if have < want:
            raise StoreError(f"{given}: truncated map store: {key} has {have} of its {want} chunks")


def _read(arrays: dict, key: str, given: Path, index=slice(None)) -> np.ndarray:
    try:
        return np.asarray(arrays[key][index])
    except Exception as exc:
        raise StoreError(f"{given}: corrupt map store: cannot read {key} ({exc})") from None


def _camera_from(attrs: dict, given: Path) -> Camera:
    try:
        return Camera.from_dict(attrs.get("camera") or {})
    except (TypeError, ValueError) as exc:
        raise StoreError(f"{given}: corrupt map store: bad camera attribute ({exc})") from None


def load_map(path, *, progress: bool = False) -> KeyframeMap:
    """Read a keyframe map written by :func:`save_map`.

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
        Naming the path and what is wrong: not a store, foreign, newer
        version, truncated (missing arrays or chunks), inconsistent shapes or
        records, corrupt (unreadable metadata or chunks).
    """
    given = Path(path)
    folder, attrs = read_root_attributes(given)
    camera = _camera_from(attrs, given)
    params, provenance = attrs.get("params", {}), attrs.get("provenance", {})
    root = _open_group(folder, given)
    arrays = _get_arrays(root, given)
    _check_shapes(arrays, camera, given)
    _check_chunks(arrays, given)

    k = arrays["keyframes/image"].shape[0]
    images = np.empty(arrays["keyframes/image"].shape, np.uint8)
    for i in tqdm(range(k), desc="reading map", unit="kf", disable=not progress, leave=False):
        images[i] = _read(arrays, "keyframes/image", given, i)
    data = {key: _read(arrays, key, given) for key in arrays if key != "keyframes/image"}

    links = [MapLink(src=int(s), dst=int(d), relative_pose=rp, n_points=int(n), residual_px=float(r),
                     similarity=float(sim))
             for s, d, rp, n, r, sim in zip(data["links/src"], data["links/dst"],
                                            data["links/relative_pose"], data["links/n_points"],
                                            data["links/residual_px"], data["links/similarity"])]
    offsets = data["windows/offsets"]
    n_samples = data["windows/frame_index"].shape[0]
    if offsets[0] != 0 or offsets[-1] != n_samples or (np.diff(offsets) < 0).any():
        raise StoreError(f"{given}: inconsistent map store: windows/offsets do not split the "
                         f"{n_samples} window samples (first {int(offsets[0])}, last "
                         f"{int(offsets[-1])})")
    try:
        categories = arrays["windows/reason_code"].attrs["categories"]
    except KeyError:
        raise StoreError(f"{given}: corrupt map store: windows/reason_code has no 'categories' "
                         "attribute") from None
    windows = []
    for j in range(len(offsets) - 1):
        code = int(data["windows/reason_code"][j])
        if not 0 <= code < len(categories):
            raise StoreError(f"{given}: corrupt map store: windows/reason_code[{j}] = {code} is "
                             f"not one of the {len(categories)} categories")
        a, b = int(offsets[j]), int(offsets[j + 1])
        chosen = int(data["windows/chosen_frame"][j])
        windows.append(SimilarityWindow(
            keyframe=int(data["windows/keyframe"][j]), frame_indices=data["windows/frame_index"][a:b],
            similarity=data["windows/similarity"][a:b], s_max=float(data["windows/s_max"][j]),
            chosen_frame=None if chosen < 0 else chosen, reason=str(categories[code])))
    kmap = KeyframeMap(camera=camera, images=images, frame_indices=data["keyframes/frame_index"],
                       poses=data["keyframes/pose"], segments=data["keyframes/segment"],
                       links=links, windows=windows, params=params, provenance=provenance)
    try:
        kmap.validate()
    except ValueError as exc:
        raise StoreError(f"{given}: inconsistent map store: {exc}") from None
    return kmap


def read_store_info(path) -> dict:
    """A cheap summary of a map store for ``kf info`` (reads no images).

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
    folder, attrs = read_root_attributes(given)
    camera = _camera_from(attrs, given)
    root = _open_group(folder, given)
    arrays = _get_arrays(root, given)
    _check_shapes(arrays, camera, given)
    k = arrays["keyframes/image"].shape[0]
    segments = _read(arrays, "keyframes/segment", given)
    frames = _read(arrays, "keyframes/frame_index", given)
    links = {}
    for name in ("n_points", "residual_px", "similarity"):
        values = _read(arrays, f"links/{name}", given)
        links[name] = ({"min": float(values.min()), "median": float(np.median(values)),
                        "max": float(values.max())} if values.size else None)
    tag = attrs["kfmap"]
    return {
        "path": str(given),
        "recovered_from": None if folder == given else str(folder),
        "schema": tag["schema"],
        "schema_version": tag["schema_version"],
        "n_keyframes": int(k),
        "image_size": [camera.width, camera.height],
        "n_segments": int(np.unique(segments).size),
        "frame_range": [int(frames.min()), int(frames.max())] if frames.size else None,
        "camera": camera.to_dict(),
        "params": attrs.get("params", {}),
        "provenance": attrs.get("provenance", {}),
        "n_links": int(arrays["links/src"].shape[0]),
        "links": links,
        "n_windows": int(arrays["windows/keyframe"].shape[0]),
        "annotations": count_items(folder),
    }
