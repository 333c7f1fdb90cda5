"""The ``kf`` command line.

Every subcommand lives in its own module of this package and exposes
``register(subparsers)``, which adds its parser and sets ``func`` (called with
the parsed arguments, returning the exit code). Modules are discovered, so a
new command is a new file and nothing else. Every flag that takes a value is
declared with a type of :mod:`kfcore.cli.arguments`, so a value that cannot be
real is refused by the parser, in one line, before the command starts.

Exit codes, the same for every command:

- 0 success; 1 the work ran but a check failed;
- 2 bad input or usage (one line ``kf CMD: error: ...`` on stderr, no traceback);
- 130 interrupted (Ctrl-C), also when the command itself stops on it (``kf serve``);
- 141 the reader of the output went away (``kf info MAP | head -2``): the
  command stops quietly, no traceback, with the status a shell reports for
  ``git log | head -2`` (128 + SIGPIPE).
"""

from __future__ import annotations

import importlib
import os
import pkgutil
import signal
import sys
import threading

from kfcore import __version__
from kfcore.cli.arguments import ArgumentParser

__all__ = ["main", "UserError", "build_parser", "EXIT_USAGE", "EXIT_INTERRUPTED",
           "EXIT_BROKEN_PIPE"]

#: Exit status of bad input or usage.
EXIT_USAGE = 2
#: Exit status after Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130
#: Exit status when the reader of the output went away (128 + SIGPIPE, as a shell reports git's).
EXIT_BROKEN_PIPE = 141


class UserError(Exception):
    """A problem with what the user gave us: printed as one line, exit code 2."""


def build_parser() -> ArgumentParser:
    """The ``kf`` parser with every command's sub-parser (the command modules, discovered)."""
    parser = ArgumentParser(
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


class _Interrupts:
    """The SIGINT handler of a ``kf`` run: raises KeyboardInterrupt, as Python's does, and counts.

    A command that stops on the KeyboardInterrupt and returns (``kf serve``
    stops its server so) still ends with status 130: :func:`main` sees the count.
    """

    def __init__(self):
        self.count = 0

    def __call__(self, signum, frame):
        self.count += 1
        raise KeyboardInterrupt


def _one_line(exc: BaseException) -> str:
    """The message of an exception on one line (an OSError as ``path: reason``)."""
    if isinstance(exc, OSError) and exc.strerror and exc.filename:
        text = f"{exc.filename}: {exc.strerror}"
        if exc.filename2:
            text = f"{exc.filename} -> {exc.filename2}: {exc.strerror}"
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def _stdout_to_devnull() -> None:
    """Point the stdout file descriptor at /dev/null (the Python docs' "Note on SIGPIPE").

    What is still buffered then goes nowhere at the interpreter's exit instead
    of raising a second BrokenPipeError there.
    """
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, sys.stdout.fileno())
        finally:
            os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass  # not a real file (captured output): nothing is flushed at exit


def main(argv: list[str] | None = None) -> int:
    """Run ``kf`` with ``argv`` (default: the process's arguments); returns the exit status."""
    in_main_thread = threading.current_thread() is threading.main_thread()
    interrupts = _Interrupts()
    restore = in_main_thread
    previous = signal.signal(signal.SIGINT, interrupts) if in_main_thread else None
    command = "kf"
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:   # --help, --version, or a bad value (one line printed)
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
            sys.stdout.flush()
            return code
        if args.command:
            command = f"kf {args.command}"
        if not getattr(args, "func", None):
            parser.print_help()
            sys.stdout.flush()
            return EXIT_USAGE
        try:
            code = int(args.func(args) or 0)
        except BrokenPipeError:
            raise
        except (UserError, ValueError, OSError) as exc:
            # kfcore raises ValueError (and FileNotFoundError...) with messages written for the
            # user; an OSError the system gave (disk full, read-only folder) names its path
            print(f"{command}: error: {_one_line(exc)}", file=sys.stderr)
            code = EXIT_USAGE
        sys.stdout.flush()
        if interrupts.count:
            raise KeyboardInterrupt  # the command stopped on Ctrl-C and returned: still 130
        return code
    except BrokenPipeError:
        # the reader went away (`kf info MAP | head -2`): stop quietly, as git does
        _stdout_to_devnull()
        return EXIT_BROKEN_PIPE
    except KeyboardInterrupt:
        # the clean-up ran on the way here; what is left of a `kf` run is the interpreter's
        # shutdown (joining worker processes): a second Ctrl-C must not turn the exit status
        # 130 into a death by SIGINT (a caller passing argv gets its own handler back)
        if argv is None and in_main_thread:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            restore = False
        try:
            print(f"{command}: interrupted", file=sys.stderr)
        except BrokenPipeError:
            pass
        return EXIT_INTERRUPTED
    finally:
        if restore:
            signal.signal(signal.SIGINT, signal.default_int_handler if previous is None
                          else previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
