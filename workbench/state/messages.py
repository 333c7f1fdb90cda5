"""One-line, user-facing texts of errors (what the page shows instead of a traceback)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["error_message", "cannot_message"]

#: errors whose own text is written for the user (shown without the class name)
_PLAIN_ERRORS = (ValueError, FileNotFoundError, PermissionError, IsADirectoryError,
                 NotADirectoryError, IndexError)


def error_message(exc: BaseException) -> str:
    """A one-line, user-facing description of ``exc``.

    Parameters
    ----------
    exc : BaseException
        The error.

    Returns
    -------
    str
        Its first line; prefixed with the class name unless the error is one
        whose text is meant for the user (``ValueError``, missing file, ...).
    """
    text = str(exc).strip() or type(exc).__name__
    if isinstance(exc, _PLAIN_ERRORS):
        return text.splitlines()[0]
    return f"{type(exc).__name__}: {text.splitlines()[0]}"


def cannot_message(what: str, path, exc: BaseException) -> str:
    """``"cannot <what> PATH: problem"`` without naming the path twice.

    Parameters
    ----------
    what : str
        The action, e.g. ``"open"`` or ``"save to"``.
    path : str or Path
        The path the action was on.
    exc : BaseException
        Why it failed.
    """
    msg = error_message(exc)
    for prefix in (f"{path}: ", f"{Path(str(path)).resolve()}: "):
        if msg.startswith(prefix):
            msg = msg[len(prefix):]
    return f"cannot {what} {path}: {msg}"
