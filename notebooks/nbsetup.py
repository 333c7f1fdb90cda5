"""What the notebooks of ``notebooks/`` share: their settings and two plot helpers.

Each notebook imports this module (``from nbsetup import ...``), which Python
finds because a Jupyter kernel starts in the notebook's folder
(``tests/test_notebooks.py`` puts ``notebooks/`` on ``PYTHONPATH`` instead,
as it runs the kernel in a temporary folder).

Every notebook reads two environment variables through
:func:`read_notebook_settings`:

``KFMAP_NOTEBOOK_QUICK=1``
    the small settings the test suite uses (fewer sweep points, a subset of
    frames; each notebook says which);
``KFMAP_NOTEBOOK_OUT=DIR``
    where the notebook writes what it makes (maps, frames); default: a new
    temporary folder.
"""

from __future__ import annotations

import os
from pathlib import Path
import tempfile
from typing import NamedTuple
import warnings

import holoviews as hv
import numpy as np
import pandas as pd
from tqdm import TqdmWarning

__all__ = ["NotebookSettings", "read_notebook_settings", "scene_outline", "underlay"]

#: environment variable: any value but "" or "0" turns quick mode on
QUICK_VARIABLE = "KFMAP_NOTEBOOK_QUICK"
#: environment variable: the folder a notebook writes into
OUT_VARIABLE = "KFMAP_NOTEBOOK_OUT"


class NotebookSettings(NamedTuple):
    """The settings of one notebook run (unpack it: ``QUICK, OUT = read_notebook_settings()``).

    Attributes
    ----------
    quick : bool
        The small settings the tests use (``KFMAP_NOTEBOOK_QUICK``).
    out : pathlib.Path
        The existing folder the notebook writes into (``KFMAP_NOTEBOOK_OUT``).
    """

    quick: bool
    out: Path


def read_notebook_settings(environ=None) -> NotebookSettings:
    """Read the notebook's settings and prepare the session for it.

    Besides reading the settings, this creates the output folder, sets pandas
    to show three decimals, silences tqdm's warning that ``tqdm.auto`` wants
    ipywidgets (its text bars are fine in a notebook) and prints the settings.

    Parameters
    ----------
    environ : mapping, optional
        The environment to read (default: ``os.environ``).

    Returns
    -------
    NotebookSettings
        Quick mode and the output folder.
    """
    environ = os.environ if environ is None else environ
    quick = environ.get(QUICK_VARIABLE, "").strip() not in ("", "0")
    out = Path(environ.get(OUT_VARIABLE) or tempfile.mkdtemp(prefix="kfmap-notebook-"))
    out.mkdir(parents=True, exist_ok=True)
    warnings.filterwarnings("ignore", category=TqdmWarning)
    pd.set_option("display.precision", 3)
    print(f"quick mode: {quick}; writing into {out}")
    return NotebookSettings(quick=quick, out=out)


def underlay(plot, *layers, **options) -> hv.Overlay:
    """``layers`` drawn under a workbench plot, keeping its size, axes and legend.

    Parameters
    ----------
    plot : holoviews.Element or holoviews.Overlay
        A plot of :mod:`workbench.plots`; its bokeh plot options are kept.
    *layers : holoviews.Element or holoviews.Overlay
        What to draw under it, bottom first.
    **options
        Further plot options of the overlay (``title=...``), over the kept ones.

    Returns
    -------
    holoviews.Overlay
        The layers, then the plot's own elements.
    """
    kept = hv.Store.lookup_options("bokeh", plot, "plot").kwargs
    flat = [el for layer in (*layers, plot)
            for el in (layer.values() if isinstance(layer, hv.Overlay) else [layer])]
    return hv.Overlay(flat).opts(**{**kept, **options})


def scene_outline(scene) -> hv.Overlay:
    """The rooms and corridors of a simulator scene: their outlines and names.

    Parameters
    ----------
    scene : kfcore.sim.Scene
        The scene of a simulated run (``run.scene``).

    Returns
    -------
    holoviews.Overlay
        Gray outlines in metres (``x``, ``y``) with each space's name at its centre.
    """
    outline = hv.Path([np.vstack([s.polygon, s.polygon[:1]]) for s in scene.spaces],
                      kdims=["x", "y"]).opts(color="#888888", line_width=1)
    centres = np.array([s.polygon.mean(0) for s in scene.spaces])
    names = hv.Labels((centres[:, 0], centres[:, 1], [s.name for s in scene.spaces]),
                      kdims=["x", "y"], vdims=["name"]).opts(text_color="#888888",
                                                             text_font_size="9pt")
    return outline * names
