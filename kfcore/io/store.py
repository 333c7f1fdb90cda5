"""The zarr 3 map store: one group per keyframe map, saved atomically.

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

Atomic saving
-------------
:func:`save_map` writes the whole new store beside the target (same folder,
hidden name ``.MAP.zarr.kfmap-tmp-<pid>-<hex>``), fsyncs it, then swaps it into
place with Linux ``renameat2(RENAME_EXCHANGE)`` (one atomic step) and deletes
the old one. Where that call is missing it renames the old store aside
(``.MAP.zarr.kfmap-aside-...``), renames the new one into place and deletes
the old one; if a crash falls between the two renames, :func:`load_map` reads
the complete aside copy and the next save puts it back. A crash, a
``kill -9`` or Ctrl-C at any point leaves either the old map or the new map,
complete, at ``MAP.zarr``; leftovers are removed by the next save.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import os
from pathlib import Path
import re
import secrets
import shutil
import time
import warnings

import numpy as np

from kfcore.camera import Camera
from kfcore.keyframe_map import KeyframeMap, MapLink, SimilarityWindow

__all__ = [
    "SCHEMA_NAME",
    "SCHEMA_VERSION",
    "StoreError",
    "save_map",
    "load_map",
    "read_store_info",
    "resolve_store",
    "read_root_attributes",
]

SCHEMA_NAME = "kfmap.keyframe_map"
SCHEMA_VERSION = 1

POSE_COMPONENTS = ["x", "y", "heading"]
POSE_UNITS = ["m", "m", "rad"]

# (group, name) -> (dimension names, dtype)
_ARRAYS = {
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

_LEFTOVER = re.compile(r"^\.(?P<name>.+)\.kfmap-(?P<kind>tmp|aside|trash)-(?P<pid>\d+)-[0-9a-f]+$")


class StoreError(ValueError):
    """A map store that cannot be read or written; the message names the path and the problem."""


# ---------------------------------------------------------------------------
# opening and checking
# ---------------------------------------------------------------------------
def _leftovers(path: Path, kind: str) -> list[tuple[Path, int]]:
    out = []
    parent = path.parent
    if not parent.is_dir():
        return out
    for entry in parent.iterdir():
        m = _LEFTOVER.match(entry.name)
        if m and m["name"] == path.name and m["kind"] == kind:
            out.append((entry, int(m["pid"])))
    return out


def resolve_store(path) -> Path:
    """The folder that holds the map at ``path``.

    That is ``path`` itself, or, when ``path`` is missing because a save was
    interrupted between its two renames (systems without ``renameat2``), the
    complete copy that save had set aside.
    """
    path = Path(path)
    if path.exists() or path.is_symlink():
        return path
    asides = sorted(_leftovers(path, "aside"), key=lambda e: e[0].stat().st_mtime, reverse=True)
    for aside, _pid in asides:
        if (aside / "zarr.json").is_file():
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


def _open_group(folder: Path, given: Path):
    import zarr

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return zarr.open_group(str(folder), mode="r")
    except Exception as exc:  # zarr raises many kinds of errors on broken metadata
        raise StoreError(f"{given}: corrupt map store: cannot open it with zarr ({exc})") from None


def _get_arrays(root, given: Path) -> dict:
    import zarr

    found, missing = {}, []
    for (group, name), (dims, dtype) in _ARRAYS.items():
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
    if (h, w) != (camera.height, camera.width):
        raise StoreError(f"{given}: inconsistent map store: keyframes/image is {w}x{h} but the "
                         f"camera is {camera.width}x{camera.height}")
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

    from tqdm.auto import tqdm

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
    from kfcore.io.annotations import count_items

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


# ---------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------
# Flat chunk files (keyframes/image/c.12.0.0): one file per keyframe, no folder per chunk.
_CHUNK_KEYS = {"name": "default", "separator": "."}


def _codecs():
    from zarr.codecs import Crc32cCodec, ZstdCodec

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


def _write_store(kmap: KeyframeMap, folder: Path, *, progress: bool) -> None:
    import zarr
    from tqdm.auto import tqdm

    from kfcore.io.annotations import create_annotations_group

    k, h, w = kmap.images.shape
    root = zarr.open_group(str(folder), mode="w-", zarr_format=3, attributes={
        "kfmap": {"schema": SCHEMA_NAME, "schema_version": SCHEMA_VERSION},
        "camera": kmap.camera.to_dict(),
        "params": kmap.params,
        "provenance": kmap.provenance,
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
    create_annotations_group(folder)


def _fsync_file(name: str) -> None:
    fd = os.open(name, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_tree(folder: Path) -> None:
    """fsync every file, then every folder, of a tree.

    The calls run on a few threads: the file system commits concurrent fsyncs
    together, which is about ten times faster than one after the other here.
    """
    from concurrent.futures import ThreadPoolExecutor

    files, dirs = [], []
    for dirpath, _dirs, names in os.walk(folder, topdown=False):
        files.extend(os.path.join(dirpath, name) for name in names)
        dirs.append(Path(dirpath))
    with ThreadPoolExecutor(max_workers=8) as pool:
        list(pool.map(_fsync_file, files))
        list(pool.map(_fsync_dir, dirs))


def _fsync_dir(folder: Path) -> None:
    fd = os.open(str(folder), os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    except OSError:  # some file systems refuse fsync on directories
        pass
    finally:
        os.close(fd)


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100
_renameat2 = None


def _exchange_function():
    """``renameat2`` from libc, or ``None`` where there is none."""
    global _renameat2
    if os.environ.get("KFMAP_NO_RENAME_EXCHANGE"):
        return None
    if _renameat2 is None:
        try:
            fn = ctypes.CDLL(None, use_errno=True).renameat2
            fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
            fn.restype = ctypes.c_int
            _renameat2 = fn
        except (AttributeError, OSError):
            _renameat2 = False
    return _renameat2 or None


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two directories; ``False`` if the system cannot."""
    fn = _exchange_function()
    if fn is None:
        return False
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, f"cannot swap {a} and {b}: {os.strerror(err)}")


