"""Annotations inside a map store, written one item at a time.

Layout, under the map's ``annotations`` group::

    annotations/labels/<keyframe>/zarr.json      region label of a keyframe
    annotations/decisions/<keyframe>/zarr.json   accept / reject of a keyframe
    annotations/signs/<id>/zarr.json             a named ground-truth sign
    annotations/notes/<id>/zarr.json             a free-text note
    annotations/placements/<session>/zarr.json   accept / reject of a merged session's placement

Each item is a tiny zarr 3 group whose attributes are the record (plain zarr
reads it: ``zarr.open_group(path)["annotations/signs"]``). An item is written
to a hidden temporary name and renamed into place, so a reader never sees half
an item, and no write ever touches another item: two processes annotating
the same map lose nothing of each other's work. Every record carries its
``kind``, ``id``, ``created`` and ``written`` times (ISO 8601 UTC) and an
optional ``author``.

Every reader validates what it loads: an item whose record is not one the
writer makes (not JSON, wrong types, an id not in the writer's format, a
keyframe out of range) is skipped, never returned, and reported by
:meth:`Annotations.skipped` (and ``to_records()["skipped"]``) as
``(item path, problem)``, so a shared map cannot put arbitrary values in
front of a program that shows its annotations (the rules:
:mod:`kfcore.io.annotation_records`).

A placement decision (``placements``) is an annotator's verdict on where a
merge put a session (:mod:`kfcore.mapping.merge`): its ``session``,
``accepted``, an optional ``note`` and the session's ``source`` when decided.
Only a session the merge placed can be decided (not the reference, not one
left out), and a decision whose ``source`` is no longer its session's (the
map was merged again, its sessions renumbered) is skipped on load. The
decision is a record: the engine does not drop a rejected session by itself
(merge again without that map to drop it).
"""

from __future__ import annotations

import csv
import errno
import io
import json
import os
import re
from datetime import datetime, timezone
from pathlib import Path
import secrets
import shutil

import numpy as np

from kfcore.io.annotation_records import finite_number, is_int, record_problem, session_problem
from kfcore.io.atomic_swap import fsync_dir, remove_entry
from kfcore.io.store_format import StoreError, read_root_attributes, resolve_store

__all__ = ["Annotations", "ANNOTATION_KINDS", "CSV_COLUMNS", "create_annotations_group",
           "count_items", "copy_items", "merge_items"]

ANNOTATION_KINDS = ("labels", "decisions", "signs", "notes", "placements")
GROUP = "annotations"
ANNOTATIONS_SCHEMA_VERSION = 1
CSV_COLUMNS = ("kind", "id", "keyframe", "session", "region", "accepted", "name", "u", "v", "x",
               "y", "text", "note", "source", "author", "created", "written")
_SIGN_FIELDS = ("name", "keyframe", "u", "v", "x", "y")


def _group_doc(attributes: dict) -> bytes:
    return json.dumps({"zarr_format": 3, "node_type": "group", "attributes": attributes},
                      indent=2, allow_nan=False).encode("utf-8")


def _write_file_atomic(target: Path, data: bytes) -> None:
    tmp = target.parent / f".{target.name}.{secrets.token_hex(6)}.tmp"
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    fsync_dir(target.parent)


