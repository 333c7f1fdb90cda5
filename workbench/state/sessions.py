"""The sessions of a merged map and an annotator's verdict on each placement (no Panel here).

A merged map (:func:`kfcore.mapping.merge_maps`, ``kf merge``) holds the
keyframes of several source maps (robots, days), one *session* each:
``kmap.session_of_keyframe`` gives each keyframe's, ``kmap.session_info`` one
record per session (its ``source``, and ``placement``: ``status``
``"reference"`` / ``"placed"`` / ``"left out"``, the ``reason``, ``n_pairs``).
The session a merge placed is joined to the others by its *cross-map links*:
the closures between keyframes of two sessions, which the merge notes
``"merge: ..."`` (verified; those the robust solve switched off are kept
unverified). :func:`session_rows` gathers, per session, what the map view
draws and the legend names; :class:`SessionsState` adds the annotator's
decision on a placement (accept / reject, a note), stored per session in the
map store (:meth:`kfcore.Annotations.set_placement_decision`) through
:class:`workbench.state.AnnotationState`.

Usable headless: set :attr:`SessionsState.session` and :attr:`SessionsState.note`,
trigger :attr:`SessionsState.accept` or :attr:`SessionsState.reject`, read
:attr:`SessionsState.rows`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import param

from workbench.state.annotations import AnnotationState
from workbench.state.maps import MapState

__all__ = ["SESSION_COLORS", "REJECTED_COLOR", "SessionRow", "session_rows", "cross_map_links",
           "SessionsState"]

#: Colours of the sessions, in order (no red: red is a rejected placement).
SESSION_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
                  "#bcbd22")
#: Colour of a rejected session's keyframes and cross-map links.
REJECTED_COLOR = "#d62728"


@dataclass(frozen=True)
class SessionRow:
    """One session of a merged map, as the map view draws it and its legend names it.

    Attributes
    ----------
    session : int
        Its number (``kmap.session_of_keyframe``).
    source : str
        Where it came from (the map given to the merge).
    status : str
        ``"reference"``, ``"placed"``, ``"left out"`` (or what the record says).
    reason : str
        Why the merge placed it or left it out.
    keyframes : numpy.ndarray
        Its keyframes (indices into the map).
    cross_links : tuple of int
        Indices into ``kmap.links`` of the verified cross-map links that placed it
        (a link between two sessions places the later one, which the merge placed
        on the earlier).
    switched_off : tuple of int
        Its cross-map links the robust solve switched off (kept, not used).
    decision : bool or None
        The annotator's verdict on its placement: accepted, rejected, not reviewed.
    note : str or None
        The annotator's note.
    author : str or None
        Who decided.
    color : str
        Its colour in the map view and the legend.
    """

    session: int
    source: str
    status: str
    reason: str
    keyframes: np.ndarray
    cross_links: tuple
    switched_off: tuple
    decision: bool | None
    note: str | None
    author: str | None
    color: str

    @property
    def rejected(self) -> bool:
        """The annotator rejected its placement."""
        return self.decision is False

    @property
    def decidable(self) -> bool:
        """A merge placed it: its placement can be accepted or rejected."""
        return self.status == "placed"

    @property
    def verdict(self) -> str:
        """``"accepted"``, ``"REJECTED"``, ``"not reviewed"`` or ``""`` (nothing to review)."""
        if self.decision is None:
            return "not reviewed" if self.decidable else ""
        return "accepted" if self.decision else "REJECTED"

    @property
    def label(self) -> str:
        """The legend entry: number, source, status, keyframes and the verdict."""
        text = (f"session {self.session}: {self.source} ({self.status}, "
                f"{len(self.keyframes)} keyframes)")
        if self.decision is not None:
            text += f", placement {self.verdict}"
        return text


def cross_map_links(kmap) -> list[int]:
    """Indices into ``kmap.links`` of the links between keyframes of two sessions."""
    ses = kmap.session_of_keyframe
    return [j for j, ln in enumerate(kmap.links) if ses[ln.src] != ses[ln.dst]]


def _placed_session_history(record: dict) -> dict:
    placement = record.get("placement")
    placement = placement if isinstance(placement, dict) else {}
    earlier = [p for p in record.get("earlier_placements") or [] if isinstance(p, dict)]
    placed = [p for p in [placement, *earlier] if p.get("status") == "placed"]
    return placed[0] if placed else placement


def session_rows(kmap, decisions: dict | None = None) -> list[SessionRow]:
    """One :class:`SessionRow` per session of ``kmap`` (empty for a map of one session).

    Parameters
    ----------
    kmap : kfcore.KeyframeMap
    decisions : dict, optional
        ``{session: record}`` of the placement decisions
        (:meth:`kfcore.Annotations.placement_decisions`).
    """
    if kmap is None or kmap.n_sessions < 2:
        return []
    decisions = decisions or {}
    ses = kmap.session_of_keyframe
    info = list(kmap.session_info) + [{}] * (kmap.n_sessions - len(kmap.session_info))
    cross = cross_map_links(kmap)
    rows = []
    for s, record in enumerate(info):
        record = record if isinstance(record, dict) else {}
        placement = _placed_session_history(record)
        mine = [j for j in cross if max(ses[kmap.links[j].src], ses[kmap.links[j].dst]) == s]
        d = decisions.get(s)
        rows.append(SessionRow(
            session=s, source=str(record.get("source") or f"session {s}"),
            status=str(placement.get("status") or ("reference" if s == 0 else "unknown")),
            reason=str(placement.get("reason") or ""),
            keyframes=np.flatnonzero(ses == s),
            cross_links=tuple(j for j in mine if kmap.links[j].verified),
            switched_off=tuple(j for j in mine if not kmap.links[j].verified),
            decision=None if d is None else bool(d.get("accepted")),
            note=None if d is None else d.get("note"),
            author=None if d is None else d.get("author"),
            color=SESSION_COLORS[s % len(SESSION_COLORS)]))
    return rows


class SessionsState(param.Parameterized):
    """The sessions of the open map and the annotator's decision on each placement.

    :attr:`rows` follows the open map and its annotations (another browser's
    decision shows after :meth:`AnnotationState.refresh`). Triggering
    :attr:`accept` or :attr:`reject` stores the decision on :attr:`session`
    with :attr:`note` (a session the merge did not place is refused with a
    :attr:`message`); :attr:`clear` removes it.
    """

    rows = param.List(default=[], doc="SessionRow of every session (empty: one session)")
    session = param.Integer(default=1, bounds=(0, None),
                            doc="The session whose placement accept / reject decide.")
    note = param.String(default="", doc="Note stored with the decision (optional).")
    accept = param.Event(doc="Accept the placement of `session`.")
    reject = param.Event(doc="Reject the placement of `session`.")
    clear = param.Event(doc="Remove the decision on `session`.")
    message = param.String(default="")
    ok = param.Boolean(default=True)
    version = param.Integer(default=0, doc="Bumped whenever the rows change.")

    def __init__(self, maps: MapState, annotations: AnnotationState, **params):
        super().__init__(**params)
        self.maps = maps
        self.annotations = annotations
        annotations.param.watch(lambda *e: self.refresh(), ["version"])
        maps.param.watch(lambda *e: self.refresh(), ["version"])
        self.param.watch(self._on_accept, ["accept"])
        self.param.watch(self._on_reject, ["reject"])
        self.param.watch(self._on_clear, ["clear"])
        self.refresh()

    @property
    def merged(self) -> bool:
        """The open map has more than one session."""
        return len(self.rows) > 1

    def refresh(self) -> None:
        """Rows of the open map with the decisions the annotation state last read."""
        rows = session_rows(self.maps.kmap, self.annotations.placements)
        placed = [r.session for r in rows if r.decidable]
        session = self.session
        if rows and not 0 <= session < len(rows):
            session = placed[0] if placed else 0
        self.param.update(rows=rows, session=session, version=self.version + 1)

    def row(self, session: int) -> SessionRow | None:
        """The row of ``session``, or None."""
        return next((r for r in self.rows if r.session == int(session)), None)

    def decide(self, session: int, accepted: bool | None, note: str = "") -> bool:
        """Store the verdict on ``session``'s placement (None: remove it); False with a message."""
        if not self.merged:
            self.param.update(message="the open map has one session: nothing was merged", ok=False)
            return False
        row = self.row(session)
        if row is None:
            self.param.update(message=f"the map has no session {session} (sessions 0.."
                                      f"{len(self.rows) - 1})", ok=False)
            return False
        st = self.annotations
        out = (st.clear_placement_decision(session) if accepted is None else
               st.set_placement_decision(session, accepted, note))
        self.param.update(message=st.message, ok=st.ok and out is not None)
        return self.ok

    def _on_accept(self, event):
        self.decide(self.session, True, self.note)

    def _on_reject(self, event):
        self.decide(self.session, False, self.note)

    def _on_clear(self, event):
        self.decide(self.session, None)
