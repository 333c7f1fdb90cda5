"""Annotation records validated on load: a record as the writer makes it, or why it is not.

:func:`record_problem` gives the one-line reason an item of a map store's
``annotations`` group is not a record :class:`kfcore.io.annotations.Annotations`
writes (wrong types, an id not in the writer's format or not its folder's
name, a keyframe out of range, a sign outside its keyframe image, a placement
decision on a session a merge did not place), or None when it is one;
:func:`session_problem` is the rule the writer applies to a placement decision.
"""

from __future__ import annotations

import math
import re

import numpy as np

__all__ = ["record_problem", "session_problem", "finite_number", "is_int", "ID_PREFIXES"]


#: The kinds whose items have ids of their own (``sign-...``, ``note-...``).
ID_PREFIXES = {"signs": "sign", "notes": "note"}


def _short(value, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (a problem stays one short line)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def is_int(value) -> bool:
    """An integer that is not a bool (numpy integers too)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def session_problem(session, sessions: list) -> str | None:
    """Why ``session`` is not a session a merge placed (``sessions``: the map's session records)."""
    if not is_int(session):
        return f"session {_short(session)} is not an integer session number"
    if not sessions:
        return "the map has one session (it is not a merged map): no placement to decide"
    if not 0 <= int(session) < len(sessions):
        return f"session {int(session)} is out of range: the map has {len(sessions)} sessions"
    rec = sessions[int(session)] if isinstance(sessions[int(session)], dict) else {}
    history = [rec.get("placement")] + list(rec.get("earlier_placements") or [])
    statuses = [p.get("status") for p in history if isinstance(p, dict)]
    if "placed" not in statuses:
        what = statuses[0] if statuses else "not placed"
        return (f"session {int(session)} is {'the reference' if what == 'reference' else what}: "
                "a merge did not place it, there is no placement to accept or reject")
    return None


def _placement_problem(record: dict, sessions) -> str | None:
    """Why a placement decision is not one the writer makes for this map's sessions."""
    problem = session_problem(record.get("session"), sessions())
    if problem:
        return problem
    note = record.get("note")
    if note is not None and not (isinstance(note, str) and note.strip()):
        return f"note {_short(note)} is not a non-empty string"
    source = sessions()[int(record["session"])].get("source")
    if record.get("source") != source:
        return (f"it was decided on session {record['session']} = {_short(record.get('source'))}, "
                f"the map's session {record['session']} is now {_short(source)} (merged again)")
    return None


def record_problem(kind: str, key: str, record, shape, sessions=lambda: []) -> str | None:
    """Why ``record`` (item ``key`` of ``kind``) is not a record the writer makes; None if it is.

    ``shape()`` gives ``(K, height, width)`` of the map's keyframe images
    (called only when a record has a keyframe or an image position);
    ``sessions()`` the map's session records (placement decisions only).
    """
    if not isinstance(record, dict):
        return f"the record is not a JSON object (got {type(record).__name__})"
    expected = kind[:-1]
    if record.get("kind") != expected:
        return f"kind is {_short(record.get('kind'))}, not {expected!r}"
    rid = record.get("id")
    keyframe = record.get("keyframe")
    if kind in ID_PREFIXES:
        prefix = ID_PREFIXES[kind]
        if not isinstance(rid, str) or not re.fullmatch(rf"{prefix}-[0-9a-f]{{1,64}}", rid):
            return f"id {_short(rid)} is not a {prefix} id (like {prefix}-0123456789abcdef)"
    if kind == "placements":
        problem = _placement_problem(record, sessions)
        if problem:
            return problem
        if rid != str(record["session"]):
            return f"id {_short(rid)} is not its session {record['session']} as text"
    elif kind not in ID_PREFIXES or keyframe is not None:
        if not is_int(keyframe):
            return f"keyframe {_short(keyframe)} is not an integer keyframe index"
        k = shape()[0]
        if not 0 <= int(keyframe) < k:
            return f"keyframe {int(keyframe)} is out of range: the map has {k} keyframes"
    if kind not in ID_PREFIXES and kind != "placements" and rid != str(keyframe):
        return f"id {_short(rid)} is not its keyframe {keyframe} as text"
    if rid != key:
        return f"id {_short(rid)} differs from the item's folder name"
    texts = {"labels": "region", "signs": "name", "notes": "text"}
    field = texts.get(kind)
    if field is not None and not (isinstance(record.get(field), str)
                                  and record[field].strip()):
        return f"{field} {_short(record.get(field))} is not a non-empty string"
    if kind in ("decisions", "placements") and not isinstance(record.get("accepted"), bool):
        return f"accepted {_short(record.get('accepted'))} is not true or false"
    if kind == "signs":
        problem = _place_problem(record, keyframe, shape)
        if problem:
            return problem
    author = record.get("author")
    if author is not None and not (isinstance(author, str) and author.strip()):
        return f"author {_short(author)} is not a non-empty string"
    for stamp in ("created", "written"):
        if record.get(stamp) is not None and not isinstance(record[stamp], str):
            return f"{stamp} {_short(record[stamp])} is not a time (ISO 8601 text)"
    return None


def _place_problem(record: dict, keyframe, shape) -> str | None:
    """Why a sign's place (``u, v`` on ``keyframe``, ``x, y`` on the map) is not valid."""
    u, v, x, y = (record.get(name) for name in ("u", "v", "x", "y"))
    if (u is None) != (v is None) or (x is None) != (y is None):
        return "a sign needs both u and v or neither, and both x and y or neither"
    if u is None and x is None:
        return "a sign has no place (neither u, v nor x, y)"
    try:
        numbers = [finite_number(n, name) for n, name in ((u, "u"), (v, "v"), (x, "x"), (y, "y"))
                   if n is not None]
    except ValueError as exc:
        return str(exc) if len(str(exc)) < 120 else str(exc)[:117] + "..."
    if u is not None:
        if keyframe is None:
            return "a sign with u, v has no keyframe"
        _k, h, w = shape()
        u, v = numbers[0], numbers[1]
        if not (-0.5 <= u <= w - 0.5 and -0.5 <= v <= h - 0.5):
            return f"(u, v) = ({u:g}, {v:g}) is outside the {w}x{h} keyframe image"
    return None


def finite_number(value, what: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                      np.floating)):
        raise ValueError(f"{what} must be a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{what} must be finite, got {value!r}")
    return out
