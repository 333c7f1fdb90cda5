"""Reading YAML files safely: the one YAML reader of the project.

Every YAML (and JSON) file kfmap reads -- camera files, the simulator's
``scene.yaml``, scene files and the built-in presets -- goes through
:func:`read_yaml`. It reads plain data only and refuses what could make a
small file expensive or ambiguous, each with one line ``file:line: problem``:

- anchors and aliases (``&a`` / ``*a``): nine levels of ``[*a, *a, ...]`` in
  a few hundred bytes expand to billions of items (the "billion laughs");
- merge keys (``<<:``), which only make sense with aliases;
- files over ``max_bytes`` (1 MiB by default; no camera or scene file comes
  near it), read in a bounded way, so ``/dev/zero`` is refused too;
- nesting deeper than :data:`MAX_YAML_DEPTH` levels;
- duplicate keys (PyYAML would silently keep the last one), keys that are
  lists or mappings, tags other than PyYAML's safe ones.

A YAML syntax error is condensed from PyYAML's several lines to one:
``cam.yaml:3: not valid YAML: expected ',' or ']', but got ':' (while
parsing a flow sequence, from line 2)``.
"""

from __future__ import annotations

import os
from pathlib import Path

import yaml

__all__ = ["read_yaml", "YamlFileError", "MAX_YAML_BYTES", "MAX_YAML_DEPTH"]

#: Largest file :func:`read_yaml` reads by default (1 MiB).
MAX_YAML_BYTES = 1 << 20
#: Deepest nesting of lists and mappings :func:`read_yaml` accepts.
MAX_YAML_DEPTH = 64

_MAP_TAG = "tag:yaml.org,2002:map"
_SEQ_TAG = "tag:yaml.org,2002:seq"
_MERGE_TAG = "tag:yaml.org,2002:merge"
_ALIASES = "YAML anchors and aliases are not allowed here (&name, *name)"


class YamlFileError(ValueError):
    """A YAML file that cannot be read, or holds what kfmap refuses; the message is one line."""


class _Refused(yaml.YAMLError):
    """Raised inside the loader; turned into a :class:`YamlFileError` with the file's name."""

    def __init__(self, mark, problem: str):
        super().__init__(problem)
        self.problem_mark = mark
        self.problem = problem


class _SafePlainLoader(yaml.SafeLoader):
    """PyYAML's SafeLoader, refusing anchors and aliases and bounding the nesting as it composes."""

    def __init__(self, stream, max_depth: int):
        super().__init__(stream)
        self._max_depth = max_depth
        self._depth = 0

    def compose_node(self, parent, index):
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
            raise _Refused(event.start_mark, _ALIASES)
        if self._depth >= self._max_depth:
            raise _Refused(event.start_mark, f"nested more than {self._max_depth} levels deep")
        self._depth += 1
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def read_yaml(path, *, what: str = "camera file", max_bytes: int = MAX_YAML_BYTES,
              max_depth: int = MAX_YAML_DEPTH) -> tuple[object, dict[tuple, int]]:
    """Read a YAML (or JSON) file into plain data, with the line of every key.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    what : str, optional
        What the file is, for the messages (``"camera file"``, ``"scene file"``).
    max_bytes : int, optional
        Largest file read (default :data:`MAX_YAML_BYTES`, 1 MiB).
    max_depth : int, optional
        Deepest nesting of lists and mappings (default :data:`MAX_YAML_DEPTH`).

    Returns
    -------
    data : dict, list, scalar or None
        The document as plain Python data (``None`` for an empty file).
    lines : dict
        ``{key path: line}`` (1-based): ``()`` is the document, ``("a", 0)``
        is item 0 of the list under key ``a``. The line of a key path is where
        its value starts (the line after the key for a block list or mapping).

    Raises
    ------
    FileNotFoundError
        ``path`` does not exist.
    YamlFileError (a ValueError)
        One line ``file[:line]: problem``: a folder, an unreadable or too large
        file, not UTF-8 text, a YAML syntax error, or what the module docstring
        lists as refused.
    """
    path = Path(os.fspath(path))
    text = _read_text(path, what, max_bytes)
    try:
        loader = _SafePlainLoader(text, max_depth)   # checks the characters first
        try:
            node = loader.get_single_node()
            if node is None:
                return None, {}
            lines: dict[tuple, int] = {}
            return _plain(node, (), lines, loader), lines
        finally:
            loader.dispose()
    except yaml.YAMLError as exc:
        raise YamlFileError(_one_line(path, text, exc)) from None
    except RecursionError:   # not reached with a sane max_depth; never a traceback
        raise YamlFileError(f"{path}: nested too deeply to read") from None


