"""The value types of the ``kf`` flags: a value that cannot be real is refused by the parser.

Every flag of every command that takes a value is declared with one of the
``type=`` functions below (or with ``choices=``), so a bad value stops the
command in :meth:`ArgumentParser.parse_args`, with one line naming the flag,
before anything is read or written::

    kf localize: error: --fps must be a number > 0, got '0'

Numbers are checked for their range and for being finite (``nan`` and
``inf`` are never a value); paths for what can be checked before the work:
an input file exists, the folder of an output exists (or can be created) and
the output is not a folder (or, for a map store, is not something else than a
map store). What depends on the content of the inputs (a scene's runs, a
camera file's fields) is checked by the command before its first write.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import re

from kfcore import field_rule
from kfcore.io import StoreError, read_root_attributes
from kfcore.sim import list_presets, parse_size

__all__ = ["ArgumentParser", "integer", "real", "positive_int", "non_negative_int",
           "positive_float", "non_negative_float", "finite_float", "workers", "port",
           "from_rule", "existing_file", "output_file", "output_folder", "map_store_output",
           "frame_size", "pose", "preset_or_scene", "MAX_WORKERS"]

#: Most worker processes a command starts (more is a typing error, not a machine).
MAX_WORKERS = 256


class ArgumentParser(argparse.ArgumentParser):
    """An ``argparse`` parser whose errors are one line: ``kf CMD: error: --flag must be ...``.

    ``argparse`` prints the usage and then ``argument --flag: message``; here
    the usage is left out (``kf CMD --help`` shows it) and the message reads
    ``--flag must be ...`` (or ``--flag: ...``). The exit status stays 2.
    Sub-command parsers are of this class too (``add_subparsers`` uses the
    class of its parser).
    """

    def error(self, message: str):
        message = " ".join(str(message).split())
        found = re.match(r"argument ([^:]+): (.*)$", message)
        if found:
            name, text = found.groups()
            message = f"{name} {text}" if text.startswith("must ") else f"{name}: {text}"
        else:
            message = f"{message} (see {self.prog} --help)"
        self.exit(2, f"{self.prog}: error: {message}\n")


def _fail(message: str):
    raise argparse.ArgumentTypeError(message)


# ----------------------------------------------------------------------------- numbers
def _range_words(low, high, low_open, high_open, integer) -> str:
    kind = "an integer" if integer else "a number"
    if low is not None and high is not None:
        if integer and not (low_open or high_open):
            return f"{kind} from {low:g} to {high:g}"
        return (f"{kind} in {'(' if low_open else '['}{low:g}, {high:g}"
                f"{')' if high_open else ']'}")
    if low is not None:
        return f"{kind} {'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f"{kind} {'<' if high_open else '<='} {high:g}"
    return kind if integer else "a finite number"


def _in_range(value, low, high, low_open, high_open) -> bool:
    if low is not None and (value < low or (low_open and value == low)):
        return False
    if high is not None and (value > high or (high_open and value == high)):
        return False
    return True


def integer(low: int | None = None, high: int | None = None, *, none_words: tuple = (),
            name: str = "integer"):
    """A ``type=`` function: an integer ``low <= value <= high``.

    ``none_words`` (e.g. ``("none",)``) are words that give ``None``.
    """
    words = _range_words(low, high, False, False, True)
    if none_words:
        words += " or " + " / ".join(repr(w) for w in none_words)

    def parse(text):
        if str(text).strip().lower() in none_words:
            return None
        try:
            value = int(str(text).strip())
        except ValueError:
            _fail(f"must be {words}, got {text!r}")
        if not _in_range(value, low, high, False, False):
            _fail(f"must be {words}, got {text!r}")
        return value

    parse.__name__ = name
    return parse


def real(low: float | None = None, high: float | None = None, *, low_open: bool = False,
         high_open: bool = False, name: str = "number"):
    """A ``type=`` function: a finite number in the range (``low_open``: ``low < value``)."""
    words = _range_words(low, high, low_open, high_open, False)

    def parse(text):
        try:
            value = float(str(text).strip())
        except ValueError:
            _fail(f"must be {words}, got {text!r}")
        if not math.isfinite(value) or not _in_range(value, low, high, low_open, high_open):
            _fail(f"must be {words}, got {text!r}")
        return value

    parse.__name__ = name
    return parse


positive_int = integer(1, name="positive_int")
non_negative_int = integer(0, name="non_negative_int")
positive_float = real(0.0, low_open=True, name="positive_float")
non_negative_float = real(0.0, name="non_negative_float")
finite_float = real(name="finite_float")
workers = integer(1, MAX_WORKERS, name="workers")
port = integer(0, 65535, name="port")


def from_rule(params_class, field_name: str, *, none_words: tuple = ("none",)):
    """A ``type=`` function from the rule a parameter field was declared with.

    The bounds live once, in the :mod:`kfcore.parameters` declaration of
    ``params_class.field_name`` (e.g. ``MatchParams.n_features``); a field
    that allows ``None`` takes the ``none_words`` for it.
    """
    fields = {f.name: f for f in params_class.__dataclass_fields__.values()}
    rule = field_rule(fields[field_name])
    if rule.get("kind") != "number":
        raise TypeError(f"{params_class.__name__}.{field_name} is not a number field")
    nones = none_words if rule["none_means"] is not None else ()
    if rule["integer"]:
        if rule["low_open"]:
            raise TypeError("an integer field with an open lower bound: write its low + 1")
        return integer(rule["low"], rule["high"], none_words=nones, name=field_name)
    if nones:
        raise TypeError("a number field that allows None has no command-line type here")
    return real(rule["low"], rule["high"], low_open=rule["low_open"], name=field_name)


# ----------------------------------------------------------------------------- paths
def _creatable_folder(folder: Path, text: str):
    """Refuse when ``folder`` cannot be created or written: its nearest existing ancestor."""
    probe = folder
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        _fail(f"{probe} is not a folder, so {text} cannot be written")
    if not os.access(probe, os.W_OK | os.X_OK):
        _fail(f"cannot write into the folder {probe}")


def existing_file(text: str) -> str:
    """A ``type=`` function: a file that exists (not a folder)."""
    path = Path(text).expanduser()
    if not path.exists():
        _fail(f"no such file: {text}")
    if path.is_dir():
        _fail(f"{text} is a folder, not a file")
    return str(path)


def output_file(*suffixes: str):
    """A ``type=`` function: a file to write, in an existing folder, not a folder itself.

    ``suffixes`` (e.g. ``".png"``) restrict the name's ending (any case).
    """
    wanted = tuple(s.lower() for s in suffixes)

    def parse(text):
        path = Path(text).expanduser()
        if wanted and path.suffix.lower() not in wanted:
            _fail(f"must be a {' or '.join(wanted)} file, got {text!r}")
        if path.is_dir():
            _fail(f"{text} is a folder; give the name of a file to write")
        if not path.parent.is_dir():
            _fail(f"the folder {path.parent} does not exist")
        if not os.access(path.parent, os.W_OK | os.X_OK):
            _fail(f"cannot write into the folder {path.parent}")
        return str(path)

    parse.__name__ = "output_file"
    return parse


def output_folder(text: str) -> str:
    """A ``type=`` function: a folder to write (absent or a folder; its parents can be made)."""
    path = Path(text).expanduser()
    if path.exists() and not path.is_dir():
        _fail(f"{text} exists and is not a folder")
    _creatable_folder(path, text)
    return str(path)


def map_store_output(text: str) -> str:
    """A ``type=`` function: a map store to write, absent or a kfmap store to replace.

    Anything else at the path (a file, a foreign folder) is refused before
    the build, as :func:`kfcore.io.save_map` would refuse it after.
    """
    path = Path(text).expanduser()
    if path.name in ("", ".", ".."):
        _fail(f"{text!r} is not a usable store name")
    if path.is_symlink() or (path.exists() and not path.is_dir()):
        _fail(f"{text} exists and is not a map store folder; not replacing it")
    if path.exists():
        try:
            read_root_attributes(path)
        except StoreError as exc:
            if "newer than this software" not in str(exc):
                _fail(f"{exc}; not replacing it")
    _creatable_folder(path.parent, text)
    return str(path)


# ----------------------------------------------------------------------------- the rest
def frame_size(text: str) -> tuple[int, int]:
    """A ``type=`` function: ``WIDTHxHEIGHT`` (16 to 4096 pixels a side) as ``(w, h)``."""
    try:
        return parse_size(str(text))
    except ValueError:
        _fail(f"must be WIDTHxHEIGHT with 16 to 4096 pixels a side (e.g. 320x240), got {text!r}")


def pose(text: str) -> str:
    """A ``type=`` function: ``x,y,heading`` (metres, radians), three finite numbers.

    Returns the text (the command parses it with :func:`kfcore.cli.build.parse_pose`).
    """
    try:
        values = [float(v) for v in str(text).replace(" ", "").split(",")]
    except ValueError:
        values = []
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        _fail(f"must be x,y,heading: three finite numbers (metres, radians), got {text!r}")
    return str(text)


def preset_or_scene(text: str) -> str:
    """A ``type=`` function: a simulator preset name or an existing scene file."""
    presets = list_presets()
    if text in presets or Path(text).expanduser().is_file():
        return str(text)
    _fail(f"must be a preset ({', '.join(presets)}) or a scene file, got {text!r}")
