"""A ``param.Parameterized`` mirror of :class:`kfcore.MatchParams`, generated from its fields.

The pair inspector edits the matching parameters with ``pn.Param`` over a
:class:`MatchParamsMirror`: one parameter per field of the frozen dataclass,
its type, range and documentation taken from MatchParams itself, so nothing
here repeats the engine's metadata:

* the **fields**, their **defaults** and **types** come from
  :func:`dataclasses.fields` and the annotations (``int | None`` allows None:
  ``search_radius = None`` is the exhaustive search, ``0`` a radius of 0);
* the **choices** and **ranges** come from the rule each field is declared
  with (:mod:`kfcore.parameters`: ``number(8, low=0, integer=True,
  none_means="exhaustive")``), the same rule MatchParams' validation reads;
* the **docs** come from the numpydoc ``Parameters`` section of MatchParams.

The ranges are soft on purpose: MatchParams' validation stays the only judge.
A change of a field builds ``dataclasses.replace(match_params, field=value)``;
when MatchParams refuses it, :attr:`MatchParamsMirror.message` says why and
every field goes back to the kept :attr:`MatchParamsMirror.match_params`.
No Panel here: the mirror works headless.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import types
import typing

import param

from kfcore import MatchParams, field_rule
from workbench.state.messages import error_message

__all__ = ["MatchParamsMirror", "MatchParamsFields", "FIELD_NAMES", "field_docs",
           "validation_bounds", "mirror_parameter"]

#: the fields of MatchParams, in their order
FIELD_NAMES = tuple(f.name for f in dataclasses.fields(MatchParams))

_FIELDS = {f.name: f for f in dataclasses.fields(MatchParams)}
#: units of the pixel / degree fields, and words written otherwise, for the labels
_UNITS = {"px": "px", "deg": "deg"}
_WORDS = {"sad": "SAD", "dh": "dH"}


def field_docs(cls=MatchParams) -> dict[str, str]:
    """Field name -> its text in the numpydoc ``Parameters`` section of ``cls``.

    An entry naming several fields (``a, b : float``) gives each the same text;
    reStructuredText markup (````x````, ``:func:`x```) is reduced to plain text.
    """
    lines = inspect.cleandoc(cls.__doc__ or "").splitlines()
    docs: dict[str, list[str]] = {}
    names: list[str] = []
    inside = False
    for i, line in enumerate(lines):
        underline = i + 1 < len(lines) and set(lines[i + 1].strip()) == {"-"}
        if underline:
            if inside:
                break                           # the next section
            inside = line.strip() == "Parameters"
            continue
        if not inside or set(line.strip()) == {"-"}:
            continue
        if line and not line[0].isspace():      # "name, other : type"
            names = [n.strip() for n in line.split(" : ")[0].split(",")]
            for n in names:
                docs[n] = []
        else:
            for n in names:
                docs[n].append(line.strip())
    plain = {}
    for name, parts in docs.items():
        text = " ".join(p for p in parts if p)
        text = re.sub(r":\w+:`~?([^`]+)`", r"\1", text)
        plain[name] = text.replace("``", "")
    return plain


def validation_bounds(name: str) -> tuple[tuple, bool]:
    """The range a numeric MatchParams field is declared with (:mod:`kfcore.parameters`).

    Returns
    -------
    ((low, high), low_open)
        ``None`` for a side without bound; ``low_open`` when ``low`` itself is
        refused (``must be > low``; an integer field's open bound becomes
        ``low + 1``, closed).
    """
    rule = field_rule(_FIELDS[name])
    low, high, low_open = rule.get("low"), rule.get("high"), bool(rule.get("low_open"))
    if rule.get("integer") and low is not None and low_open:
        low, low_open = int(low) + 1, False
    return (low, high), low_open


def _label(name: str, allow_none: bool) -> str:
    """A readable label: ``ceiling_tolerance_px`` -> ``ceiling tolerance (px)``."""
    words = name.split("_")
    unit = _UNITS.get(words[-1]) if len(words) > 1 else None
    if unit:
        words = words[:-1]
    if words[0] == "n" and len(words) > 1:
        words = ["number", "of"] + words[1:]
    text = " ".join(_WORDS.get(w, w) for w in words)
    notes = [n for n in (unit, "empty = None" if allow_none else None) if n]
    return f"{text} ({', '.join(notes)})" if notes else text


def _optional(hint) -> tuple[typing.Any, bool]:
    """``int | None`` -> ``(int, True)``; ``int`` -> ``(int, False)``."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            return args[0], len(args) < len(typing.get_args(hint))
    return hint, False


