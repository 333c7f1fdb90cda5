"""Frozen, validated parameter objects: the one way kfcore declares a tunable.

A parameter class is a frozen dataclass deriving from :class:`Parameters`
whose fields are declared with :func:`number`, :func:`choice`, :func:`flag` or
:func:`int_pair`. Each declaration puts its rule in the field's
``metadata`` (kind, bounds, choices, what ``None`` means, unit), so:

- :meth:`Parameters.__post_init__` validates every field from that metadata
  (a bad value is a one-line :class:`ValueError` naming ``Class.field``) and
  stores numbers as plain ``int`` / ``float`` (JSON-ready, equal on reload);
- the workbench builds its widgets from the same metadata
  (``workbench/state/match_params_mirror.py``), so it lives once;
- ``replace`` / ``to_dict`` / ``from_dict`` come for free.

Used by :class:`kfcore.matching.params.MatchParams`,
:class:`kfcore.mapping.params.PoseGraphParams` and
:class:`kfcore.mapping.params.LocalizerParams`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields
import math
from typing import Any, Mapping

import numpy as np

__all__ = ["Parameters", "number", "choice", "flag", "int_pair", "field_rule"]


def number(default, *, low: float | None = None, high: float | None = None,
           low_open: bool = False, integer: bool = False, none_means: str | None = None,
           unit: str = ""):
    """A numeric field: ``low <= value <= high`` (``low < value`` with ``low_open``).

    ``integer`` fields take integers only; ``none_means`` (a few words) allows
    ``None`` and says what it means; ``unit`` is for labels ("px", "deg", "m").
    """
    return dataclasses.field(default=default, metadata={"kfmap": {
        "kind": "number", "low": low, "high": high, "low_open": low_open, "integer": integer,
        "none_means": none_means, "unit": unit}})


def choice(default: str, choices: tuple[str, ...]):
    """A string field with one of ``choices``."""
    return dataclasses.field(default=default, metadata={"kfmap": {
        "kind": "choice", "choices": tuple(choices)}})


def flag(default: bool):
    """A true / false field."""
    return dataclasses.field(default=default, metadata={"kfmap": {"kind": "flag"}})


def int_pair(default: tuple[int, int], *, low: int, what: str):
    """A pair of integers ``>= low`` (stored as a tuple); ``what`` names the two (e.g. rows, columns)."""
    return dataclasses.field(default=default, metadata={"kfmap": {
        "kind": "int_pair", "low": low, "what": what}})


def field_rule(field: dataclasses.Field) -> dict:
    """The rule a field was declared with (``{"kind": ...}``); empty for an undeclared field."""
    return dict(field.metadata.get("kfmap", {}))


def _is_integer(value, whole_floats: bool) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, (int, np.integer)):
        return True
    return whole_floats and isinstance(value, (float, np.floating)) and float(value).is_integer()


def _check_number(owner: str, name: str, value: Any, rule: dict, whole_floats: bool):
    if value is None and rule["none_means"] is not None:
        return None
    integer = rule["integer"]
    suffix = f" or None ({rule['none_means']})" if rule["none_means"] is not None else ""
    if integer:
        ok = _is_integer(value, whole_floats)
    else:
        ok = (not isinstance(value, (bool, np.bool_))
              and isinstance(value, (int, float, np.integer, np.floating)))
    if not ok:
        kind = "an integer" if integer else "a number"
        raise ValueError(f"{owner}.{name} must be {kind}{suffix}, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{name} must be finite, got {value!r}")
    low, high = rule["low"], rule["high"]
    if low is not None and (value < low or (rule["low_open"] and value == low)):
        op = ">" if rule["low_open"] else ">="
        raise ValueError(f"{owner}.{name} must be {op} {low}{suffix}, got {value!r}")
    if high is not None and value > high:
        raise ValueError(f"{owner}.{name} must be <= {high}{suffix}, got {value!r}")
    return int(value) if integer else float(value)


@dataclass(frozen=True)
class Parameters:
    """Base of the frozen parameter dataclasses: validation from field metadata, dict round trip.

    Subclasses are ``@dataclass(frozen=True)`` with fields declared by
    :func:`number`, :func:`choice`, :func:`flag`, :func:`int_pair`. A subclass
    may set ``_whole_floats_are_integers = True`` to accept ``16.0`` for an
    integer field (stored as ``16``).
    """

    _whole_floats_are_integers = False

    def __post_init__(self):
        owner = type(self).__name__
        for f in fields(self):
            rule = field_rule(f)
            if not rule:
                continue
            value = getattr(self, f.name)
            kind = rule["kind"]
            if kind == "number":
                value = _check_number(owner, f.name, value, rule, self._whole_floats_are_integers)
            elif kind == "choice":
                if not isinstance(value, str) or value not in rule["choices"]:
                    raise ValueError(f"{owner}.{f.name} must be one of {rule['choices']}, "
                                     f"got {value!r}")
            elif kind == "flag":
                if not isinstance(value, (bool, np.bool_)):
                    raise ValueError(f"{owner}.{f.name} must be true or false, got {value!r}")
                value = bool(value)
            elif kind == "int_pair":
                low = rule["low"]
                if (not isinstance(value, (tuple, list)) or len(value) != 2
                        or any(not _is_integer(v, False) or v < low for v in value)):
                    raise ValueError(f"{owner}.{f.name} must be two integers >= {low} "
                                     f"({rule['what']}), got {value!r}")
                value = (int(value[0]), int(value[1]))
            object.__setattr__(self, f.name, value)

    def replace(self, **changes):
        """A copy with some fields changed (validated); an unknown name is a ValueError."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"unknown {type(self).__name__} field(s): {', '.join(sorted(unknown))}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """Plain-type dictionary (pairs as lists): JSON / YAML / zarr attributes."""
        return {f.name: (list(v) if isinstance(v, tuple) else v)
                for f in fields(self) for v in [getattr(self, f.name)]}

    @classmethod
    def from_dict(cls, data: Mapping):
        """Inverse of :meth:`to_dict`; missing keys take their defaults, unknown keys are an error."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{cls.__name__} must be read from a mapping, got {type(data).__name__}")
        data = dict(data)
        names = {f.name: f for f in fields(cls)}
        unknown = set(data) - set(names)
        if unknown:
            raise ValueError(f"unknown {cls.__name__} field(s): {', '.join(sorted(unknown))}")
        for name, value in data.items():
            if field_rule(names[name]).get("kind") == "int_pair" and isinstance(value, list):
                data[name] = tuple(value)
        return cls(**data)
