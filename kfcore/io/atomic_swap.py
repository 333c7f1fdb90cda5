"""Crash-safe replacement of a directory: write beside, fsync, swap into place, delete the old.

:func:`replace_directory` writes the new tree beside the target (same
folder, hidden name ``.NAME.kfmap-tmp-<pid>-<hex>``), fsyncs it, then swaps
it into place with Linux ``renameat2(RENAME_EXCHANGE)`` (one atomic step) and
deletes the old one. Where that call is missing (or the environment variable
``KFMAP_NO_RENAME_EXCHANGE`` is set) it renames the old tree aside
(``.NAME.kfmap-aside-...``), renames the new one into place, moves the old
one on to a trash name (before the carry-over reads it: see
:func:`_swap_by_two_renames`) and deletes it; if a crash falls between the
two renames, the complete aside copy is what :func:`find_leftovers` finds
(the map store reads it, see :func:`kfcore.io.store_format.resolve_store`)
and :func:`clean_leftovers` puts back. A crash, a ``kill -9`` or Ctrl-C at
any point leaves either the old or the new tree, complete, at the target;
leftovers are removed by the next :func:`clean_leftovers`.

Nothing here knows what the directory holds: the map store
(:mod:`kfcore.io.store_write`) passes its writer and its annotation carry-over
as callables.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
import ctypes
import errno
import os
from pathlib import Path
import re
import secrets
import shutil
import time
from typing import Any, Callable

__all__ = ["replace_directory", "find_leftovers", "clean_leftovers", "LEFTOVER_KINDS", "fsync_dir",
           "remove_entry"]

#: The hidden siblings a replacement uses: the new tree being written, the old
#: tree set aside (fallback only), a tree being deleted.
LEFTOVER_KINDS = ("tmp", "aside", "trash")

_LEFTOVER = re.compile(r"^\.(?P<name>.+)\.kfmap-(?P<kind>tmp|aside|trash)-(?P<pid>\d+)-[0-9a-f]+$")

_RENAME_EXCHANGE = 2
_AT_FDCWD = -100
_renameat2 = None

_ACTIVE: set[str] = set()  # hidden names this process's running replacements are using


# ---------------------------------------------------------------------------
# leftovers of interrupted replacements
# ---------------------------------------------------------------------------
def find_leftovers(path, kind: str) -> list[tuple[Path, int]]:
    """The hidden siblings of kind ``kind`` that replacements of ``path`` left.

    Parameters
    ----------
    path : str or os.PathLike
        The target directory.
    kind : {"tmp", "aside", "trash"}
        See :data:`LEFTOVER_KINDS`.

    Returns
    -------
    list of (pathlib.Path, int)
        Each leftover and the process id that made it.
    """
    path = Path(path)
    out = []
    parent = path.parent
    if not parent.is_dir():
        return out
    for entry in parent.iterdir():
        m = _LEFTOVER.match(entry.name)
        if m and m["name"] == path.name and m["kind"] == kind:
            out.append((entry, int(m["pid"])))
    return out


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _in_use(entry: Path, pid: int) -> bool:
    """Whether a hidden leftover may belong to a replacement that is still running."""
    if pid == os.getpid():
        return entry.name in _ACTIVE
    return _pid_alive(pid)


def clean_leftovers(path, *, is_complete: Callable[[Path], bool]) -> None:
    """Remove what interrupted replacements of ``path`` left behind; put back an aside copy.

    Leftovers of replacements still running (this process's, or a live
    process's) are not touched. An aside copy is renamed back to ``path``
    when ``path`` is missing (the replacement died between its two renames)
    and ``is_complete(copy)`` says it is whole; it is deleted otherwise.
    """
    path = Path(path)
    for kind in ("trash", "tmp"):
        for entry, pid in find_leftovers(path, kind):
            if not _in_use(entry, pid):
                shutil.rmtree(entry, ignore_errors=True)
    for entry, pid in find_leftovers(path, "aside"):
        if _in_use(entry, pid):
            continue
        if not path.exists() and is_complete(entry):
            os.rename(entry, path)  # the previous tree, set aside by a replacement that died
        else:
            _discard(entry, path)


# ---------------------------------------------------------------------------
# fsync
# ---------------------------------------------------------------------------
def _fsync_file(name: str) -> None:
    fd = os.open(name, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(folder) -> None:
    """Flush a folder's entries to disk (a rename inside it survives a crash); the one copy
    used by the store, the annotations and the place graph. A file system that cannot
    open or fsync a folder is let be."""
    try:
        fd = os.open(str(folder), os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems refuse fsync on directories
        pass
    finally:
        os.close(fd)


def remove_entry(parent, name: str) -> bool:
    """Remove ``parent/name`` (a folder) so that a reader sees it whole or gone: renamed to a
    hidden trash name first, then deleted; ``False`` when it was not there. The one copy used
    by the annotation items and the place graph."""
    parent = Path(parent)
    trash = parent / f".{name}.{secrets.token_hex(6)}.trash"
    try:
        os.rename(parent / name, trash)
    except FileNotFoundError:
        return False
    shutil.rmtree(trash, ignore_errors=True)
    fsync_dir(parent)
    return True


def _fsync_tree(folder: Path) -> None:
    """fsync every file, then every folder, of a tree.

    The calls run on a few threads: the file system commits concurrent fsyncs
    together, which is about ten times faster than one after the other here.
    """
    files, dirs = [], []
    for dirpath, _dirs, names in os.walk(folder, topdown=False):
        files.extend(os.path.join(dirpath, name) for name in names)
        dirs.append(Path(dirpath))
    with ThreadPoolExecutor(max_workers=8) as pool:
        list(pool.map(_fsync_file, files))
        list(pool.map(fsync_dir, dirs))


# ---------------------------------------------------------------------------
# the swap
# ---------------------------------------------------------------------------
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


def _hidden(path: Path, kind: str) -> Path:
    name = f".{path.name}.kfmap-{kind}-{os.getpid()}-{secrets.token_hex(4)}"
    _ACTIVE.add(name)
    return path.parent / name


def _discard(folder: Path, path: Path) -> None:
    """Rename ``folder`` (a copy of ``path``) to a trash name (atomic), then delete it."""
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


def _swap_by_two_renames(path: Path, tmp: Path) -> Path:
    """Put ``tmp`` at ``path`` without ``renameat2``; return where the old tree is now.

    The old tree goes aside (``.NAME.kfmap-aside-...``), the new one into
    place, and then the old one on to a trash name. That last rename closes a
    window: while ``path`` is missing, :func:`kfcore.io.store_format.resolve_store`
    sends readers and annotation writers to the aside copy, and a writer that
    looked the store up then may land its item there at any later moment, also
    after the carry-over scanned the copy (and the item would be deleted with
    it). Every step of a writer names its files by path, so once the copy has
    left the aside name no write can reach it any more (the writer's next step
    fails and it writes again, into the new tree at ``path``): the carry-over
    (``after_swap``) scans it only after that, and sees every item that did
    reach it.
    """
    aside = _hidden(path, "aside")
    os.rename(path, aside)
    try:
        os.rename(tmp, path)
    except BaseException:
        os.rename(aside, path)
        _ACTIVE.discard(aside.name)
        raise
    retired = _hidden(path, "trash")
    try:
        os.rename(aside, retired)
    finally:
        _ACTIVE.discard(aside.name)
    return retired


def replace_directory(path, write: Callable[[Path], None], *,
                      before_swap: Callable[[Path, Path], Any] | None = None,
                      after_swap: Callable[[Path, Path, Any], None] | None = None) -> Path:
    """Write a new directory tree and put it at ``path`` in one crash-safe step.

    Parameters
    ----------
    path : str or os.PathLike
        The target; it may exist (it is replaced) or not. Its parent folder
        must exist.
    write : callable
        ``write(folder)`` creates the new tree at ``folder`` (a hidden
        sibling of ``path`` that does not exist yet).
    before_swap : callable, optional
        ``before_swap(path, folder) -> state``, called when ``path`` exists,
        after ``write`` and before the fsync: to copy over what the new tree
        keeps of the old one.
    after_swap : callable, optional
        ``after_swap(old, path, state)``, called when an old tree was
        replaced, once the new tree is in place and before the old one
        (now at ``old``) is deleted: to carry over what reached the old tree
        meanwhile. By then ``old`` is a name that nothing resolves (not the
        target, not an aside copy), so nothing written by path reaches the old
        tree after ``after_swap`` began.

    Returns
    -------
    pathlib.Path
        ``path``.

    Notes
    -----
    An exception (or Ctrl-C) before the swap deletes the new tree and leaves
    the old one untouched; after the swap the new tree stays. Call
    :func:`clean_leftovers` first to tidy what earlier, killed calls left.
    """
    path = Path(path)
    old_exists = path.exists() or path.is_symlink()
    tmp = _hidden(path, "tmp")
    old = None
    swapped = False
    try:
        write(tmp)
        state = before_swap(path, tmp) if old_exists and before_swap is not None else None
        _fsync_tree(tmp)
        if not old_exists:
            os.rename(tmp, path)
            swapped = True
            fsync_dir(path.parent)
            return path
        if _exchange(tmp, path):
            swapped = True
            old = tmp
        else:
            old = _swap_by_two_renames(path, tmp)
            swapped = True
        fsync_dir(path.parent)
        if after_swap is not None:
            after_swap(old, path, state)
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
