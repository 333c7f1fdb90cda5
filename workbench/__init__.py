"""The workbench: browser / notebook views over kfcore.

Two layers, as in the HoloViz habit of keeping state apart from views:

* :mod:`workbench.state` -- the state, in ``param.Parameterized`` classes that
  never import Panel (``Session``, ``PairState``, ``StepperState``,
  ``MapState``, ``AnnotationState``, ``LocalizationState``, and
  ``MatchParamsMirror``, the matching parameters as parameters). They are
  usable and testable headless: set a parameter, read the state.
* :mod:`workbench.plots` -- HoloViews element builders (one figure each);
  :mod:`workbench.status_plots` (a localization run by frame status) and
  :mod:`workbench.trust_plots` (a map with its links by verdict, uncertainty
  ellipses and unanchored segments) beside it.
* :mod:`workbench.views` -- thin ``pn.viewable.Viewer`` classes that show the
  state with those plots (``PairInspector``, ``KeyframeStepper``, ``MapView``
  (with its ``LocalizationView``), ``SimilarityCurves``, ``AnnotationPanel``,
  ``MapsPanel`` and ``Workbench``),
  one module each. The app (``apps/workbench.py``) and the notebooks show the
  same objects.

The workbench uses kfcore only through its public names (``from kfcore
import X`` or ``from kfcore.<subpackage> import X``). Importing this package
does not import Panel; import :mod:`workbench.views` for that.
"""

from workbench.state import (
    AnnotationState, LocalizationState, MapState, PairState, Session, StepperState,
)

__all__ = ["Session", "PairState", "StepperState", "MapState", "AnnotationState",
           "LocalizationState"]
