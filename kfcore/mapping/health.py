"""The health of a keyframe map: is it one verified piece, and how sure are its poses?

:func:`map_health` reads a :class:`kfcore.keyframe_map.KeyframeMap` (its
segments, its links with their ``verified`` flags and notes, its windows'
checks, its covariances) and says, in a :class:`MapHealth`:

- its segments, each anchored to the first one or not (an unanchored
  segment's poses are in a frame of their own);
- the links: verified chain links and anchors, rejected ones and why;
- the loop closures accepted and rejected, and why;
- the largest keyframe uncertainty (the 1-sigma radius of the position
  covariance's major axis);
- the ceiling height the metric scale assumed (the camera file's single one);
- ``one_piece``: every keyframe is in one verified frame; otherwise a
  warning line says so.

``kf build`` prints it at the end, ``kf info`` and the workbench show it;
:func:`kfcore.mapping.build.map_from_extraction` stores it in the map's
``provenance["health"]``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
import numpy as np

from kfcore.keyframe_map import KeyframeMap, link_components

__all__ = ["MapHealth", "map_health", "position_sigma"]


def position_sigma(covariances) -> np.ndarray:
    """1-sigma radius (m) of the major axis of each keyframe's position covariance (NaN: unknown)."""
    cov = np.asarray(covariances, np.float64)
    out = np.full(len(cov), np.nan)
    ok = np.isfinite(cov[:, :2, :2]).all(axis=(1, 2))
    if ok.any():
        w = np.linalg.eigvalsh(cov[ok, :2, :2])
        out[ok] = np.sqrt(np.clip(w[:, -1], 0.0, None))
    return out


@dataclass
class MapHealth:
    """The summary of :func:`map_health` (see the module docstring).

    Attributes
    ----------
    one_piece : bool
    warning : str or None
    segments : list of dict
        ``segment``, ``keyframes``, ``anchored``, ``anchored_to``, ``similarity``, ``note``.
    links : dict
        ``verified``, ``rejected`` and ``reasons`` (reason -> count) of the
        chain links and anchors, and ``windows_with_rejected_fits``.
    closures : dict
        ``accepted``, ``rejected``, ``reasons``.
    max_sigma_m : float or None
        Largest keyframe position uncertainty (1 sigma, metres).
    worst_keyframe : int or None
        The keyframe that has it.
    assumed_ceiling_height_m : float
    place_scales : dict or None
        Place -> ``{"scale", "links"}`` measured by wheel odometry (None without).
    loop_error_share : dict or None
        How far the chain alone had drifted where the closures close loops,
        as a share of the distance travelled (median, max, count).
    """

    one_piece: bool
    warning: str | None
    segments: list = field(default_factory=list)
    links: dict = field(default_factory=dict)
    closures: dict = field(default_factory=dict)
    max_sigma_m: float | None = None
    worst_keyframe: int | None = None
    assumed_ceiling_height_m: float = float("nan")
    place_scales: dict | None = None
    loop_error_share: dict | None = None

    def as_dict(self) -> dict:
        """Plain JSON (stored in ``provenance["health"]``)."""
        return {"one_piece": self.one_piece, "warning": self.warning,
                "segments": self.segments, "links": self.links, "closures": self.closures,
                "max_sigma_m": self.max_sigma_m, "worst_keyframe": self.worst_keyframe,
                "assumed_ceiling_height_m": self.assumed_ceiling_height_m,
                "place_scales": self.place_scales, "loop_error_share": self.loop_error_share}

    def lines(self) -> list[str]:
        """The report as text lines (``kf build``, ``kf info``)."""
        n_anch = sum(1 for s in self.segments if s["anchored"])
        out = [f"segments: {len(self.segments)} ({n_anch} anchored to the first, "
               f"{len(self.segments) - n_anch} in a frame of their own)"]
        for s in self.segments:
            if s["segment"] == 0:
                continue
            if not s["anchored"]:
                state = f"NOT anchored: {s['note']}"
            elif s["anchored_to"] is None:
                state = "joined to the first by the map's verified links"
            else:
                state = f"anchored to keyframe {s['anchored_to']} (S = {s['similarity']:.1f})"
                if (s.get("note") or "").startswith("joined by"):
                    state += f", {s['note']}"
            out.append(f"  segment {s['segment']} ({s['keyframes']} keyframes): {state}")
        lk = self.links
        out.append(f"links: {lk['verified']} verified, {lk['rejected']} rejected; "
                   f"{lk['windows_with_rejected_fits']} window(s) left out discontinuous fits "
                   "(a repeated pattern or a symmetric ceiling)")
        for reason, n in sorted(lk["reasons"].items()):
            out.append(f"  rejected link: {n} x {reason}")
        cl = self.closures
        out.append(f"loop closures: {cl['accepted']} accepted, {cl['rejected']} rejected")
        for reason, n in sorted(cl["reasons"].items()):
            out.append(f"  rejected closure: {n} x {reason}")
        if self.loop_error_share:
            le = self.loop_error_share
            out.append(f"loop-closure error of the chain alone: median {100 * le['median']:.2f} % "
                       f"(max {100 * le['max']:.2f} %) of the distance travelled, over "
                       f"{le['closures']} closure(s) spanning >= 5 m (seed 003: 0.91 %)")
        if self.max_sigma_m is not None:
            out.append(f"largest keyframe uncertainty: {self.max_sigma_m:.3f} m (1 sigma, "
                       f"keyframe {self.worst_keyframe})")
        if self.place_scales:
            scales = [v["scale"] for v in self.place_scales.values()]
            heights = [s * self.assumed_ceiling_height_m for s in scales]
            out.append(f"metric scale measured by wheel odometry in {len(scales)} place(s): "
                       f"x{min(scales):.3f}..x{max(scales):.3f} (ceilings "
                       f"{min(heights):.2f}..{max(heights):.2f} m above the camera)")
        else:
            out.append(f"metric scale assumes one ceiling height: "
                       f"{self.assumed_ceiling_height_m:g} m above the camera (no odometry)")
        if self.warning:
            out.append(f"WARNING: {self.warning}")
        return out