def mirror_parameter(field: dataclasses.Field, hint, doc: str) -> param.Parameter:
    """The ``param`` parameter mirroring one MatchParams field.

    Parameters
    ----------
    field : dataclasses.Field
        The field (its name and default).
    hint
        Its resolved type annotation.
    doc : str
        Its documentation.
    """
    name, default = field.name, field.default
    kind, allow_none = _optional(hint)
    common = dict(default=default, doc=doc, label=_label(name, allow_none),
                  allow_None=allow_none)
    rule = field_rule(field)
    if rule.get("kind") == "choice":
        return param.Selector(objects=list(rule["choices"]), **common)
    if kind is str:
        return param.String(**common)
    if kind is bool:
        return param.Boolean(**common)
    if kind in (int, float):
        (low, high), _ = validation_bounds(name)
        cls = param.Integer if kind is int else param.Number
        return cls(softbounds=(low, high), **common)
    if typing.get_origin(kind) is tuple:
        items = typing.get_args(kind)
        if items and all(t in (int, float) for t in items):
            return param.NumericTuple(length=len(items), **common)
        return param.Tuple(length=len(items), **common)
    return param.Parameter(**common)


def _mirror_parameters() -> dict[str, param.Parameter]:
    hints = typing.get_type_hints(MatchParams)
    docs = field_docs(MatchParams)
    return {f.name: mirror_parameter(f, hints[f.name], docs.get(f.name, ""))
            for f in dataclasses.fields(MatchParams)}


#: one parameter per MatchParams field, nothing else (generated at import)
MatchParamsFields = type("MatchParamsFields", (param.Parameterized,), {
    "__doc__": "The fields of :class:`kfcore.MatchParams` as parameters (generated).",
    "__module__": __name__, **_mirror_parameters()})


class MatchParamsMirror(MatchParamsFields):
    """Edit a :class:`kfcore.MatchParams` field by field, validated by MatchParams.

    Set a field (or several with ``mirror.param.update(...)``): the new
    :attr:`match_params` is ``dataclasses.replace(match_params, **changes)``,
    checked by MatchParams' ``__post_init__``. A refused value sets
    :attr:`message` and puts every field back to the kept parameters.

    Parameters
    ----------
    match_params : kfcore.MatchParams, optional
        The parameters shown first (default ``MatchParams()``).
    """

    match_params = param.ClassSelector(class_=MatchParams, instantiate=False,
                                       doc="The validated MatchParams the fields show.")
    message = param.String(default="", doc="Why the last change was refused ('' when accepted).")

    def __init__(self, match_params: MatchParams | None = None, **params):
        mp = MatchParams() if match_params is None else match_params
        super().__init__(match_params=mp, **self._values(mp), **params)
        self._showing = False
        self.param.watch(self._on_fields, list(FIELD_NAMES))

    @staticmethod
    def _values(match_params: MatchParams) -> dict:
        return {name: getattr(match_params, name) for name in FIELD_NAMES}

    def show(self, match_params: MatchParams):
        """Make ``match_params`` the current parameters (no validation: it is one already)."""
        updates = self._values(match_params)
        if match_params != self.match_params:  # an equal MatchParams re-runs nothing
            updates["match_params"] = match_params
        self._showing = True
        try:
            self.param.update(**updates)
        finally:
            self._showing = False

    def _on_fields(self, *events):
        if self._showing:
            return
        changes = {e.name: e.new for e in events}
        try:
            new = dataclasses.replace(self.match_params, **changes)
        except (TypeError, ValueError) as exc:
            self.message = error_message(exc)
            self.show(self.match_params)        # the fields go back to the kept parameters
            return
        self.message = ""
        self.show(new)                          # MatchParams may have normalised a value
