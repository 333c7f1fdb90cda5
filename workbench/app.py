"""Build the served workbench page (used by ``apps/workbench.py`` and ``kf serve``).

:func:`served_page` makes one :class:`workbench.views.Workbench` per browser
session, from its URL: on a map store when one is given (``?map=MAP.zarr`` in
the URL, or the served map of ``kf serve MAP.zarr`` / ``panel serve
apps/workbench.py --args MAP.zarr``), else on the built-in demo
(:func:`workbench.demo_data.ensure_demo`, built into the cache on first use).
A map that cannot be opened never gives a stack trace: the page opens on the
demo and says what is wrong with the map.

Every path the page or its URL names stays inside one folder, the *root*
(``kf serve --root DIR``; by default the folder of the served map, or the demo
cache): see :func:`workbench.state.paths.confine`.
"""

from __future__ import annotations

import os
from pathlib import Path

import panel as pn

from workbench.demo_data import PRESETS, cache_root, ensure_demo
from workbench.frames import open_source
from workbench.state import Session, cannot_message, confine
from workbench.views import Workbench

__all__ = ["build_app", "demo_workbench", "map_workbench", "served_root", "served_page"]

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


def served_root(map_path=None, root=None) -> Path:
    """The folder a served page may name paths in.

    Parameters
    ----------
    map_path : str or Path, optional
        The served map (chosen by whoever starts the server).
    root : str or Path, optional
        The folder given (``kf serve --root DIR``); it wins.

    Returns
    -------
    Path
        ``root``, else the folder of ``map_path``, else the demo cache
        (``$KFMAP_CACHE`` or ``~/.cache/kfmap``), resolved.
    """
    if root is not None and str(root).strip():
        return Path(str(root).strip()).expanduser().resolve()
    if map_path is not None and str(map_path).strip():
        return Path(str(map_path).strip()).expanduser().resolve().parent
    return cache_root().resolve()


def build_app(map_path=None, *, preset: str | None = None, root=None,
              fallback_map=None) -> Workbench:
    """The page: a :class:`Workbench`, with a notice when the map could not be opened.

    Parameters
    ----------
    map_path : str or Path, optional
        Map store to open; None opens the demo.
    preset : str, optional
        Demo preset (default ``$KFMAP_DEMO_PRESET`` or ``tiny``).
    root : str or Path, optional
        The served folder: ``map_path`` and every path the page names must be
        inside it (:func:`workbench.state.paths.confine`). None: anywhere
        (a notebook).
    fallback_map : str or Path, optional
        The map to show (with the notice) when ``map_path`` cannot be opened,
        instead of the demo: the served map, when a URL names another one.
        Chosen by whoever starts the server, so it is not confined.
    """
    problem = None
    wb = None
    root = None if root is None else str(Path(str(root)).expanduser().resolve())
    kwargs = {} if root is None else {"root": root}
    if map_path:
        text = str(map_path).strip()
        try:
            p = Path(text).expanduser() if root is None else confine(root, text)
            wb = map_workbench(p, **kwargs)
        except Exception as exc:  # shown in the page, never a traceback
            problem = cannot_message("open", text, exc)
    if wb is None and problem and fallback_map:
        try:
            wb = map_workbench(Path(str(fallback_map)).expanduser(), **kwargs)
        except Exception:  # the demo follows, with the first problem
            wb = None
        else:
            wb.notice = f"{problem} - showing {Path(str(fallback_map)).name} instead."
            wb.maps.param.update(message=problem, ok=False)
    if wb is None:
        if preset is not None and preset not in PRESETS:
            problem = (f"unknown demo {preset!r} (choose {', '.join(PRESETS)})"
                       if problem is None else problem)
            preset = None
        wb = demo_workbench(preset, **kwargs)
        if problem:
            wb.notice = problem + " - showing the built-in demo instead."
            wb.maps.param.update(message=problem, ok=False)
    return wb


def _url_arg(args: dict, name: str) -> str | None:
    values = args.get(name) or []
    if not values:
        return None
    value = values[0]
    return value.decode("utf-8", "replace") if isinstance(value, bytes) else str(value)


def served_page(map_path=None, *, root=None, preset: str | None = None) -> Workbench:
    """The page of one browser session, from its URL (``?map=MAP.zarr``, ``?demo=PRESET``).

    Parameters
    ----------
    map_path : str or Path, optional
        The served map, opened when the URL names none.
    root : str or Path, optional
        The served folder (default :func:`served_root` of ``map_path``); a
        ``?map=`` outside it (or one that cannot be opened) shows the served map
        (the demo without one) with the message, e.g. ``outside the served
        folder``.
    preset : str, optional
        Demo preset when no map opens (``?demo=`` wins).
    """
    args = pn.state.session_args or {}
    url_map, url_demo = _url_arg(args, "map"), _url_arg(args, "demo")
    return build_app(url_map if url_map else map_path, preset=url_demo or preset,
                     root=served_root(map_path, root),
                     fallback_map=map_path if url_map else None)
