"""``kf serve [MAP.zarr] [--port N] [--address 127.0.0.1]``: the browser workbench.

Serves ``workbench.app.build_app`` (the page of ``apps/workbench.py``) with
Panel on 127.0.0.1 by default, on a map store or, without one, on the
built-in demo (built into the cache on first use). Prints the URL. Panel is
imported only when the command runs (kfcore itself never imports it).
"""

from __future__ import annotations

from pathlib import Path
import socket

from kfcore.cli import UserError
from kfcore.io import load_map

__all__ = ["register", "run"]


def _free_port(address: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((address, 0))
        return int(s.getsockname()[1])


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "serve", help="serve the browser workbench (on a map, or on the built-in demo)",
        description="Serve the workbench in the browser: pair inspector, keyframe stepper, map, "
                    "similarity curves, annotations. Without MAP.zarr it opens on the built-in "
                    "demo (the 'tiny' simulator preset, built into $KFMAP_CACHE or "
                    "~/.cache/kfmap on first use). Ctrl-C stops the server.")
    p.add_argument("map", nargs="?", default=None, metavar="MAP.zarr",
                   help="map store to open (default: the built-in demo)")
    p.add_argument("--port", type=int, default=5006,
                   help="port to listen on (0: any free port; default 5006)")
    p.add_argument("--address", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: only this machine)")
    p.add_argument("--preset", default=None, choices=["tiny", "paper-site", "kidnap-site"],
                   help="demo preset when no map is given (default tiny)")
    p.add_argument("--show", action="store_true", help="open a browser tab")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.map is not None:
        path = Path(args.map).expanduser()
        if not path.exists():
            raise UserError(f"{path}: no such map store")
        load_map(path)  # a bad store is a one-line error here, before any server starts
        map_path = str(path.resolve())
    else:
        map_path = None
    if not 0 <= args.port <= 65535:
        raise UserError(f"--port must be between 0 and 65535, got {args.port}")
    port = args.port or _free_port(args.address)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind((args.address, port))
    except OSError as exc:
        raise UserError(f"cannot listen on {args.address}:{port}: {exc.strerror or exc}") from None

    # lazy: the workbench (Panel, Bokeh, HoloViews: seconds to import) is needed only by this
    # command, and kfcore itself never imports a GUI library
    import panel as pn  # lazy: see above

    from workbench.app import build_app  # lazy: see above
    from workbench.demo_data import ensure_demo  # lazy: see above

    if map_path is None:
        print("kf serve: preparing the built-in demo (first use renders and builds it)...",
              flush=True)
        ensure_demo(args.preset or "tiny")

    def page():
        pn.extension(notifications=False)
        return build_app(map_path, preset=args.preset)

    url = f"http://{args.address}:{port}/workbench"
    print(f"kf serve: workbench at {url}  (Ctrl-C to stop)", flush=True)
    server = pn.serve({"workbench": page}, port=port, address=args.address,
                      websocket_origin=[f"{args.address}:{port}", f"localhost:{port}"],
                      show=args.show, start=False, title="kfmap workbench")
    try:
        server.start()
        server.io_loop.start()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return 0