def _read_text(path: Path, what: str, max_bytes: int) -> str:
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such {what}")
    if path.is_dir():
        raise YamlFileError(f"{path}: is a folder, not a {what}")
    limit = f"at most {_size(max_bytes)} is read as a {what}"
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise YamlFileError(f"{path}: the file is {_size(size)}; {limit}")
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)     # bounded: a pipe or /dev/zero does not say its size
    except OSError as exc:
        raise YamlFileError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise YamlFileError(f"{path}: the file holds more than {_size(max_bytes)}; {limit}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise YamlFileError(f"{path}: not a UTF-8 text file, so not a {what}") from None


def _size(n: int) -> str:
    if n >= 1 << 20:
        return f"{n / (1 << 20):.3g} MiB"
    if n >= 1 << 10:
        return f"{n / (1 << 10):.3g} KiB"
    return f"{n} bytes"


def _plain(node, path: tuple, lines: dict, loader: _SafePlainLoader):
    """Plain data of a composed node, filling ``lines``; refuses merge keys, odd keys, odd tags."""
    lines[path] = node.start_mark.line + 1
    if isinstance(node, yaml.MappingNode):
        if node.tag != _MAP_TAG:
            raise _Refused(node.start_mark, f"the YAML tag {node.tag} is not allowed here")
        out: dict = {}
        first_line: dict = {}
        for knode, vnode in node.value:
            if knode.tag == _MERGE_TAG:
                raise _Refused(knode.start_mark, "YAML merge keys (<<) are not allowed here")
            if not isinstance(knode, yaml.ScalarNode):
                raise _Refused(knode.start_mark, "a key must be a plain name, not a list or a "
                                                 "mapping")
            key = loader.construct_object(knode, deep=True)
            line = knode.start_mark.line + 1
            if key in first_line:
                raise _Refused(knode.start_mark, f"the key {key!r} appears twice (first on line "
                                                 f"{first_line[key]})")
            first_line[key] = line
            lines[path + (key,)] = line
            out[key] = _plain(vnode, path + (key,), lines, loader)
        return out
    if isinstance(node, yaml.SequenceNode):
        if node.tag != _SEQ_TAG:
            raise _Refused(node.start_mark, f"the YAML tag {node.tag} is not allowed here")
        return [_plain(item, path + (i,), lines, loader) for i, item in enumerate(node.value)]
    return loader.construct_object(node, deep=True)


def _one_line(path: Path, text: str, exc: yaml.YAMLError) -> str:
    """``file:line: problem`` from a PyYAML error (whose own text spans several lines)."""
    if isinstance(exc, _Refused):
        return f"{path}:{exc.problem_mark.line + 1}: {exc.problem}"
    if isinstance(exc, yaml.reader.ReaderError):
        line = text.count("\n", 0, max(exc.position, 0)) + 1
        char = f"#x{exc.character:04x}" if isinstance(exc.character, int) else repr(exc.character)
        return f"{path}:{line}: not valid YAML: the character {char} is not allowed in a YAML file"
    problem = getattr(exc, "problem", None)
    mark = getattr(exc, "problem_mark", None)
    context = getattr(exc, "context", None)
    context_mark = getattr(exc, "context_mark", None)
    if mark is None:
        mark = context_mark
    message = problem or context or " ".join(str(exc).split()) or type(exc).__name__
    if problem and context and problem.startswith("but "):
        message = f"{context} {problem}"             # PyYAML's two halves of one sentence
    elif problem and context:
        cline = (f", from line {context_mark.line + 1}"
                 if context_mark is not None and mark is not None
                 and context_mark.line != mark.line else "")
        message = f"{problem} ({context}{cline})"
    where = f"{path}:{mark.line + 1}" if mark is not None else f"{path}"
    return " ".join(f"{where}: not valid YAML: {message}".split())
