"""``kf serve [MAP.zarr] [--root DIR] [--port N] [--address 127.0.0.1]``: the browser workbench.

Serves ``workbench.app.served_page`` (the page of ``apps/workbench.py``) with
Panel on 127.0.0.1 by default, on a map store or, without one, on the
built-in demo (built into the cache on first use). Every path the page or its
URL (``?map=``) names stays inside the served folder: ``--root DIR``, by
default the folder of MAP.zarr, or the demo cache. Prints the URL. Panel is
imported only when the command runs (kfcore itself never imports it). Ctrl-C
stops the server: exit status 130, as every ``kf`` command.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import socket

from kfcore.cli import UserError
from kfcore.io import load_map

__all__ = ["register", "run"]


def _check_listen(address: str, port: int) -> int:
    """The port to listen on (a free one for 0); UserError when ``address:port`` cannot be had."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind((address, port))
            return int(s.getsockname()[1])
    except socket.gaierror as exc:
        raise UserError(f"cannot listen on {address}: unknown address "
                        f"({exc.strerror or exc})") from None
    except (OSError, OverflowError) as exc:
        raise UserError(f"cannot listen on {address}:{port}: "
                        f"{getattr(exc, 'strerror', None) or exc}") from None


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "serve", help="serve the browser workbench (on a map, or on the built-in demo)",
        description="Serve the workbench in the browser: pair inspector, keyframe stepper, map, "
                    "similarity curves, annotations. Without MAP.zarr it opens on the built-in "
                    "demo (the 'tiny' simulator preset, built into $KFMAP_CACHE or "
                    "~/.cache/kfmap on first use). Whoever reaches the page can read and write "
                    "maps inside the served folder (--root), nothing outside it. Ctrl-C stops "
                    "the server.")
    p.add_argument("map", nargs="?", default=None, metavar="MAP.zarr",
                   help="map store to open (default: the built-in demo)")
    p.add_argument("--root", default=None, metavar="DIR",
                   help="the served folder: every path the page or its URL names (open, save "
                        "as, build, ?map=) must be inside it (default: the folder of MAP.zarr, "
                        "or the demo cache)")
    p.add_argument("--port", type=int, default=5006,
                   help="port to listen on (0: any free port; default 5006)")
    p.add_argument("--address", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: only this machine)")
    p.add_argument("--preset", default=None, choices=["tiny", "paper-site", "kidnap-site"],
                   help="demo preset when no map is given (default tiny)")
    p.add_argument("--show", action="store_true", help="open a browser tab")
    p.set_defaults(func=run)


def _served_folder(root, map_path: str | None) -> Path | None:
    """``--root`` checked (an existing folder holding the map), or None for the default."""
    if root is None:
        return None
    folder = Path(root).expanduser()
    if not folder.is_dir():
        raise UserError(f"--root {root}: no such folder")
    folder = folder.resolve()
    if map_path is not None:
        real = Path(os.path.realpath(map_path))
        if real != folder and folder not in real.parents:
            raise UserError(f"{map_path} is outside --root {folder}: give a folder that holds "
                            "the map")
    return folder


def run(args) -> int:
    if args.map is not None:
        path = Path(args.map).expanduser()
        if not path.exists():
            raise UserError(f"{path}: no such map store")
        load_map(path)  # a bad store is a one-line error here, before any server starts
        map_path = str(path.resolve())
    else:
        map_path = None
    root = _served_folder(getattr(args, "root", None), map_path)
    if not 0 <= args.port <= 65535:
        raise UserError(f"--port must be between 0 and 65535, got {args.port}")
    port = _check_listen(args.address, args.port)

    # lazy: the workbench (Panel, Bokeh, HoloViews: seconds to import) is needed only by this
    # command, and kfcore itself never imports a GUI library
    import panel as pn  # lazy: see above

    from workbench.app import served_page, served_root  # lazy: see above
    from workbench.demo_data import ensure_demo  # lazy: see above

    if map_path is None:
        print("kf serve: preparing the built-in demo (first use renders and builds it)...",
              flush=True)
        ensure_demo(args.preset or "tiny")
    folder = served_root(map_path, root)

    def page():
        pn.extension(notifications=False)
        return served_page(map_path, root=folder, preset=args.preset)

    url = f"http://{args.address}:{port}/workbench"
    print(f"kf serve: workbench at {url}  (Ctrl-C to stop)", flush=True)
    print(f"kf serve: the page reads and writes only inside {folder}", flush=True)
    server = pn.serve({"workbench": page}, port=port, address=args.address,
                      websocket_origin=[f"{args.address}:{port}", f"localhost:{port}"],
                      show=args.show, start=False, title="kfmap workbench")
    interrupted = []

    def on_sigint(*_):
        # Panel's own handler stops the loop as if nothing happened (exit 0): note the Ctrl-C
        interrupted.append(True)
        server.io_loop.asyncio_loop.call_soon_threadsafe(server.io_loop.stop)

    try:
        previous = signal.signal(signal.SIGINT, on_sigint)
    except ValueError:  # not the main thread: nothing to catch there
        previous = None
    try:
        server.start()
        server.io_loop.start()
    finally:
        server.stop()
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    if interrupted:
        raise KeyboardInterrupt  # kfcore.cli.main: "kf serve: interrupted", exit status 130
    return 0