def _write_item_dir(kind_dir: Path, key: str, data: bytes) -> None:
    """Put ``data`` at ``kind_dir/key/zarr.json`` so a reader sees all of it or nothing."""
    item = kind_dir / key
    if not item.exists():
        tmp = kind_dir / f".{key}.{secrets.token_hex(6)}.tmp"
        tmp.mkdir()
        try:
            with open(tmp / "zarr.json", "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.rename(tmp, item)
            fsync_dir(kind_dir)
            return
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                raise
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    _write_file_atomic(item / "zarr.json", data)


def _remove_item_dir(kind_dir: Path, key: str) -> bool:
    return remove_entry(kind_dir, key)


def create_annotations_group(store_folder) -> Path:
    """Create an empty ``annotations`` group (with every kind's group) in a store folder."""
    root = Path(store_folder) / GROUP
    root.mkdir(exist_ok=True)
    if not (root / "zarr.json").exists():
        _write_file_atomic(root / "zarr.json", _group_doc({
            "kfmap_annotations": {"schema_version": ANNOTATIONS_SCHEMA_VERSION},
            "description": "one group per item; attributes are the record"}))
    for kind in ANNOTATION_KINDS:
        sub = root / kind
        sub.mkdir(exist_ok=True)
        if not (sub / "zarr.json").exists():
            _write_file_atomic(sub / "zarr.json", _group_doc({"kind": kind}))
    return root


def _scan(store_folder) -> dict:
    """``{(kind, key): bytes}`` of every item of a store folder (any kind folder)."""
    out = {}
    root = Path(store_folder) / GROUP
    if not root.is_dir():
        return out
    for kind_dir in root.iterdir():
        if kind_dir.name.startswith(".") or not kind_dir.is_dir():
            continue
        for item in kind_dir.iterdir():
            if item.name.startswith("."):
                continue
            try:
                out[(kind_dir.name, item.name)] = (item / "zarr.json").read_bytes()
            except (FileNotFoundError, NotADirectoryError):
                continue
    return out


def count_items(store_folder) -> dict:
    """Number of items of each kind in a store folder (``{"labels": 3, ...}``)."""
    counts = {kind: 0 for kind in ANNOTATION_KINDS}
    for kind, _key in _scan(store_folder):
        counts[kind] = counts.get(kind, 0) + 1
    return counts


def copy_items(src_folder, dst_folder) -> dict:
    """Copy every annotation item of one store folder into another (used by ``save_map``).

    Returns
    -------
    dict
        ``{(kind, key): bytes}`` of what was copied, for :func:`merge_items`.
    """
    src_root, dst_root = Path(src_folder) / GROUP, Path(dst_folder) / GROUP
    create_annotations_group(dst_folder)
    if not src_root.is_dir():
        return {}
    for kind_dir in src_root.iterdir():  # kinds a newer version may have added
        if kind_dir.name.startswith(".") or not kind_dir.is_dir():
            continue
        dst_kind = dst_root / kind_dir.name
        if not dst_kind.exists():
            dst_kind.mkdir()
            meta = kind_dir / "zarr.json"
            _write_file_atomic(dst_kind / "zarr.json",
                               meta.read_bytes() if meta.is_file() else _group_doc({}))
    items = _scan(src_folder)
    for (kind, key), data in items.items():
        _write_item_dir(dst_root / kind, key, data)
    return items


def merge_items(old_folder, new_folder, snapshot: dict) -> None:
    """Carry over annotation writes that reached ``old_folder`` after :func:`copy_items`.

    A three-way merge against ``snapshot`` (what was copied): an item changed
    or added in the old store, and untouched in the new one since the copy, is
    written into the new store; an item removed from the old store and
    untouched in the new one is removed there too.
    """
    old_items, new_items = _scan(old_folder), _scan(new_folder)
    new_root = Path(new_folder) / GROUP
    for key, data in old_items.items():
        if snapshot.get(key) == data:
            continue
        if new_items.get(key) == snapshot.get(key):
            (new_root / key[0]).mkdir(exist_ok=True)
            _write_item_dir(new_root / key[0], key[1], data)
    for key, data in snapshot.items():
        if key not in old_items and new_items.get(key) == data:
            _remove_item_dir(new_root / key[0], key[1])


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def _item_id(value, prefix: str) -> str:
    """An id as :meth:`Annotations.add_sign` / ``add_note`` make them; never a path."""
    if not isinstance(value, str) or not re.fullmatch(rf"{prefix}-[0-9a-f]{{1,64}}", value):
        raise ValueError(f"{value!r} is not a {prefix} id (ids look like {prefix}-0123456789abcdef)")
    return value


def _text(value, what: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{what} must be a non-empty string, got {value!r}")
    return value.strip()


class Annotations:
    """The annotations of one map store; every change is written at once.

    Parameters
    ----------
    store_path : str or os.PathLike
        A map store written by :func:`kfcore.io.store.save_map`.
    author : str, optional
        Recorded with every item this object writes.

    Raises
    ------
    StoreError
        ``store_path`` is not a kfmap store.
    """

    def __init__(self, store_path, *, author: str | None = None):
        self.path = Path(store_path)
        if author is not None:
            author = _text(author, "author")
        self.author = author
        folder, _attrs = read_root_attributes(self.path)
        if not (folder / GROUP / "zarr.json").is_file():
            create_annotations_group(folder)

    def __repr__(self) -> str:
        return f"Annotations({str(self.path)!r}, author={self.author!r})"

    # -- the store ------------------------------------------------------------
    def _folder(self) -> Path:
        folder = resolve_store(self.path)
        if not (folder / "zarr.json").is_file():
            raise StoreError(f"{self.path}: the map store is gone")
        return folder

    def _kind_dir(self, kind: str) -> Path:
        d = self._folder() / GROUP / kind
        if not d.is_dir():
            create_annotations_group(self._folder())
        return d

    def _map_shape(self) -> tuple[int, int, int]:
        """``(K, height, width)`` of the map's keyframe images, from the metadata."""
        folder = self._folder()
        try:
            doc = json.loads((folder / "keyframes" / "image" / "zarr.json").read_text("utf-8"))
            k, h, w = (int(n) for n in doc["shape"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise StoreError(f"{self.path}: cannot read the keyframe count ({exc})") from None
        return k, h, w

    def _map_sessions(self) -> list:
        """The map's session records (root attribute ``sessions``; empty: one session)."""
        records = read_root_attributes(self._folder())[1].get("sessions") or []
        return records if isinstance(records, list) else []

    def _keyframe(self, keyframe, what: str = "keyframe") -> int:
        if isinstance(keyframe, (bool, np.bool_)) or not isinstance(keyframe, (int, np.integer)):
            raise ValueError(f"{what} must be an integer keyframe index, got {keyframe!r}")
        keyframe = int(keyframe)
        k = self._map_shape()[0]
        if not 0 <= keyframe < k:
            raise ValueError(f"{what} {keyframe} is out of range: the map has {k} keyframes "
                             f"(0..{k - 1})")
        return keyframe

    def _write(self, kind: str, key: str, record: dict) -> None:
        data = _group_doc(record)
        for attempt in range(10):
            try:
                _write_item_dir(self._kind_dir(kind), key, data)
                return
            except FileNotFoundError:
                # A save_map swapped the map folder between our temporary write and its rename:
                # write again, into the map now in place.
                if attempt == 9:
                    raise

    def _read(self, kind: str, key: str) -> dict | None:
        try:
            record = json.loads((self._kind_dir(kind) / key / "zarr.json").read_bytes())
        except (FileNotFoundError, NotADirectoryError):
            return None
        except ValueError:
            return None  # malformed: replaced by the write that follows
        record = record.get("attributes") if isinstance(record, dict) else None
        return record if isinstance(record, dict) else None

    def _shape_once(self):
        """``shape()`` -> the map's ``(K, height, width)``, read at most once."""
        cache = []

        def shape():
            if not cache:
                cache.append(self._map_shape())
            return cache[0]
        return shape

    def _load(self, kind: str, shape=None) -> tuple[list[dict], list[tuple[str, str]]]:
        """The valid records of ``kind`` and the ``(item path, problem)`` of the others.

        An item is skipped (never returned) when its ``zarr.json`` is not JSON or
        its record is not one the writer makes: wrong types, an id not in the
        writer's format (or not its folder's name), a keyframe out of range, a
        sign outside its keyframe image. Item paths are inside the store
        (``annotations/notes/<id>``).
        """
        shape = shape or self._shape_once()
        cache = []

        def sessions():
            if not cache:
                cache.append(self._map_sessions())
            return cache[0]
        records, skipped = [], []
        for item in sorted(self._kind_dir(kind).iterdir()):
            if item.name.startswith("."):
                continue
            where = f"{GROUP}/{kind}/{item.name}"
            try:
                data = (item / "zarr.json").read_bytes()
            except (FileNotFoundError, NotADirectoryError):
                continue  # removed while we listed (or a file: the kind's own zarr.json)
            except OSError as exc:
                skipped.append((where, f"unreadable ({exc.strerror or type(exc).__name__})"))
                continue
            try:
                doc = json.loads(data)
            except ValueError:
                skipped.append((where, "zarr.json is not a JSON document"))
                continue
            record = doc.get("attributes") if isinstance(doc, dict) else None
            problem = record_problem(kind, item.name, record, shape, sessions)
            if problem is None:
                records.append(record)
            else:
                skipped.append((where, problem))
        return records, skipped

    def _items(self, kind: str) -> list[dict]:
        return self._load(kind)[0]

    def skipped(self) -> list[tuple[str, str]]:
        """The malformed items every reader skips: ``(item path in the store, problem)``, sorted."""
        shape = self._shape_once()
        return sorted(p for kind in ANNOTATION_KINDS for p in self._load(kind, shape)[1])

    def _record(self, kind: str, key: str, fields: dict, created: str | None = None) -> dict:
        now = _now()
        return {"kind": kind.rstrip("s"), "id": key, **fields, "author": self.author,
                "created": created or now, "written": now}

    # -- labels and decisions -----------------------------------------------------
    def set_label(self, keyframe: int, region: str) -> None:
        """Label ``keyframe`` with a region name (replaces its previous label)."""
        keyframe = self._keyframe(keyframe)
        region = _text(region, "region")
        old = self._read("labels", str(keyframe))
        self._write("labels", str(keyframe), self._record(
            "labels", str(keyframe), {"keyframe": keyframe, "region": region},
            created=old.get("created") if old else None))

    def clear_label(self, keyframe: int) -> bool:
        """Remove the label of ``keyframe``; ``False`` if it had none."""
        keyframe = self._keyframe(keyframe)
        return _remove_item_dir(self._kind_dir("labels"), str(keyframe))

    def set_decision(self, keyframe: int, accepted: bool) -> None:
        """Accept (``True``) or reject (``False``) ``keyframe``."""
        keyframe = self._keyframe(keyframe)
        if not isinstance(accepted, bool):
            raise ValueError(f"accepted must be True or False, got {accepted!r}")
        old = self._read("decisions", str(keyframe))
        self._write("decisions", str(keyframe), self._record(
            "decisions", str(keyframe), {"keyframe": keyframe, "accepted": accepted},
            created=old.get("created") if old else None))

    def clear_decision(self, keyframe: int) -> bool:
        """Remove the decision on ``keyframe``; ``False`` if there was none."""
        keyframe = self._keyframe(keyframe)
        return _remove_item_dir(self._kind_dir("decisions"), str(keyframe))

    # -- placement decisions on the sessions of a merged map ---------------------------
    def set_placement_decision(self, session: int, accepted: bool, *,
                               note: str | None = None) -> dict:
        """Accept (``True``) or reject (``False``) where a merge placed ``session``; the record.

        ValueError (one line) for a session the merge did not place (the
        reference, one left out, a map of one session) or an empty note.
        """
        sessions = self._map_sessions()
        problem = session_problem(session, sessions)
        if problem:
            raise ValueError(problem)
        if not isinstance(accepted, bool):
            raise ValueError(f"accepted must be True or False, got {accepted!r}")
        if note is not None:
            note = _text(note, "placement note")
        key = str(int(session))
        old = self._read("placements", key)
        record = self._record("placements", key, {
            "session": int(session), "accepted": accepted, "note": note,
            "source": sessions[int(session)].get("source")},
            created=old.get("created") if old else None)
        self._write("placements", key, record)
        return record

    def clear_placement_decision(self, session: int) -> bool:
        """Remove the decision on ``session``'s placement; ``False`` if there was none."""
        if not is_int(session):
            raise ValueError(f"session must be an integer, got {session!r}")
        return _remove_item_dir(self._kind_dir("placements"), str(int(session)))

    def placement_decisions(self) -> dict[int, dict]:
        """``{session: record}`` of the placement decisions (``accepted``, ``note``, ``author``)."""
        return {int(r["session"]): r for r in sorted(self._items("placements"),
                                                     key=lambda r: r["session"])}

    # -- signs ------------------------------------------------------------------------
    def _sign_fields(self, name, keyframe, u, v, x, y) -> dict:
        name = _text(name, "sign name")
        if keyframe is not None:
            keyframe = self._keyframe(keyframe, "sign keyframe")
        if (u is None) != (v is None):
            raise ValueError("a sign on a keyframe image needs both u and v (pixels)")
        if (x is None) != (y is None):
            raise ValueError("a sign on the map needs both x and y (metres)")
        if u is None and x is None:
            raise ValueError("a sign needs a place: keyframe with u, v (pixels) or x, y (metres)")
        if u is not None:
            if keyframe is None:
                raise ValueError("u, v place a sign on a keyframe image: give the keyframe too")
            u, v = finite_number(u, "u"), finite_number(v, "v")
            _k, h, w = self._map_shape()
            if not (-0.5 <= u <= w - 0.5 and -0.5 <= v <= h - 0.5):
                raise ValueError(f"(u, v) = ({u}, {v}) is outside the {w}x{h} keyframe image")
        if x is not None:
            x, y = finite_number(x, "x"), finite_number(y, "y")
        return {"name": name, "keyframe": keyframe, "u": u, "v": v, "x": x, "y": y}

    def add_sign(self, name: str, *, keyframe: int | None = None, u: float | None = None,
                 v: float | None = None, x: float | None = None, y: float | None = None) -> str:
        """Place a named ground-truth sign; returns its id.

        Parameters
        ----------
        name : str
            Non-empty name of the sign.
        keyframe : int, optional
            The keyframe image the sign was placed on.
        u, v : float, optional
            Pixel position on that keyframe image (both or neither).
        x, y : float, optional
            Position on the mosaic / map in metres (both or neither).
        """
        fields = self._sign_fields(name, keyframe, u, v, x, y)
        key = f"sign-{secrets.token_hex(8)}"
        self._write("signs", key, self._record("signs", key, fields))
        return key

    def update_sign(self, id: str, **fields) -> dict:
        """Change fields (``name``, ``keyframe``, ``u``, ``v``, ``x``, ``y``) of a sign; returns it."""
        unknown = sorted(set(fields) - set(_SIGN_FIELDS))
        if unknown:
            raise ValueError(f"unknown sign field(s) {', '.join(unknown)}; "
                             f"known: {', '.join(_SIGN_FIELDS)}")
        id = _item_id(id, "sign")
        old = self._read("signs", id)
        if old is None:
            raise ValueError(f"no sign with id {id!r} in {self.path}")
        merged = {k: old.get(k) for k in _SIGN_FIELDS}
        merged.update(fields)
        record = self._record("signs", id, self._sign_fields(**merged), created=old.get("created"))
        self._write("signs", id, record)
        return record

    def remove_sign(self, id: str) -> None:
        """Delete a sign; ValueError if there is no such sign."""
        if not _remove_item_dir(self._kind_dir("signs"), _item_id(id, "sign")):
            raise ValueError(f"no sign with id {id!r} in {self.path}")

    # -- notes ------------------------------------------------------------------------
    def add_note(self, text: str, *, keyframe: int | None = None) -> str:
        """Add a free-text note, on the whole map or on one keyframe; returns its id."""
        text = _text(text, "note text")
        if keyframe is not None:
            keyframe = self._keyframe(keyframe, "note keyframe")
        key = f"note-{secrets.token_hex(8)}"
        self._write("notes", key, self._record("notes", key, {"text": text, "keyframe": keyframe}))
        return key

    def remove_note(self, id: str) -> None:
        """Delete a note; ValueError if there is no such note."""
        if not _remove_item_dir(self._kind_dir("notes"), _item_id(id, "note")):
            raise ValueError(f"no note with id {id!r} in {self.path}")

    # -- reading ------------------------------------------------------------------------
    def labels(self) -> dict[int, str]:
        """``{keyframe: region}``."""
        return {int(r["keyframe"]): r["region"]
                for r in sorted(self._items("labels"), key=lambda r: r["keyframe"])}

    def decisions(self) -> dict[int, bool]:
        """``{keyframe: accepted}``."""
        return {int(r["keyframe"]): bool(r["accepted"])
                for r in sorted(self._items("decisions"), key=lambda r: r["keyframe"])}

    def signs(self) -> list[dict]:
        """All sign records, oldest first."""
        return sorted(self._items("signs"), key=lambda r: (r.get("created") or "", r["id"]))

    def notes(self) -> list[dict]:
        """All note records, oldest first."""
        return sorted(self._items("notes"), key=lambda r: (r.get("created") or "", r["id"]))

    def to_records(self) -> dict:
        """Every annotation as plain JSON: ``{"labels": [...], "decisions": [...], ...}``.

        ``"skipped"`` lists the malformed items left out, as ``(item path in the
        store, problem)`` (see :meth:`skipped`).
        """
        shape = self._shape_once()
        loaded = {kind: self._load(kind, shape) for kind in ANNOTATION_KINDS}
        by_time = lambda r: (r.get("created") or "", r["id"])  # noqa: E731
        return {
            "schema": "kfmap.annotations",
            "schema_version": ANNOTATIONS_SCHEMA_VERSION,
            "map": str(self.path),
            "labels": sorted(loaded["labels"][0], key=lambda r: r["keyframe"]),
            "decisions": sorted(loaded["decisions"][0], key=lambda r: r["keyframe"]),
            "signs": sorted(loaded["signs"][0], key=by_time),
            "notes": sorted(loaded["notes"][0], key=by_time),
            "placements": sorted(loaded["placements"][0], key=lambda r: r["session"]),
            "skipped": sorted(p for kind in ANNOTATION_KINDS for p in loaded[kind][1]),
        }

    def __len__(self) -> int:
        return sum(count_items(self._folder()).get(kind, 0) for kind in ANNOTATION_KINDS)

    def export_json(self, path) -> Path:
        """Write :meth:`to_records` to a JSON file (atomically); returns the path."""
        path = Path(path)
        _write_file_atomic(path, json.dumps(self.to_records(), indent=2).encode("utf-8"))
        return path

    def export_csv(self, path) -> Path:
        """Write every item as one CSV row with a ``kind`` column; returns the path.

        Columns: :data:`CSV_COLUMNS` (``kind, id, keyframe, session, region,
        accepted, ...``); fields a kind does not have are empty.
        """
        path = Path(path)
        records = self.to_records()
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, extrasaction="ignore",
                                lineterminator="\n")
        writer.writeheader()
        for kind in ANNOTATION_KINDS:
            for rec in records[kind]:
                writer.writerow({k: ("" if rec.get(k) is None else rec.get(k)) for k in CSV_COLUMNS})
        _write_file_atomic(path, buf.getvalue().encode("utf-8"))
        return path
