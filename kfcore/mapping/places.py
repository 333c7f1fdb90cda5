"""Rooms and corridors as places: the topological layer of a keyframe map.

A :class:`PlaceGraph` groups the keyframes of a map into places (a room, a
corridor, or ``unknown``) and joins two places when a link of the map joins a
keyframe of one to a keyframe of the other (the keyframes at the ends of such
links are the doorway). Two constructors:

- :func:`places_from_labels`: from region labels of keyframes (the workbench's
  annotations, ``Annotations.labels()``); the labels spread over the places
  found from the structure (the doorways bound a label; an unlabelled found
  place follows its strongest labelled neighbour of its kind), then, for what
  is left, an unlabelled keyframe takes the label a random walk along the
  links (weighted by ``S``) from it reaches first most often (the harmonic
  label propagation of Zhu et al. 2003: the nearest label in the graph,
  counting every path and its strength); ``unknown`` when no labelled
  keyframe is reachable.
- :func:`places_from_structure`: from the keyframe graph alone, weighted by
  the links' similarity ``S``: doorways are where the graph narrows. The graph
  is split in two by the normalised cut of Shi and Malik (the sign sweep of
  the Fiedler vector of the normalised Laplacian, best cut kept), again and
  again, while a cut stays below :attr:`PlaceParams.max_ncut` and leaves both
  sides at least :attr:`PlaceParams.min_place_keyframes` keyframes. A place
  whose keyframe positions spread :attr:`PlaceParams.corridor_aspect` times
  more along one axis than across is a corridor, else a room.

The place of a localized frame with its vote share is in
:mod:`kfcore.mapping.place_votes`; the group ``places/`` of a map store is
written and read by :mod:`kfcore.io.places_store` (as the plain record of
:meth:`PlaceGraph.to_record`).

A graph records the source frame index of every keyframe of its map, so that
it is never applied to another map (:meth:`PlaceGraph.check_map`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from kfcore.keyframe_map import KeyframeMap
from kfcore.parameters import Parameters, choice, number

__all__ = ["PlaceParams", "Place", "PlaceEdge", "PlaceGraph", "PLACE_KINDS", "UNKNOWN_PLACE",
           "places_from_labels", "places_from_structure", "link_weights"]

#: The kinds of a place.
PLACE_KINDS = ("room", "corridor", "unknown")
#: The name (and kind) of the place of keyframes no label reaches.
UNKNOWN_PLACE = "unknown"
#: Words that make a label a corridor (else it is a room).
_CORRIDOR_WORDS = ("corridor", "hall", "hallway", "passage", "aisle", "lobby")


@dataclass(frozen=True)
class PlaceParams(Parameters):
    """How :func:`places_from_structure` finds places in a map's keyframe graph.

    Parameters
    ----------
    max_ncut : float
        A split of a place in two is kept when its normalised cut
        ``cut / vol(A) + cut / vol(B)`` is below this: the weight of the links
        across the doorway is small next to the weight inside each side.
    min_place_keyframes : int
        Fewest keyframes on either side of a split (a place of a disconnected
        map segment may be smaller).
    max_places : int
        At most this many places (splits stop there, weakest cuts first kept).
    corridor_aspect : float
        A place whose keyframe positions spread this many times more along
        their main axis than across it (ratio of standard deviations) is a
        corridor; else a room.
    weight : str
        Weight of a link: ``"similarity"`` (its ``S``) or ``"count"`` (1 per
        link). Several links between two keyframes add up.
    """

    max_ncut: float = number(0.5, low=0.0, high=2.0, low_open=True)
    min_place_keyframes: int = number(4, low=1, integer=True)
    max_places: int = number(64, low=1, integer=True)
    corridor_aspect: float = number(2.5, low=1.0)
    weight: str = choice("similarity", ("similarity", "count"))


@dataclass(frozen=True, eq=False)
class Place:
    """One place: its name, kind and member keyframes (sorted indices into the map)."""

    name: str
    kind: str
    keyframes: np.ndarray

    def __len__(self) -> int:
        return int(self.keyframes.size)


@dataclass(frozen=True, eq=False)
class PlaceEdge:
    """Two places joined by links of the map.

    Attributes
    ----------
    a, b : int
        Place indices, ``a < b``.
    links : numpy.ndarray, (n, 2) int64
        ``(keyframe in a, keyframe in b)`` of every link across.
    weight : float
        Summed link weight (``S``) across.
    """

    a: int
    b: int
    links: np.ndarray
    weight: float

    @property
    def doorway(self) -> np.ndarray:
        """The keyframes at the doorway (both sides), sorted."""
        return np.unique(self.links)


@dataclass(frozen=True, eq=False)
class PlaceGraph:
    """The places of a map and which of them are joined.

    Attributes
    ----------
    places : tuple of Place
        In order of their first keyframe.
    edges : tuple of PlaceEdge
        Sorted by ``(a, b)``.
    place_of_keyframe : numpy.ndarray, (K,) int64
        Index into ``places`` of every keyframe.
    frame_indices : numpy.ndarray, (K,) int64
        Source frame index of every keyframe of the map the graph was made for.
    source : str
        ``"labels"`` or ``"structure"``.
    params : dict
        The :class:`PlaceParams` (structure) or ``{}`` (labels).
    cuts : tuple of float
        Normalised cut of every split kept (structure), in the order made.
    """

    places: tuple
    edges: tuple
    place_of_keyframe: np.ndarray
    frame_indices: np.ndarray
    source: str
    params: dict = field(default_factory=dict)
    cuts: tuple = ()

    def __post_init__(self):
        self.validate()

    # -- checks -----------------------------------------------------------------
    def validate(self) -> "PlaceGraph":
        """Check the graph against itself; ValueError naming the first problem."""
        pok = np.asarray(self.place_of_keyframe)
        fi = np.asarray(self.frame_indices)
        if pok.ndim != 1 or pok.dtype.kind not in "iu" or pok.size == 0:
            raise ValueError(f"place_of_keyframe must be a non-empty (K,) integer array, got "
                             f"shape {pok.shape} {pok.dtype}")
        if fi.shape != pok.shape or fi.dtype.kind not in "iu":
            raise ValueError(f"frame_indices must be ({pok.size},) integers like place_of_keyframe, "
                             f"got shape {fi.shape} {fi.dtype}")
        if (fi < 0).any():
            raise ValueError("frame_indices must be non-negative")
        # they increase within each session of the map; a merged map's sessions each start
        # again from their own video's frames, so the graph (which does not store the
        # sessions) is not checked for order: check_map checks them against the map's
        # keyframes, one by one
        n = len(self.places)
        if n == 0:
            raise ValueError("a place graph needs at least one place")
        if self.source not in ("labels", "structure"):
            raise ValueError(f"source must be 'labels' or 'structure', got {self.source!r}")
        names = set()
        for i, p in enumerate(self.places):
            if not isinstance(p, Place):
                raise ValueError(f"places[{i}] is a {type(p).__name__}, not a Place")
            if not isinstance(p.name, str) or not p.name.strip():
                raise ValueError(f"places[{i}] has no name")
            if p.name in names:
                raise ValueError(f"two places are named {p.name!r}")
            names.add(p.name)
            if p.kind not in PLACE_KINDS:
                raise ValueError(f"place {p.name!r} has kind {p.kind!r}, not one of {PLACE_KINDS}")
            members = np.flatnonzero(pok == i)
            if members.size == 0:
                raise ValueError(f"place {p.name!r} has no keyframes")
            if not np.array_equal(np.asarray(p.keyframes), members):
                raise ValueError(f"place {p.name!r} lists keyframes that place_of_keyframe does "
                                 "not give it")
        if pok.min() < 0 or pok.max() >= n:
            raise ValueError(f"place_of_keyframe must hold place indices 0..{n - 1}")
        for j, e in enumerate(self.edges):
            if not isinstance(e, PlaceEdge) or not 0 <= e.a < e.b < n:
                raise ValueError(f"edges[{j}] must join two places a < b of 0..{n - 1}")
            links = np.asarray(e.links)
            if links.ndim != 2 or links.shape[1] != 2 or links.shape[0] == 0:
                raise ValueError(f"edges[{j}].links must be (n >= 1, 2) keyframe pairs")
            if (links < 0).any() or (links >= pok.size).any() \
                    or (pok[links[:, 0]] != e.a).any() or (pok[links[:, 1]] != e.b).any():
                raise ValueError(f"edges[{j}] has a link whose keyframes are not in places "
                                 f"{self.places[e.a].name!r} and {self.places[e.b].name!r}")
            if not (math.isfinite(e.weight) and e.weight >= 0):
                raise ValueError(f"edges[{j}].weight must be finite and >= 0, got {e.weight!r}")
        return self

    def check_map(self, kmap: KeyframeMap) -> None:
        """ValueError unless the graph was made for ``kmap`` (same keyframes).

        The keyframes are compared by their source frame indices, in order (in a
        merged map they increase within each session, :meth:`KeyframeMap.validate`).
        """
        fi = np.asarray(kmap.frame_indices)
        if fi.shape != self.frame_indices.shape or not np.array_equal(fi, self.frame_indices):
            raise ValueError(f"the place graph was made for a map of {self.frame_indices.size} "
                             f"keyframes that is not this one ({fi.size} keyframes, other source "
                             "frames); find the places again (kf places MAP --write)")

    # -- plain record (the store's places/ group) ------------------------------------
    def to_record(self) -> dict:
        """The graph as plain JSON (what :func:`kfcore.io.places_store.save_places` stores)."""
        return {
            "source": self.source,
            "params": dict(self.params),
            "cuts": [float(c) for c in self.cuts],
            "frame_indices": [int(x) for x in self.frame_indices],
            "place_of_keyframe": [int(x) for x in self.place_of_keyframe],
            "places": [{"name": p.name, "kind": p.kind} for p in self.places],
            "edges": [{"a": int(e.a), "b": int(e.b), "weight": float(e.weight),
                       "links": [[int(s), int(d)] for s, d in e.links]} for e in self.edges],
        }

    @classmethod
    def from_record(cls, record) -> "PlaceGraph":
        """Inverse of :meth:`to_record`; ValueError (one line) naming what is wrong."""
        if not isinstance(record, dict):
            raise ValueError(f"a place graph record must be a mapping, got {type(record).__name__}")
        missing = [k for k in ("source", "frame_indices", "place_of_keyframe", "places", "edges")
                   if k not in record]
        if missing:
            raise ValueError(f"the place graph record has no {', '.join(missing)}")

        def ints(value, what, ndim=1):
            arr = np.asarray(value, dtype=object)
            if arr.ndim != ndim or any(isinstance(v, bool) or not isinstance(v, int)
                                       for v in arr.reshape(-1)):
                raise ValueError(f"{what} must be a list of integers"
                                 + (" pairs" if ndim == 2 else ""))
            return arr.astype(np.int64).reshape(arr.shape if arr.size else (0,) * ndim)

        pok = ints(record["place_of_keyframe"], "place_of_keyframe")
        fi = ints(record["frame_indices"], "frame_indices")
        places_in = record["places"]
        if not isinstance(places_in, list) or not all(isinstance(p, dict) for p in places_in):
            raise ValueError("places must be a list of {name, kind} records")
        places = tuple(Place(name=p.get("name"), kind=p.get("kind"),
                             keyframes=np.flatnonzero(pok == i)) for i, p in enumerate(places_in))
        edges_in = record["edges"]
        if not isinstance(edges_in, list) or not all(isinstance(e, dict) for e in edges_in):
            raise ValueError("edges must be a list of {a, b, weight, links} records")
        edges = []
        for j, e in enumerate(edges_in):
            a, b, wt = e.get("a"), e.get("b"), e.get("weight")
            if any(isinstance(v, bool) or not isinstance(v, int) for v in (a, b)):
                raise ValueError(f"edges[{j}] must name its places a and b by index")
            if isinstance(wt, bool) or not isinstance(wt, (int, float)):
                raise ValueError(f"edges[{j}].weight must be a number, got {wt!r}")
            links = ints(e.get("links"), f"edges[{j}].links", ndim=2)
            edges.append(PlaceEdge(a=a, b=b, links=links, weight=float(wt)))
        cuts = record.get("cuts", [])
        if not isinstance(cuts, list) or any(isinstance(c, bool) or not isinstance(c, (int, float))
                                             for c in cuts):
            raise ValueError("cuts must be a list of numbers")
        params = record.get("params", {})
        if not isinstance(params, dict):
            raise ValueError("params must be a mapping")
        return cls(places=places, edges=tuple(edges), place_of_keyframe=pok, frame_indices=fi,
                   source=record["source"], params=params, cuts=tuple(float(c) for c in cuts))

    # -- use ----------------------------------------------------------------------
    @property
    def names(self) -> list[str]:
        return [p.name for p in self.places]

    @property
    def n_keyframes(self) -> int:
        return int(self.place_of_keyframe.size)

    def __len__(self) -> int:
        return len(self.places)

    def index(self, place) -> int:
        """Index of a place given by name or index; ValueError for an unknown one."""
        if isinstance(place, (int, np.integer)) and not isinstance(place, (bool, np.bool_)):
            if 0 <= int(place) < len(self.places):
                return int(place)
            raise ValueError(f"place {int(place)} is out of range: the graph has "
                             f"{len(self.places)} places")
        for i, p in enumerate(self.places):
            if p.name == place:
                return i
        raise ValueError(f"no place named {place!r}; the places are {', '.join(self.names)}")

    def place_of(self, keyframe: int) -> Place:
        """The place of one keyframe."""
        return self.places[int(self.place_of_keyframe[int(keyframe)])]

    def adjacent(self, place_a, place_b) -> bool:
        """Whether a move from ``place_a`` to ``place_b`` follows the graph (same place counts)."""
        a, b = self.index(place_a), self.index(place_b)
        if a == b:
            return True
        a, b = min(a, b), max(a, b)
        return any(e.a == a and e.b == b for e in self.edges)

    def adjacency(self) -> np.ndarray:
        """``(P, P)`` bool: ``adjacency()[a, b]`` is :meth:`adjacent` (diagonal true)."""
        n = len(self.places)
        adj = np.eye(n, dtype=bool)
        for e in self.edges:
            adj[e.a, e.b] = adj[e.b, e.a] = True
        return adj

    def table(self) -> str:
        """The places and the doorways as text (what ``kf places`` prints)."""
        lines = [f"places   {len(self.places)} (from {self.source}) of {self.n_keyframes} keyframes"]
        width = max(len(n) for n in self.names)
        for p in self.places:
            kf = p.keyframes
            span = f"{_ranges(kf)}"
            lines.append(f"  {p.name:<{width}}  {p.kind:<8} {kf.size:>4} keyframes  {span}")
        lines.append(f"doorways {len(self.edges)}")
        for e in self.edges:
            door = ", ".join(f"{int(s)}:{int(d)}" for s, d in e.links[:6])
            more = f" (+{e.links.shape[0] - 6})" if e.links.shape[0] > 6 else ""
            lines.append(f"  {self.places[e.a].name} <-> {self.places[e.b].name}: "
                         f"{e.links.shape[0]} links, S {e.weight:.0f}; keyframe links {door}{more}")
        return "\n".join(lines)


def _ranges(keyframes: np.ndarray) -> str:
    """``0-4, 9, 12-15`` for sorted keyframe indices."""
    parts, start, prev = [], None, None
    for k in (int(x) for x in keyframes):
        if start is None:
            start = prev = k
        elif k == prev + 1:
            prev = k
        else:
            parts.append(f"{start}-{prev}" if prev > start else f"{start}")
            start = prev = k
    if start is not None:
        parts.append(f"{start}-{prev}" if prev > start else f"{start}")
    text = ", ".join(parts)
    return text if len(text) <= 60 else text[:57] + "..."


# ---------------------------------------------------------------------------
# building blocks
# ---------------------------------------------------------------------------
def link_weights(kmap: KeyframeMap, weight: str = "similarity") -> np.ndarray:
    """``(K, K)`` symmetric link weights of a map (``S`` or link counts, summed per pair)."""
    k = len(kmap)
    w = np.zeros((k, k), np.float64)
    for link in kmap.used_links:
        s = max(float(link.similarity), 0.0) if weight == "similarity" else 1.0
        if link.src != link.dst:
            w[link.src, link.dst] += s
            w[link.dst, link.src] += s
    return w


def _edges(kmap: KeyframeMap, place_of_keyframe: np.ndarray) -> tuple:
    across: dict[tuple[int, int], list] = {}
    for link in kmap.used_links:
        pa, pb = int(place_of_keyframe[link.src]), int(place_of_keyframe[link.dst])
        if pa == pb:
            continue
        ka, kb = (link.src, link.dst) if pa < pb else (link.dst, link.src)
        across.setdefault((min(pa, pb), max(pa, pb)), []).append(
            (ka, kb, max(float(link.similarity), 0.0)))
    edges = []
    for (a, b), rows in sorted(across.items()):
        links = np.array([(r[0], r[1]) for r in rows], np.int64)
        order = np.lexsort((links[:, 1], links[:, 0]))
        edges.append(PlaceEdge(a=a, b=b, links=links[order], weight=float(sum(r[2] for r in rows))))
    return tuple(edges)


def _assemble(kmap: KeyframeMap, groups: np.ndarray, names: list[str], kinds: list[str],
              source: str, params: dict, cuts=()) -> PlaceGraph:
    """The graph of keyframe groups ``groups (K,)`` (ids into ``names``), places ordered by
    their first keyframe, empty groups dropped."""
    used = [g for g in dict.fromkeys(int(x) for x in groups)]  # by first keyframe
    new_id = {g: i for i, g in enumerate(used)}
    pok = np.array([new_id[int(g)] for g in groups], np.int64)
    places = tuple(Place(name=names[g], kind=kinds[g], keyframes=np.flatnonzero(pok == new_id[g]))
                   for g in used)
    return PlaceGraph(places=places, edges=_edges(kmap, pok), place_of_keyframe=pok,
                      frame_indices=np.asarray(kmap.frame_indices, np.int64).copy(),
                      source=source, params=params, cuts=tuple(float(c) for c in cuts))


def _label_kind(name: str) -> str:
    low = name.lower()
    if low == UNKNOWN_PLACE:
        return "unknown"
    return "corridor" if any(w in low for w in _CORRIDOR_WORDS) else "room"


# ---------------------------------------------------------------------------
# from labels
# ---------------------------------------------------------------------------
def _spread_labels(w: np.ndarray, region: np.ndarray, n_names: int) -> np.ndarray:
    """Every unlabelled keyframe (-1) of a component with labels gets the label a random walk
    along the links (steps in proportion to ``w``) reaches first most often: the harmonic
    solution of Zhu, Ghahramani and Lafferty (2003), ``L_uu F_u = W_ul Y_l``."""
    region = region.copy()
    reached = np.zeros(region.size, bool)
    for comp in _components(w):
        if (region[comp] >= 0).any():
            reached[comp] = True
    unl = np.flatnonzero((region < 0) & reached)
    lab = np.flatnonzero(region >= 0)
    if unl.size:
        onehot = np.zeros((lab.size, n_names))
        onehot[np.arange(lab.size), region[lab]] = 1.0
        w_uu = w[np.ix_(unl, unl)]
        lap = np.diag(w[unl].sum(axis=1)) - w_uu
        pull = np.linalg.solve(lap, w[np.ix_(unl, lab)] @ onehot)
        region[unl] = np.argmax(pull, axis=1)
    return region


def _spread_over_found_places(found: PlaceGraph, region: np.ndarray) -> np.ndarray:
    """Labels spread over the places found from the structure.

    A found place whose labels name one region takes it whole. Then, place by
    place, a found place without labels takes the region of the labelled
    place it is joined to by the most link weight among those of its own kind
    (corridor pieces follow the corridor, not the room their doorway opens
    into), or among all its labelled neighbours when none is of its kind.
    Places with several regions, and those no labelled place reaches, are left
    to the random walk of :func:`_spread_labels`.
    """
    region = region.copy()
    n = len(found)
    owner = np.full(n, -1, np.int64)
    for i, place in enumerate(found.places):
        given = region[place.keyframes]
        named = np.unique(given[given >= 0])
        if named.size == 1:
            owner[i] = named[0]
        elif named.size > 1:
            owner[i] = -2                      # mixed: left to the random walk
    weight = np.zeros((n, n))
    for e in found.edges:
        weight[e.a, e.b] = weight[e.b, e.a] = e.weight
    kinds = np.array([p.kind for p in found.places])
    while (owner == -1).any():
        best = None                            # (same kind?, weight, place, region)
        for i in np.flatnonzero(owner == -1):
            for j in np.flatnonzero((owner >= 0) & (weight[i] > 0)):
                cand = (kinds[i] == kinds[j], weight[i, j], int(i), int(owner[j]))
                if best is None or cand[:2] > best[:2]:
                    best = cand
        if best is None:
            break
        owner[best[2]] = best[3]
    for i, place in enumerate(found.places):
        if owner[i] >= 0:
            unl = place.keyframes[region[place.keyframes] < 0]
            region[unl] = owner[i]
    return region


def places_from_labels(kmap: KeyframeMap, labels, params: PlaceParams | None = None, *,
                       spread: str = "structure") -> PlaceGraph:
    """The places of region labels of keyframes.

    Parameters
    ----------
    kmap : KeyframeMap
    labels : mapping
        ``{keyframe index: region name}`` (``Annotations.labels()``), at least one.
    params : PlaceParams, optional
        For ``spread="structure"``.
    spread : str
        How the labels reach the unlabelled keyframes. ``"structure"``
        (default): over the places :func:`places_from_structure` finds (a
        found place whose labels all name one region takes that region: the
        doorways bound a label; a found place without labels takes the region
        of its most strongly linked labelled neighbour of its own kind, room
        or corridor, else of any kind), then as ``"graph"`` for the rest.
        ``"graph"``: an unlabelled keyframe takes the region a random walk
        along the links (steps weighted by ``S``) from it reaches first most often (the harmonic label propagation of Zhu,
        Ghahramani and Lafferty 2003).

    Returns
    -------
    PlaceGraph
        One place per region name; the kind is ``corridor`` when the name holds
        a corridor word (corridor, hall, passage, ...), else ``room``.
        Keyframes no label reaches (another map segment) go to ``unknown``.
        A label is never overruled.

    Raises
    ------
    ValueError
        No labels, a label on a keyframe the map does not have, an empty name.
    """
    k = len(kmap)
    if not hasattr(labels, "items"):
        raise ValueError(f"labels must be a mapping {{keyframe: region}}, got "
                         f"{type(labels).__name__}")
    if not labels:
        raise ValueError("no region labels: label keyframes in the workbench first, or find "
                         "places from the map's structure (--from structure)")
    region = np.full(k, -1, np.int64)
    names: list[str] = []
    for key, name in sorted(labels.items(), key=lambda kv: str(kv[0])):
        if isinstance(key, (bool, np.bool_)) or not isinstance(key, (int, np.integer)):
            raise ValueError(f"a label is on keyframe {key!r}, not a keyframe index")
        if not 0 <= int(key) < k:
            raise ValueError(f"a label names keyframe {int(key)}, but the map has {k} keyframes "
                             f"(0..{k - 1})")
        if not isinstance(name, str) or not name.strip():
            raise ValueError(f"the label of keyframe {int(key)} is not a region name: {name!r}")
        name = name.strip()
        if name not in names:
            names.append(name)
        region[int(key)] = names.index(name)
    if spread not in ("structure", "graph"):
        raise ValueError(f"spread must be 'structure' or 'graph', got {spread!r}")
    if spread == "structure" and k >= 2 and (region < 0).any():
        region = _spread_over_found_places(places_from_structure(kmap, params), region)
    region = _spread_labels(link_weights(kmap, "similarity") + 1e-9 * link_weights(kmap, "count"),
                            region, len(names))
    if (region < 0).any():
        if UNKNOWN_PLACE not in names:
            names.append(UNKNOWN_PLACE)
        region[region < 0] = names.index(UNKNOWN_PLACE)
    kinds = [_label_kind(n) for n in names]
    return _assemble(kmap, region, names, kinds, "labels", {})


# ---------------------------------------------------------------------------
# from structure
# ---------------------------------------------------------------------------
def _components(w: np.ndarray) -> list[np.ndarray]:
    """Connected components of a weight matrix (sorted member arrays, by first member)."""
    n = w.shape[0]
    comp = np.full(n, -1, np.int64)
    c = 0
    for s in range(n):
        if comp[s] >= 0:
            continue
        stack = [s]
        comp[s] = c
        while stack:
            v = stack.pop()
            for u in np.flatnonzero((w[v] > 0) & (comp < 0)):
                comp[u] = c
                stack.append(int(u))
        c += 1
    return [np.flatnonzero(comp == i) for i in range(c)]


def _best_cut(w: np.ndarray, min_side: int) -> tuple[float, np.ndarray | None]:
    """``(normalised cut, mask of one side)`` of the best Fiedler sweep split of a connected graph."""
    n = w.shape[0]
    if n < 2 * min_side or n < 2:
        return math.inf, None
    deg = w.sum(axis=1)
    inv = 1.0 / np.sqrt(np.maximum(deg, 1e-300))
    lap = np.eye(n) - inv[:, None] * w * inv[None, :]
    _vals, vecs = np.linalg.eigh(lap)
    y = vecs[:, 1] * inv
    order = np.argsort(y, kind="stable")
    ws = w[np.ix_(order, order)]
    ds = deg[order]
    vol = ds.sum()
    # cut(prefix of i + 1) = cut(prefix of i) + deg(i) - 2 * weight(i, prefix of i)
    inner = np.tril(ws, -1).sum(axis=1)
    cut = np.cumsum(ds - 2.0 * inner)[:-1]
    vol_a = np.cumsum(ds)[:-1]
    vol_b = vol - vol_a
    with np.errstate(divide="ignore", invalid="ignore"):
        ncut = cut / vol_a + cut / vol_b
    sizes = np.arange(1, n)
    ok = (sizes >= min_side) & (n - sizes >= min_side) & np.isfinite(ncut)
    if not ok.any():
        return math.inf, None
    i = int(np.flatnonzero(ok)[np.argmin(ncut[ok])])
    side = np.zeros(n, bool)
    side[order[: i + 1]] = True
    return float(max(ncut[i], 0.0)), side


def _kind_of_positions(xy: np.ndarray, aspect: float) -> str:
    if xy.shape[0] < 3:
        return "room"
    sd = np.sqrt(np.maximum(np.linalg.eigvalsh(np.cov(xy.T)), 0.0))
    return "corridor" if sd[1] >= aspect * max(sd[0], 1e-6) else "room"


def places_from_structure(kmap: KeyframeMap, params: PlaceParams | None = None) -> PlaceGraph:
    """The places found in a map's keyframe graph (doorways: where the graph narrows).

    Parameters
    ----------
    kmap : KeyframeMap
        With its links (consecutive keyframes and loop closures).
    params : PlaceParams, optional

    Returns
    -------
    PlaceGraph
        Places named ``place1``, ``place2``, ... in order of their first
        keyframe; ``cuts`` holds the normalised cut of every split kept.

    Raises
    ------
    ValueError
        A map of one keyframe (no graph to split).
    """
    params = PlaceParams() if params is None else params
    if not isinstance(params, PlaceParams):
        raise ValueError(f"params must be a PlaceParams, got {type(params).__name__}")
    k = len(kmap)
    if k < 2:
        raise ValueError(f"the map has {k} keyframe: there is no keyframe graph to find places "
                         "in; label its keyframe instead (kf places MAP --from labels)")
    w = link_weights(kmap, params.weight) + 1e-9 * link_weights(kmap, "count")  # S = 0 links join
    parts = _components(w)                     # map segments (and broken links) first
    cuts: list[float] = []
    todo = []
    for part in parts:
        score, side = _best_cut(w[np.ix_(part, part)], params.min_place_keyframes)
        todo.append((score, part, side))
    done = []
    while todo:
        todo.sort(key=lambda t: t[0])
        score, part, side = todo.pop(0)
        if side is None or score >= params.max_ncut or len(done) + len(todo) + 2 > params.max_places:
            done.append(part)
            continue
        cuts.append(score)
        for piece in (part[side], part[~side]):
            sub = w[np.ix_(piece, piece)]
            for comp in _components(sub):      # a cut side may fall apart
                member = piece[comp]
                s, sd = _best_cut(w[np.ix_(member, member)], params.min_place_keyframes)
                todo.append((s, member, sd))
    groups = np.zeros(k, np.int64)
    done.sort(key=lambda m: int(m[0]))
    for g, members in enumerate(done):
        groups[members] = g
    names = [f"place{g + 1}" for g in range(len(done))]
    xy = np.asarray(kmap.poses, np.float64)[:, :2]
    kinds = [_kind_of_positions(xy[m], params.corridor_aspect) for m in done]
    return _assemble(kmap, groups, names, kinds, "structure", params.to_dict(), cuts)
