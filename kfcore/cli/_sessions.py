"""What ``kf merge``, ``kf build --append`` and ``kf build-many --merge`` share.

The check of the inputs before any work (:func:`check_merge_inputs`: two or
more stores, none given twice, one schema version), the type of a flag that
names an existing map (:func:`existing_map_store`), the report of a merge
(:func:`report`: one line per map, a left-out map also on stderr) and the
session added by ``kf build --append`` (:func:`load_append_target`,
:func:`append_session`). The module name starts with ``_``: it is a helper,
not a command.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from kfcore.cli import UserError
from kfcore.io import SCHEMA_VERSION, load_map, read_root_attributes
from kfcore.mapping import MergeParams, camera_differences, merge_maps

__all__ = ["EXIT_NOTHING_PLACED", "existing_map_store", "check_merge_inputs", "report",
           "load_append_target", "append_session"]

#: Exit status when the merge ran but placed no map: nothing is written.
EXIT_NOTHING_PLACED = 1


def existing_map_store(text: str) -> str:
    """A ``type=`` function: an existing kfmap map store (read by this software)."""
    try:
        read_root_attributes(Path(text).expanduser())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"must be an existing map store: {exc}") from None
    return str(Path(text).expanduser())


def check_merge_inputs(paths, *, new_version: int | None = None) -> list[int]:
    """Check the stores to merge before any work; their schema versions.

    ``new_version``: the version of a map built now and merged with them
    (``kf build --append``).

    Raises
    ------
    UserError
        Fewer than two maps, a store given twice, a store that is not a kfmap
        map, maps of different schema versions (one line).
    """
    if len(paths) + (new_version is not None) < 2:
        raise UserError(f"a merge needs at least two maps, got {len(paths)}")
    seen = {}
    for path in paths:
        key = Path(path).expanduser().resolve()
        if key in seen:
            raise UserError(f"{path} is given twice; give each map once")
        seen[key] = path
    versions = []
    for path in paths:
        try:
            _folder, attrs = read_root_attributes(path)
        except ValueError as exc:
            raise UserError(str(exc)) from None
        versions.append(int(attrs["kfmap"]["schema_version"]))
    names = [str(p) for p in paths] + ([] if new_version is None else ["the new map"])
    every = versions + ([] if new_version is None else [new_version])
    if len(set(every)) > 1:
        which = ", ".join(f"{p}: {v}" for p, v in zip(names, every))
        raise UserError(f"the maps have different schema versions ({which}); rebuild the older "
                        "maps with this kfmap so that all have the same")
    return versions


def report(result, *, command: str = "kf merge") -> None:
    """Print a merge's report: one line per map; a left-out map also on stderr."""
    for line in result.lines():
        print(line)
    for placement in result.left_out:
        print(f"{command}: {placement.source} left out: {placement.reason}", file=sys.stderr)


def load_append_target(path, camera):
    """The map ``kf build --append`` adds a session to, checked before the build.

    Raises
    ------
    UserError
        Another schema version than this software writes, or another camera than the frames'.
    """
    check_merge_inputs([path], new_version=SCHEMA_VERSION)
    target = load_map(path)
    diff = camera_differences(target.camera, camera)
    if diff:
        raise UserError(f"--append {path}: the frames' camera is not the map's "
                        f"({'; '.join(diff)}); a session must come from the same camera")
    return target


def append_session(target, kmap, args, source, executor):
    """``target`` with ``kmap`` placed as a new session, or None (reported) when it cannot be."""
    result = merge_maps([target, kmap], sources=[str(args.append), str(source)],
                        params=MergeParams(), executor=executor,
                        command=f"kf build {args.input} --append {args.append}")
    report(result, command="kf build")
    if result.left_out:
        print(f"kf build: the new session could not be placed on {args.append}; nothing written",
              file=sys.stderr)
        return None
    return result.kmap
