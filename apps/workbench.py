"""The kfmap workbench, served by Panel.

    panel serve apps/workbench.py                      # the built-in demo (built on first use)
    panel serve apps/workbench.py --args MAP.zarr      # a map store
    panel serve apps/workbench.py --args MAP.zarr --root DIR   # paths confined to DIR
    http://127.0.0.1:5006/workbench?map=MAP.zarr       # a map store inside the served folder
    http://127.0.0.1:5006/workbench?demo=paper-site    # the big demo (built on first use)

Every path the page or its URL names stays inside the served folder: ``--root
DIR``, by default the folder of MAP.zarr, or the demo cache without one
(README, "Trust model"). ``kf serve [MAP.zarr] [--root DIR]`` does the same and
binds to 127.0.0.1 by default.
"""

import os
import sys

# `panel serve` puts this file's folder on sys.path, where this file itself
# would shadow the `workbench` package: take the folder out first.
_here = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != _here]
if "workbench" in sys.modules and not hasattr(sys.modules["workbench"], "__path__"):
    del sys.modules["workbench"]

import panel as pn  # noqa: E402

from workbench.app import served_page  # noqa: E402

pn.extension(notifications=False)


def _server_args(argv):
    """``(MAP.zarr or None, --root DIR or None)`` from ``panel serve ... --args``."""
    map_path, root, rest = None, None, list(argv)
    while rest:
        arg = rest.pop(0)
        if arg == "--root" and rest:
            root = rest.pop(0)
        elif arg.startswith("--root="):
            root = arg.split("=", 1)[1]
        elif map_path is None:
            map_path = arg
    return map_path, root


served_map, served_folder = _server_args(sys.argv[1:])
served_page(served_map, root=served_folder).servable(title="kfmap workbench")
