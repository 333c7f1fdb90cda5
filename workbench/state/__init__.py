"""The state of the workbench, in ``param.Parameterized`` classes that never import Panel.

One module per state: :class:`Session` (what the user works on), and one
state per view hanging off it -- :class:`PairState`, :class:`StepperState`,
:class:`MapState`, :class:`AnnotationState`, :class:`LocalizationState` --
plus :func:`run_table` / :class:`FrameEvidence` (a localization run by frame
status, one frame's best and runner-up keyframe), :func:`map_trust` /
:func:`health_lines` (a map's links by verdict, its uncertainty, its health
summary), :class:`SessionsState` / :func:`session_rows` (a merged map's sessions and
the annotator's verdict on each placement), :class:`MatchParamsMirror` (MatchParams as parameters, for ``pn.Param``) and
:func:`confine` (paths named by a served page, kept inside the served folder).
Usable and testable headless: set a parameter, read the state.
"""

from workbench.state.annotations import AnnotationState
from workbench.state.background import BackgroundWork
from workbench.state.localization import LocalizationState
from workbench.state.localization_table import FrameEvidence, frame_evidence, run_table
from workbench.state.map_health import HealthLine, MapTrust, health_lines, map_trust
from workbench.state.maps import MapState
from workbench.state.match_params_mirror import FIELD_NAMES, MatchParamsFields, MatchParamsMirror
from workbench.state.messages import cannot_message, error_message
from workbench.state.pair import PairState
from workbench.state.paths import OUTSIDE, confine, is_inside
from workbench.state.session import Session
from workbench.state.sessions import SessionRow, SessionsState, session_rows
from workbench.state.stepper import StepperState

__all__ = ["Session", "PairState", "StepperState", "MapState", "AnnotationState",
           "LocalizationState", "MatchParamsMirror", "MatchParamsFields", "FIELD_NAMES",
           "BackgroundWork", "error_message", "cannot_message", "confine", "is_inside", "OUTSIDE",
           "FrameEvidence", "frame_evidence", "run_table", "MapTrust", "HealthLine", "map_trust",
           "health_lines", "SessionsState", "SessionRow", "session_rows"]
