"""State of the annotations of the open map store, written item by item (no Panel here)."""

from __future__ import annotations

import os
from pathlib import Path

import param

from kfcore import Annotations
from kfcore.io import ANNOTATION_KINDS
from workbench.state.maps import MapState
from workbench.state.messages import error_message
from workbench.state.paths import is_inside

__all__ = ["AnnotationState"]


def _check_no_link_out(store: Path) -> None:
    """Refuse a served map whose annotation folders are links leading out of the map."""
    for sub in ("annotations", *(f"annotations/{kind}" for kind in ANNOTATION_KINDS)):
        if os.path.lexists(store / sub) and not is_inside(store, store / sub):
            raise ValueError(f"the map's {sub} folder is a link leading out of the map: "
                             "its annotations are neither shown nor written")


class AnnotationState(param.Parameterized):
    """The annotations of the open map store, written item by item at once.

    Reads are snapshots (:attr:`labels`, :attr:`decisions`, :attr:`signs`,
    :attr:`notes`); :meth:`refresh` re-reads the store, so another browser
    session's work shows up. Each write goes straight to the store through
    :class:`kfcore.io.annotations.Annotations` (per-item nodes). Malformed
    items (a record the writer would not make: wrong types, a bad id, a
    keyframe out of range) are never shown: they are listed in
    :attr:`skipped`.
    """

    labels = param.Dict(default={}, doc="keyframe -> region name")
    decisions = param.Dict(default={}, doc="keyframe -> accepted (True) / rejected (False)")
    signs = param.List(default=[], doc="named ground-truth signs (dicts)")
    notes = param.List(default=[], doc="free-text notes (dicts)")
    placements = param.Dict(default={}, doc="session -> placement decision record of a merged "
                                            "map (accepted, note, author, source)")
    skipped = param.List(default=[], doc="malformed items left out: (item path in the store, "
                                         "problem)")
    message = param.String(default="")
    ok = param.Boolean(default=True)
    version = param.Integer(default=0, doc="Bumped on every refresh.")
    author = param.String(default="", doc="Recorded with every item written.")

    def __init__(self, maps: MapState, **params):
        """The annotations of ``maps``' open map (re-read whenever another map opens)."""
        super().__init__(**params)
        self.maps = maps
        self._ann = None
        self._bound_to = None
        maps.param.watch(lambda *e: self.refresh(), ["path", "version"])
        self.refresh()

    @property
    def store(self):
        """The kfcore Annotations object of the open map (None when no map)."""
        path = self.maps.path
        if path is None:
            return None
        if self._ann is None or self._bound_to != (path, self.author):
            if self.maps.root is not None:
                _check_no_link_out(Path(path))
            self._ann = Annotations(path, author=self.author or None)
            self._bound_to = (path, self.author)
        return self._ann

    def refresh(self):
        """Re-read every annotation from the store."""
        try:
            ann = self.store
            if ann is None:
                self.param.update(labels={}, decisions={}, signs=[], notes=[], placements={},
                                  skipped=[], version=self.version + 1)
                return
            records = ann.to_records()      # one read of the store, validated item by item
            self.param.update(
                labels={int(r["keyframe"]): r["region"] for r in records["labels"]},
                decisions={int(r["keyframe"]): bool(r["accepted"]) for r in records["decisions"]},
                signs=list(records["signs"]), notes=list(records["notes"]),
                placements={int(r["session"]): r for r in records["placements"]},
                skipped=list(records["skipped"]), version=self.version + 1)
        except Exception as exc:
            self.param.update(message=error_message(exc), ok=False)

    def _write(self, what: str, fn, *args, **kwargs):
        ann = self.store
        if ann is None:
            self.param.update(message="open a map first", ok=False)
            return None
        try:
            out = fn(ann, *args, **kwargs)
        except Exception as exc:
            self.param.update(message=error_message(exc), ok=False)
            return None
        self.param.update(message=what, ok=True)
        self.refresh()
        return out if out is not None else True

    def _call(self, name: str):
        def fn(ann, *args, **kwargs):
            return getattr(ann, name)(*args, **kwargs)
        return fn

    def set_label(self, keyframe: int, region: str):
        """Label ``keyframe`` with ``region``; an empty region clears its label."""
        region = (region or "").strip()
        if not region:
            return self._write(f"label of keyframe {keyframe} cleared", self._call("clear_label"),
                               int(keyframe))
        return self._write(f"keyframe {keyframe} labelled {region!r}", self._call("set_label"),
                           int(keyframe), region)

    def set_decision(self, keyframe: int, accepted: bool):
        """Accept (True) or reject (False) ``keyframe``."""
        word = "accepted" if accepted else "rejected"
        return self._write(f"keyframe {keyframe} {word}", self._call("set_decision"),
                           int(keyframe), bool(accepted))

    def set_placement_decision(self, session: int, accepted: bool, note: str | None = None):
        """Accept (True) or reject (False) where the merge placed ``session``, with a note."""
        note = (note or "").strip() or None
        word = "accepted" if accepted else "rejected"
        return self._write(f"placement of session {session} {word}",
                           self._call("set_placement_decision"), int(session), bool(accepted),
                           note=note)

    def clear_placement_decision(self, session: int):
        """Remove the decision on ``session``'s placement."""
        return self._write(f"decision on session {session} cleared",
                           self._call("clear_placement_decision"), int(session))

    def add_sign(self, name: str, *, keyframe=None, u=None, v=None, x=None, y=None):
        """Place the sign ``name`` on a keyframe image (``u, v`` px) or on the map (``x, y`` m)."""
        where = (f"on keyframe {keyframe} at ({u:.0f}, {v:.0f}) px" if keyframe is not None
                 and u is not None and v is not None else
                 f"at ({x:.2f}, {y:.2f}) m" if x is not None and y is not None else "")
        return self._write(f"sign {name!r} placed {where}".strip(), self._call("add_sign"), name,
                           keyframe=keyframe, u=u, v=v, x=x, y=y)

    def remove_sign(self, sign_id: str):
        """Remove the sign ``sign_id``."""
        return self._write(f"sign {sign_id} removed", self._call("remove_sign"), sign_id)

    def add_note(self, text: str, *, keyframe=None):
        """Add a free-text note, about ``keyframe`` when given."""
        return self._write("note added", self._call("add_note"), text, keyframe=keyframe)

    def remove_note(self, note_id: str):
        """Remove the note ``note_id``."""
        return self._write(f"note {note_id} removed", self._call("remove_note"), note_id)

    def export(self, path) -> Path | None:
        """Export to ``path`` (``.csv`` or ``.json``)."""
        p = Path(str(path)).expanduser()
        kind = p.suffix.lower()
        if kind not in (".csv", ".json"):
            self.param.update(message=f"export to a .csv or .json file, not {p.name!r}", ok=False)
            return None
        method = "export_csv" if kind == ".csv" else "export_json"
        out = self._write(f"exported to {p}", lambda ann: getattr(ann, method)(p))
        return p if out is not None else None
