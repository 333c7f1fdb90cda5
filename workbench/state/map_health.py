"""How far to trust a map: its links sorted by kind and verdict, pose uncertainty, and the health summary.

No Panel here. Reads what the engine records (issue #9): ``MapLink.kind``
(``"chain"`` / ``"closure"`` / ``"anchor"``), ``MapLink.verified`` and
``MapLink.note`` (why not verified; an unverified link stays in ``kmap.links``
but gives no pose), ``KeyframeMap.covariances`` ((K, 3, 3): x, y, heading) and
the map's health (:func:`kfcore.mapping.map_health`, what ``kf info`` and
``kf build`` print; stored in ``kmap.provenance["health"]``). Objects without
those fields read as "every link verified, chain between consecutive
keyframes, closure otherwise, no covariances", so old and new maps both show.

:func:`map_trust` gathers what the map view draws; :func:`health_lines` gives the
health summary: the engine's own lines (the same text as ``kf info``), the
warning first; when the engine cannot make them, one line per item of the
stored ``provenance["health"]`` dict.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from kfcore.mapping import map_health

__all__ = ["CHAIN", "CLOSURE", "ANCHOR", "TrustedLink", "MapTrust", "map_trust", "health_lines",
           "HealthLine", "dict_health_lines", "ellipse_scale", "window_check"]

CHAIN = "chain"
CLOSURE = "closure"
#: a link joining a later segment's first keyframe to an earlier segment
ANCHOR = "anchor"


@dataclass(frozen=True)
class TrustedLink:
    """One link of the map with its verdict.

    Attributes
    ----------
    src, dst : int
        Keyframes.
    kind : str
        ``"chain"`` (consecutive keyframes), ``"closure"`` or ``"anchor"``.
    verified : bool
        Used for the poses.
    note : str or None
        Why it was not verified.
    """

    src: int
    dst: int
    kind: str
    verified: bool
    note: str | None


@dataclass
class MapTrust:
    """What the map view draws of a map's trust.

    Attributes
    ----------
    links : list of TrustedLink
    covariances : numpy.ndarray, (K, 3, 3) or None
    unanchored : set of int
        Segments not anchored to the first one (their poses float on their own).
    health : dict or None
        ``kmap.provenance["health"]`` when the map has one.
    """

    links: list = field(default_factory=list)
    covariances: np.ndarray | None = None
    unanchored: set = field(default_factory=set)
    health: dict | None = None

    def select(self, kind: str, verified: bool) -> list:
        """The links of one kind and verdict."""
        return [ln for ln in self.links if ln.kind == kind and ln.verified == verified]


def _num(value):
    """``value`` as a finite float, or None (the health dict comes from a shared file)."""
    if isinstance(value, bool):
        return None
    try:
        out = float(value)
    except (TypeError, ValueError):
        return None
    return out if math.isfinite(out) else None


def _int(value):
    v = _num(value)
    return int(v) if v is not None and v == int(v) else None


def _kind(link, segments) -> str:
    kind = getattr(link, "kind", None)
    if kind in (CHAIN, CLOSURE, ANCHOR):
        return kind
    same = (segments is None or not (0 <= link.src < len(segments) and 0 <= link.dst < len(segments))
            or segments[link.src] == segments[link.dst])
    return CHAIN if abs(int(link.dst) - int(link.src)) == 1 and same else CLOSURE


def _covariances(kmap):
    cov = getattr(kmap, "covariances", None)
    if cov is None:
        return None
    try:
        cov = np.asarray(cov, dtype=float)
    except (TypeError, ValueError):
        return None
    if cov.shape != (len(kmap), 3, 3):
        return None
    return cov


def _engine_health(kmap):
    """:func:`kfcore.mapping.map_health` of ``kmap``, or None when it cannot read the object."""
    try:
        return map_health(kmap)
    except Exception:       # a hand-made or foreign object: fall back to the stored summary
        return None


def _health(kmap) -> dict | None:
    engine = _engine_health(kmap)
    if engine is not None:
        return engine.as_dict()
    health = (getattr(kmap, "provenance", None) or {}).get("health")
    return health if isinstance(health, dict) else None


def map_trust(kmap) -> MapTrust:
    """The links with their verdicts, the covariances, the unanchored segments of ``kmap``."""
    segments = np.asarray(kmap.segments) if getattr(kmap, "segments", None) is not None else None
    links = [TrustedLink(src=int(ln.src), dst=int(ln.dst), kind=_kind(ln, segments),
                         verified=bool(getattr(ln, "verified", True)),
                         note=getattr(ln, "note", None))
             for ln in kmap.links]
    health = _health(kmap)
    unanchored = set()
    segs = (health or {}).get("segments")
    for seg in segs if isinstance(segs, list) else []:
        number = _int(seg.get("segment")) if isinstance(seg, dict) else None
        if number and not seg.get("anchored", True):
            unanchored.add(number)
    return MapTrust(links=links, covariances=_covariances(kmap), unanchored=unanchored,
                    health=health)


def ellipse_scale(covariances, *, visible_m: float = 0.25, sigmas: float = 2.0) -> float:
    """The factor the uncertainty ellipses are drawn at: 1 when the largest ``sigmas``-sigma
    semi-axis reaches ``visible_m``, else the smallest of 2, 5, 10, 20, 50, ... that makes it."""
    if covariances is None:
        return 1.0
    xy = np.asarray(covariances, float)[:, :2, :2]
    ok = np.isfinite(xy).all(axis=(1, 2))
    if not ok.any():
        return 1.0
    largest = sigmas * math.sqrt(max(float(np.linalg.eigvalsh(xy[ok]).max()), 0.0))
    if largest >= visible_m or largest <= 0:
        return 1.0
    for decade in (1, 10, 100, 1000, 10_000):
        for step in (2, 5, 10):
            if largest * step * decade >= visible_m:
                return float(step * decade)
    return 100_000.0


@dataclass(frozen=True)
class HealthLine:
    """One line of the health summary: ``level`` is ``"warning"``, ``"bad"``, ``"good"``
    or ``"info"``."""

    level: str
    text: str


def _reasons(reasons) -> str:
    if not isinstance(reasons, dict) or not reasons:
        return ""
    items = sorted(reasons.items(), key=lambda kv: -(_num(kv[1]) or 0.0))
    return " (" + ", ".join(f"{k}: {v}" for k, v in items) + ")"


def _counts_from_links(trust: MapTrust) -> list:
    out = []
    for kind, name, verb in ((CHAIN, "links", "verified"), (CLOSURE, "loop closures",
                                                             "accepted")):
        ok, bad = len(trust.select(kind, True)), len(trust.select(kind, False))
        out.append(HealthLine("bad" if bad else "info",
                              f"{name}: {ok} {verb}, {bad} rejected"))
    return out


def _level(text: str) -> str:
    low = text.lower()
    if low.startswith("warning"):
        return "warning"
    if "not anchored" in low or low.lstrip().startswith(("rejected link", "rejected closure")):
        return "bad"
    return "info"


def health_lines(kmap) -> list:
    """The map's health summary as :class:`HealthLine` s, the warning first.

    The lines are :meth:`kfcore.mapping.MapHealth.lines` (the text ``kf info``
    prints). When the engine cannot read ``kmap``, one line per item of its
    ``provenance["health"]``; without that either, the lines say so and count
    the links by their verdicts.
    """
    engine = _engine_health(kmap)
    if engine is not None:
        lines = [HealthLine(_level(t), t) for t in engine.lines()]
        return ([ln for ln in lines if ln.level == "warning"]
                + [ln for ln in lines if ln.level != "warning"])
    return dict_health_lines(kmap)


def dict_health_lines(kmap) -> list:
    """The health summary from the stored ``provenance["health"]`` dict, one line per item
    (the warning first), or the link counts when the map has none."""
    trust = map_trust(kmap)
    h = (getattr(kmap, "provenance", None) or {}).get("health")
    h = h if isinstance(h, dict) else None
    if h is None:
        return [HealthLine("info", "no health summary recorded in this map (built before map "
                                   "trust was recorded)")] + _counts_from_links(trust)
    lines = []
    if h.get("warning"):
        lines.append(HealthLine("warning", f"warning: {h['warning']}"))
    one = h.get("one_piece")
    if one is not None:
        lines.append(HealthLine("good" if one else "bad",
                                "the map is one piece: every segment is anchored" if one else
                                "the map is NOT one piece: some segments are not anchored"))
    segs = h.get("segments")
    for seg in segs if isinstance(segs, list) else []:
        if not isinstance(seg, dict):
            continue
        number = _int(seg.get("segment"))
        text = f"segment {seg.get('segment')}: {seg.get('keyframes')} keyframes, "
        if number == 0:
            text += "the reference"
        elif seg.get("anchored"):
            sim = _num(seg.get("similarity"))
            text += (f"anchored to segment {seg.get('anchored_to')}"
                     + ("" if sim is None else f" (S = {sim:.1f})"))
        else:
            text += "NOT anchored (its poses are in its own frame, not the map's)"
        lines.append(HealthLine("bad" if number != 0 and not seg.get("anchored")
                                else "info", text))
    for key, name in (("links", "links"), ("closures", "loop closures")):
        d = h.get(key)
        if not isinstance(d, dict):
            continue
        ok = d.get("verified", d.get("accepted", 0))
        bad = d.get("rejected", 0)
        verb = "verified" if key == "links" else "accepted"
        lines.append(HealthLine("bad" if bad else "info",
                                f"{name}: {ok} {verb}, {bad} rejected{_reasons(d.get('reasons'))}"))
    sigma = _num(h.get("max_sigma_m"))
    lines.append(HealthLine("info", "largest position uncertainty: "
                            + ("unknown" if sigma is None else f"sigma {sigma:.3f} m")))
    height = _num(h.get("assumed_ceiling_height_m"))
    if height is not None:
        lines.append(HealthLine("info", f"assumed ceiling height: {height:.2f} m"))
    known = {"warning", "one_piece", "segments", "links", "closures", "max_sigma_m",
             "assumed_ceiling_height_m"}
    for key in sorted(k for k in h if k not in known):
        lines.append(HealthLine("info", f"{key}: {h[key]}"))
    return lines


def window_check(step) -> str | None:
    """The verification decision of a keyframe-extraction window (``WindowStep`` or
    ``SimilarityWindow``): ``"verified"``, why its chosen frame was rejected, or None when
    the map predates the check."""
    for obj in (step, getattr(step, "window", None)):
        check = getattr(obj, "check", None) if obj is not None else None
        if check is not None:
            return str(check)
    return None