_ACTIVE: set[str] = set()  # hidden names this process's running saves are using


def _in_use(entry: Path, pid: int) -> bool:
    """Whether a hidden leftover may belong to a save that is still running."""
    if pid == os.getpid():
        return entry.name in _ACTIVE
    return _pid_alive(pid)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _hidden(path: Path, kind: str) -> Path:
    name = f".{path.name}.kfmap-{kind}-{os.getpid()}-{secrets.token_hex(4)}"
    _ACTIVE.add(name)
    return path.parent / name


def _discard(folder: Path, path: Path) -> None:
    """Rename ``folder`` (a copy of map ``path``) to a trash name (atomic), then delete it."""
    trash = _hidden(path, "trash")
    try:
        os.rename(folder, trash)
        shutil.rmtree(trash, ignore_errors=True)
    except FileNotFoundError:
        pass
    finally:
        _ACTIVE.discard(trash.name)


def _remove_settled(folder: Path, *, settle_s: float = 0.2, tries: int = 25) -> None:
    """Delete ``folder`` and make sure it stays deleted.

    zarr 3 writes chunks from its own event-loop thread; when Ctrl-C interrupts
    the main thread, a write already in flight may still create files in the
    folder after a first ``rmtree``. Delete again until the folder has stayed
    absent for ``settle_s``.
    """
    for _ in range(tries):
        shutil.rmtree(folder, ignore_errors=True)
        time.sleep(settle_s)
        if not folder.exists():
            return


def _clean_leftovers(path: Path) -> None:
    """Remove what interrupted saves of ``path`` left behind; put back an aside copy."""
    for kind in ("trash", "tmp"):
        for entry, pid in _leftovers(path, kind):
            if not _in_use(entry, pid):
                shutil.rmtree(entry, ignore_errors=True)
    for entry, pid in _leftovers(path, "aside"):
        if _in_use(entry, pid):
            continue
        if not path.exists() and (entry / "zarr.json").is_file():
            os.rename(entry, path)  # the previous map, set aside by a save that died
        else:
            _discard(entry, path)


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
        When replacing a map, carry its ``annotations`` group over (default).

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
    _clean_leftovers(path)
    old_exists = path.exists() or path.is_symlink()
    if old_exists:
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

    from kfcore.io import annotations as ann

    tmp = _hidden(path, "tmp")
    old = None
    swapped = False
    try:
        _write_store(kmap, tmp, progress=progress)
        snapshot = {}
        if old_exists and keep_annotations:
            snapshot = ann.copy_items(path, tmp)
        _fsync_tree(tmp)
        if not old_exists:
            os.rename(tmp, path)
            swapped = True
            _fsync_dir(path.parent)
            return path
        if _exchange(tmp, path):
            swapped = True
            old = tmp
        else:
            old = _hidden(path, "aside")
            os.rename(path, old)
            try:
                os.rename(tmp, path)
            except BaseException:
                os.rename(old, path)
                raise
            swapped = True
        _fsync_dir(path.parent)
        if keep_annotations:
            with contextlib.suppress(OSError):
                ann.merge_items(old, path, snapshot)  # writes that reached the old store meanwhile
        _discard(old, path)
        return path
    except BaseException:
        if not swapped:
            _remove_settled(tmp)
        raise
    finally:
        _ACTIVE.discard(tmp.name)
        if old is not None:
            _ACTIVE.discard(old.name)
