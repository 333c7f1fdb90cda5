"""``--scheduler ADDRESS``: run a command's parallel work on an existing Dask cluster.

Shared by ``kf build``, ``kf localize``, ``kf demo`` (and ``kf merge``):
:func:`add_scheduler_argument` adds the flag (its value checked by the
parser, :func:`scheduler_address`), :func:`open_executor` makes the command's
:class:`kfcore.mapping.Executor` — local processes (``--workers``) or the
cluster's workers — and turns a scheduler that cannot be reached into one
line (exit 2) before the command writes anything.

The workers read the frames from the files themselves, so the input must be
an image folder the workers see at the same path (a shared file system);
``kf build --scheduler`` and ``kf localize --scheduler`` on a video say so in
one line. The module name starts with ``_``: it is a helper, not a command.
"""

from __future__ import annotations

import argparse
import re

from kfcore.cli import UserError
from kfcore.mapping import CONNECT_TIMEOUT_S, Executor, make_executor

__all__ = ["add_scheduler_argument", "scheduler_address", "open_executor",
           "SCHEDULER_SCHEMES"]

#: The address schemes of ``distributed`` a scheduler can listen on.
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")

_ADDRESS = re.compile(r"^(?:(?P<scheme>[a-z]+)://)?(?P<host>\[[0-9a-fA-F:.]+\]|[A-Za-z0-9_.-]+)"
                      r":(?P<port>[0-9]{1,5})/?$")


def scheduler_address(text: str) -> str:
    """``[tcp://]HOST:PORT`` (the ``type=`` of ``--scheduler``): the address, with its scheme."""
    found = _ADDRESS.match(text.strip())
    if not found:
        raise argparse.ArgumentTypeError(
            f"must be a Dask scheduler address [tcp://]HOST:PORT, got {text!r}")
    scheme = found["scheme"] or "tcp"
    if scheme not in SCHEDULER_SCHEMES:
        raise argparse.ArgumentTypeError(
            f"must use one of the schemes {', '.join(SCHEDULER_SCHEMES)}, got {scheme!r}")
    port = int(found["port"])
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"must have a port from 1 to 65535, got {text!r}")
    return f"{scheme}://{found['host']}:{port}"


def add_scheduler_argument(parser: argparse.ArgumentParser) -> None:
    """Add ``--scheduler ADDRESS`` to a command's parser."""
    parser.add_argument(
        "--scheduler", metavar="ADDRESS", type=scheduler_address, default=None,
        help="run the parallel work on the Dask cluster of this scheduler (tcp://HOST:PORT) "
             "instead of local processes (--workers is then ignored); its workers read the "
             "frames of an image folder from the same path; the result is the local run's, "
             f"byte for byte (an unreachable scheduler fails after {CONNECT_TIMEOUT_S:g} s)")


def open_executor(args, *, workers: int | None = None) -> Executor:
    """The executor of a command: ``--scheduler``'s cluster, else ``--workers`` local processes.

    Raises
    ------
    UserError
        The scheduler cannot be reached or has no workers (one line).
    """
    scheduler = getattr(args, "scheduler", None)
    n = workers if workers is not None else getattr(args, "workers", 1)
    try:
        return make_executor(workers=n, scheduler=scheduler)
    except ValueError as exc:
        raise UserError(f"--scheduler: {exc}" if scheduler else str(exc)) from None
