"""Panel views of the workbench: thin ``pn.viewable.Viewer`` classes over the state.

Each view takes its state object(s) from :mod:`workbench.state`, builds its
widgets and HoloViews plots (:mod:`workbench.plots`) and shows them; all the
work happens in the state. One module per view: :class:`PairInspector`,
:class:`KeyframeStepper`, :class:`MapView`, :class:`SimilarityCurves`,
:class:`AnnotationPanel`, :class:`MapsPanel`, :class:`SessionsPanel` (a merged map's sessions, accept / reject a
placement; shown in the map view), :class:`LocalizationView` (a
run by frame status, a chosen frame's best and runner-up keyframe; shown in the
map view), and :class:`Workbench` (all of
them in tabs). The same objects are shown by ``apps/workbench.py`` and in a
notebook cell::

    import panel as pn
    pn.extension()
    from workbench.views import PairInspector
    PairInspector.from_session(session)
"""

from workbench.views.annotation_panel import AnnotationPanel
from workbench.views.keyframe_stepper import KeyframeStepper
from workbench.views.layout import Workbench
from workbench.views.localization_view import LocalizationView
from workbench.views.map_view import MapView
from workbench.views.maps_panel import MapsPanel
from workbench.views.pair_inspector import PairInspector
from workbench.views.sessions_panel import SessionsPanel
from workbench.views.similarity_curves import SimilarityCurves

__all__ = ["PairInspector", "KeyframeStepper", "MapView", "SimilarityCurves", "AnnotationPanel",
           "MapsPanel", "Workbench", "LocalizationView", "SessionsPanel"]