def _short(note: str | None) -> str:
    """A note without its numbers, to count notes of the same kind together."""
    if not note:
        return "no reason recorded"
    head = note.split(":")[0] if note.startswith(("not ", "ambiguous", "cannot")) else note
    return head.split(" (")[0]


def _joined_to_first(k: int, links) -> np.ndarray:
    """``(K,)`` bool: the keyframes that verified links join to keyframe 0 (its pose frame).

    In a map of one video that is what the anchors say (closures are only
    searched within a frame); in a merged map the links that placed a session
    (closures between sessions, :mod:`kfcore.mapping.merge`) join its segments too.
    """
    if k == 0:
        return np.zeros(0, bool)
    component = link_components(k, [link for link in links if link.verified])
    return component == component[0]


def _joining_link(links, seg: np.ndarray, s: int) -> dict:
    """The strongest verified link between segment ``s`` and the rest, where no anchor record
    says what joined it (a merged map's sessions are joined by cross-session closures)."""
    across = [l for l in links if l.verified and (seg[l.src] == s) != (seg[l.dst] == s)]
    if not across:
        return {}
    best = max(across, key=lambda l: l.similarity)
    other = best.dst if seg[best.src] == s else best.src
    return {"anchored_to": int(other), "similarity": float(best.similarity),
            "note": f"joined by {len(across)} verified {best.kind} link(s)"}


def map_health(kmap: KeyframeMap) -> MapHealth:
    """The health of a map (module docstring)."""
    seg = np.asarray(kmap.segments)
    records = {r["segment"]: r for r in (kmap.provenance or {}).get("segment_anchors", [])}
    anchored_links = {l.dst for l in kmap.links if l.kind == "anchor" and l.verified}
    joined = _joined_to_first(len(kmap), kmap.links)   # a merged map's sessions: merge links
    segments = []
    for s in np.unique(seg):
        first = int(np.flatnonzero(seg == s)[0])
        rec = records.get(int(s), {})
        anchored = bool(s == 0 or first in anchored_links or joined[first])
        entry = {"segment": int(s), "keyframes": int((seg == s).sum()), "anchored": anchored,
                 "anchored_to": rec.get("anchored_to") if anchored else None,
                 "similarity": float(rec.get("similarity", 0.0)),
                 "note": rec.get("note") if s else "the map's frame"}
        if s and anchored and entry["anchored_to"] is None:
            entry.update(_joining_link(kmap.links, seg, int(s)))
        segments.append(entry)
    chain = [l for l in kmap.links if l.kind in ("chain", "anchor")]
    closures = [l for l in kmap.links if l.kind == "closure"]
    rejected_chain = [l for l in chain if not l.verified]
    windows_left_out = sum(1 for w in kmap.windows
                           if w.continuous is not None and w.chosen_frame is not None
                           and w.check and "left out" in w.check)
    links = {"verified": len(chain) - len(rejected_chain), "rejected": len(rejected_chain),
             "reasons": dict(Counter(_short(l.note) for l in rejected_chain)),
             "windows_with_rejected_fits": windows_left_out}
    rejected_cl = [l for l in closures if not l.verified]
    closure_reasons = dict(Counter(_short(l.note) for l in rejected_cl))
    extra = ((kmap.provenance or {}).get("pose_graph") or {}).get("rejected_reasons") or {}
    for reason, n in extra.items():                     # candidates without a fit are not links
        if reason == "no rigid fit":
            closure_reasons[reason] = closure_reasons.get(reason, 0) + int(n)
    closures_d = {"accepted": len(closures) - len(rejected_cl),
                  "rejected": sum(closure_reasons.values()), "reasons": closure_reasons}
    max_sigma, worst = None, None
    if kmap.covariances is not None:
        sig = position_sigma(kmap.covariances)
        if np.isfinite(sig).any():
            worst = int(np.nanargmax(sig))
            max_sigma = float(sig[worst])
    unanchored = [s for s in segments if not s["anchored"]]
    warning = None
    if unanchored:
        n_kf = sum(s["keyframes"] for s in unanchored)
        warning = (f"the map is not one verified piece: {len(unanchored)} of {len(segments)} "
                   f"segment(s) ({n_kf} of {len(kmap)} keyframes) are not anchored to the "
                   "first; their poses are in frames of their own")
    return MapHealth(one_piece=not unanchored, warning=warning, segments=segments, links=links,
                     closures=closures_d, max_sigma_m=max_sigma, worst_keyframe=worst,
                     assumed_ceiling_height_m=float(kmap.camera.ceiling_height),
                     place_scales=((kmap.provenance or {}).get("odometry") or {}).get(
                         "place_scale"),
                     loop_error_share=((kmap.provenance or {}).get("pose_graph") or {}).get(
                         "loop_error_share"))
