"""Paths named by the served page or its URL, confined to the served folder (no Panel here).

Whoever reaches a served workbench types paths into it (open, save as, build
from, build to) or puts one in its URL (``?map=``). :func:`confine` turns
such a text into a path inside one root folder (``kf serve --root DIR``), or
refuses it with a one-line ``ValueError`` that never says whether anything
exists outside the folder:

* relative paths are relative to the root; absolute ones must lie inside it;
* ``~`` and ``~/...`` are the server user's home (inside the root or refused);
  ``~name`` is a plain name (no look-up of other users);
* a ``..`` component is refused, even when the path would come back inside;
* symbolic links are followed (also dangling ones, to where they would lead):
  the place the path finally names must be the root or inside it;
* empty text, NUL and other control characters are refused.
"""

from __future__ import annotations

import os
from pathlib import Path, PurePosixPath

__all__ = ["confine", "is_inside", "OUTSIDE"]

#: the whole message of a path outside the served folder (the same for every such path)
OUTSIDE = "outside the served folder"


def is_inside(root, path) -> bool:
    """Whether the resolved ``path`` is the resolved ``root`` or inside it."""
    r = Path(os.path.realpath(root))
    p = Path(os.path.realpath(path))
    return p == r or r in p.parents


def confine(root, user_text) -> Path:
    """The path ``user_text`` names inside ``root``, with its symbolic links resolved.

    Parameters
    ----------
    root : str or os.PathLike
        The served folder.
    user_text : str
        What the page or the URL gave (surrounding blanks are ignored).

    Returns
    -------
    Path
        The resolved path (it may not exist yet: a map to save or build).

    Raises
    ------
    ValueError
        One line: ``outside the served folder`` (the same text whether or not
        the place exists), or what is wrong with the text (empty, a control
        character, a ``..`` component).
    """
    text = "" if user_text is None else str(user_text).strip()
    if not text:
        raise ValueError("give a path inside the served folder")
    if any(ord(c) < 32 or ord(c) == 127 for c in text):
        raise ValueError("a path cannot hold control characters (NUL, newline, ...)")
    if ".." in PurePosixPath(text).parts:
        raise ValueError("'..' is not allowed in a path: give a path inside the served folder")
    if text == "~" or text.startswith("~/"):
        try:
            home = Path.home()
        except (RuntimeError, KeyError, OSError):
            raise ValueError(OUTSIDE) from None
        text = str(home) + text[1:]
    base = Path(os.path.realpath(root))
    candidate = Path(text) if os.path.isabs(text) else base / text
    try:
        resolved = Path(os.path.realpath(candidate))
    except (OSError, ValueError, RuntimeError):
        raise ValueError(OUTSIDE) from None
    if resolved != base and base not in resolved.parents:
        raise ValueError(OUTSIDE)
    return resolved
