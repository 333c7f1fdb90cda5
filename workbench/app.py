"""Build the served workbench page (used by ``apps/workbench.py`` and ``kf serve``).

:func:`build_app` makes one :class:`workbench.views.Workbench` per browser
session: on a map store when one is given (``?map=/path/MAP.zarr`` in the URL
or ``panel serve apps/workbench.py --args MAP.zarr``), else on the built-in
demo (:func:`workbench.demo_data.ensure_demo`, built into the cache on first
use). A map that cannot be opened never gives a stack trace: the page opens
on the demo and says what is wrong with the map.
"""

from __future__ import annotations

import os
from pathlib import Path

from workbench.demo_data import PRESETS, ensure_demo
from workbench.frames import open_source
from workbench.state import Session, cannot_message
from workbench.views import Workbench

__all__ = ["build_app", "demo_workbench", "map_workbench"]

#: Preset of the built-in demo; ``KFMAP_DEMO_PRESET=paper-site`` for the big one.
DEMO_PRESET_ENV = "KFMAP_DEMO_PRESET"


def demo_workbench(preset: str | None = None, **kwargs) -> Workbench:
    """A workbench on the built-in demo (built on first use).

    Parameters
    ----------
    preset : str, optional
        Demo preset (default ``$KFMAP_DEMO_PRESET`` or ``tiny``).
    **kwargs
        More :class:`Workbench` parameters.
    """
    preset = preset or os.environ.get(DEMO_PRESET_ENV, "tiny")
    demo = ensure_demo(preset)
    session = Session.from_path(demo.study, map_path=demo.map_path)
    loc = open_source(demo.localize) if demo.localize is not None else None
    return Workbench(session=session, title=f"kfmap workbench - demo '{preset}'",
                     localize_frames=None if loc is None else loc.frames,
                     localize_groundtruth=None if loc is None else loc.groundtruth, **kwargs)


def map_workbench(map_path, **kwargs) -> Workbench:
    """A workbench on a map store (frames from the map's source when reachable).

    Parameters
    ----------
    map_path : str or Path
        The map store (MAP.zarr).
    **kwargs
        More :class:`Workbench` parameters.
    """
    session = Session.from_map(map_path)
    return Workbench(session=session, title="kfmap workbench", **kwargs)


def build_app(map_path=None, *, preset: str | None = None) -> Workbench:
    """The page: a :class:`Workbench`, with a notice when the map could not be opened.

    Parameters
    ----------
    map_path : str or Path, optional
        Map store to open; None opens the demo.
    preset : str, optional
        Demo preset (default ``$KFMAP_DEMO_PRESET`` or ``tiny``).
    """
    problem = None
    wb = None
    if map_path:
        p = Path(str(map_path)).expanduser()
        try:
            wb = map_workbench(p)
        except Exception as exc:  # shown in the page, never a traceback
            problem = cannot_message("open", p, exc)
    if wb is None:
        if preset is not None and preset not in PRESETS:
            problem = (f"unknown demo {preset!r} (choose {', '.join(PRESETS)})"
                       if problem is None else problem)
            preset = None
        wb = demo_workbench(preset)
        if problem:
            wb.notice = problem + " - showing the built-in demo instead."
            wb.maps.param.update(message=problem, ok=False)
    return wb
