"""The kfmap workbench, served by Panel.

    panel serve apps/workbench.py                      # the built-in demo (built on first use)
    panel serve apps/workbench.py --args MAP.zarr      # a map store
    http://127.0.0.1:5006/workbench?map=/path/MAP.zarr # a map store, from the URL
    http://127.0.0.1:5006/workbench?demo=paper-site    # the big demo (built on first use)

``kf serve [MAP.zarr]`` does the same and binds to 127.0.0.1 by default.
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

from workbench.app import build_app  # noqa: E402

pn.extension(notifications=False)

args = pn.state.session_args
map_path = args["map"][0].decode() if args.get("map") else (sys.argv[1] if len(sys.argv) > 1
                                                            else None)
preset = args["demo"][0].decode() if args.get("demo") else None

build_app(map_path, preset=preset).servable(title="kfmap workbench")
