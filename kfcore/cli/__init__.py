"""The ``kf`` command line.

Every subcommand lives in its own module of this package and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (called with
the parsed arguments, returning the exit code). Modules are discovered, so a
new command is a new file and nothing else.

Exit codes: 0 success, 1 the work ran but a check failed, 2 bad input or
usage (a clear message on stderr, no traceback), 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import signal
import sys

from kfcore import __version__

__all__ = ["main", "UserError"]


class UserError(Exception):
    """A problem with what the user gave us: printed as one line, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="kf",
        description="Keyframe maps of indoor spaces seen by an upward-looking camera.",
    )
    parser.add_argument("--version", action="version", version=f"kf {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"kf {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError, PermissionError, IsADirectoryError) as exc:
        # kfcore raises these with messages written for the user.
        print(f"kf {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # the clean-up ran on the way here; what is left of a `kf` run is the interpreter's
        # shutdown (joining worker processes): a second Ctrl-C must not turn the exit status
        # 130 into a death by SIGINT (a caller passing argv keeps its own handler)
        if argv is None:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        print(f"kf {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
