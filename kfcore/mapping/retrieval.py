"""Descriptor votes for the localizer's shortlist: a Hamming nearest-neighbour index.

The shortlist of :class:`kfcore.mapping.localize.Localizer` ranks the
keyframes by *votes*: each binary descriptor of the frame (ORB: 32 bytes =
256 bits) looks up its ``neighbours`` nearest descriptors among the stacked
descriptors of the keyframes, and votes once for every keyframe that owns one
of them within ``max_distance`` bits ("one vote per (descriptor, keyframe)").
Nearest means smallest Hamming distance, ties broken by the lower row of the
stacked descriptors (what ``cv2.batchDistance`` and faiss both do).

:class:`VoteIndex` answers that question with one of :data:`RETRIEVAL_METHODS`:

``"brute"``
    ``cv2.batchDistance`` against every stacked descriptor: the reference
    (and the fallback where faiss is missing); linear in the map.
``"flat"``
    ``faiss.IndexBinaryFlat``: the same exhaustive search (same neighbours,
    same ties, so exactly the same votes) with faiss's popcount kernels,
    about three times faster; still linear in the map.
``"ivf"``
    ``faiss.IndexBinaryIVF``: the descriptors are clustered into
    ``ivf_lists(N)`` (about ``sqrt(N)``) lists around binary k-means centroids;
    a query scans the ``IVF_PROBES`` lists of the nearest centroids only, so
    the cost grows as ``sqrt(N)``. Approximate: a true neighbour in an
    unvisited list is missed (bench/bench_retrieval.py measures what that
    does to the shortlist). Maps with fewer than ``IVF_MIN_DESCRIPTORS``
    descriptors use the flat index (exact) instead. faiss trains the
    centroids by k-means on the bits as floats (BLAS), so the lists, and
    rarely a shortlist, may differ between machines; the exhaustive methods
    count bits only and give the same votes everywhere.
``"hnsw"``
    ``faiss.IndexBinaryHNSW`` (a navigable small-world graph, ``HNSW_M`` links
    per node, ``efSearch = max(HNSW_EF_SEARCH, neighbours)``): logarithmic
    search, approximate, slow to build.

``LocalizerParams.retrieval`` defaults to ``"flat"``: the votes (hence every
localization) of the former brute-force search, on every machine, 4-5 times
faster. On the demo maps "ivf" and "hnsw" keep the full comparison's choice in
the shortlist exactly as often (bench/README.md, "bench_retrieval.py").

faiss runs on one thread here (``faiss.omp_set_num_threads(1)`` before each
build and search): the localizer parallelises over frames with forked
processes, and OpenMP thread pools do not survive a fork.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

try:
    import faiss
except ImportError:        # faiss-cpu is a dependency; "brute" still works without it
    faiss = None

__all__ = ["RETRIEVAL_METHODS", "IVF_PROBES", "IVF_MIN_DESCRIPTORS", "HNSW_M", "HNSW_EF_SEARCH",
           "ivf_lists", "brute_force_neighbours", "votes_from_neighbours", "VoteIndex"]

#: The retrieval methods of :class:`VoteIndex` (``LocalizerParams.retrieval``).
RETRIEVAL_METHODS = ("brute", "flat", "ivf", "hnsw")
#: Inverted lists an IVF query visits.
IVF_PROBES = 8
#: Below this many stacked descriptors the "ivf" method uses the exact flat index.
IVF_MIN_DESCRIPTORS = 4096
#: Links per node of the HNSW graph.
HNSW_M = 16
#: Smallest ``efSearch`` (candidate list) of an HNSW query.
HNSW_EF_SEARCH = 32


def ivf_lists(n_descriptors: int) -> int:
    """Inverted lists of the IVF index over ``n_descriptors``: ``round(sqrt(N))``, >= 1."""
    return max(1, int(round(math.sqrt(n_descriptors))))


def _check_descriptors(array, what: str, width: int | None = None) -> np.ndarray:
    arr = np.asarray(array)
    if arr.dtype != np.uint8:
        raise ValueError(f"{what} must be binary descriptors as uint8 bytes, got dtype {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] == 0:
        raise ValueError(f"{what} must be a 2-D array (descriptors x bytes), got shape {arr.shape}")
    if width is not None and arr.shape[1] != width:
        raise ValueError(f"{what} have {arr.shape[1]} bytes per descriptor, the index "
                         f"{width}")
    return np.ascontiguousarray(arr)


def brute_force_neighbours(query, database, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` nearest rows of ``database`` for every row of ``query`` (Hamming).

    ``cv2.batchDistance``: ties go to the lower row. Returns ``(distances,
    rows)``, both ``(len(query), min(k, len(database)))`` int32.
    """
    query = _check_descriptors(query, "the query descriptors")
    database = _check_descriptors(database, "the map descriptors", None)
    if query.shape[1] != database.shape[1]:
        raise ValueError(f"the query descriptors have {query.shape[1]} bytes, the map "
                         f"descriptors {database.shape[1]}")
    kn = min(int(k), len(database))
    if len(query) == 0 or kn == 0:
        return np.zeros((len(query), kn), np.int32), np.full((len(query), kn), -1, np.int32)
    dist, rows = cv2.batchDistance(query, database, cv2.CV_32S, normType=cv2.NORM_HAMMING, K=kn)
    return dist, rows


def votes_from_neighbours(distances, rows, owners, n_keyframes: int,
                          max_distance: int) -> np.ndarray:
    """Votes per keyframe: one per (query descriptor, keyframe) among its neighbours.

    A neighbour counts when it exists (``rows >= 0``) and lies within
    ``max_distance`` bits; ``owners[row]`` is its keyframe.
    """
    rows = np.asarray(rows)
    ok = (rows >= 0) & (np.asarray(distances) <= max_distance)
    owner = np.where(ok, owners[np.maximum(rows, 0)], -1)
    owner.sort(axis=1)
    # one vote per (descriptor, keyframe): the first of each run of equal owners
    first = np.ones(owner.shape, dtype=bool)
    first[:, 1:] = owner[:, 1:] != owner[:, :-1]
    first &= owner >= 0
    return np.bincount(owner[first], minlength=n_keyframes)[:n_keyframes].astype(np.int64)


class VoteIndex:
    """Descriptor votes per keyframe from a Hamming nearest-neighbour index.

    Parameters
    ----------
    descriptors : (N, B) uint8
        The stacked keyframe descriptors (B bytes each; ORB: 32), N >= 1.
    owners : (N,) int
        The keyframe of each descriptor, in ``[0, n_keyframes)``.
    n_keyframes : int
        Length of the votes.
    method : str
        One of :data:`RETRIEVAL_METHODS` (see the module docstring).

    Attributes
    ----------
    method : str
        The method asked for.
    index_kind : str
        What searches: ``"brute"``, ``"flat"``, ``"ivf"`` or ``"hnsw"``
        (``"flat"`` for an "ivf" index over too few descriptors).
    n_lists : int or None
        Inverted lists of an IVF index.
    """

    def __init__(self, descriptors, owners, n_keyframes: int, *, method: str = "flat"):
        if method not in RETRIEVAL_METHODS:
            raise ValueError(f"retrieval must be one of {', '.join(RETRIEVAL_METHODS)}, "
                             f"got {method!r}")
        desc = _check_descriptors(descriptors, "the map descriptors")
        if len(desc) == 0:
            raise ValueError("the map has no descriptors to index (every keyframe is "
                             "featureless); use shortlist=None")
        owners = np.asarray(owners)
        if owners.shape != (len(desc),) or not np.issubdtype(owners.dtype, np.integer):
            raise ValueError(f"owners must be one keyframe index per descriptor ({len(desc)}), "
                             f"got shape {owners.shape} dtype {owners.dtype}")
        n_keyframes = int(n_keyframes)
        if owners.min() < 0 or owners.max() >= n_keyframes:
            raise ValueError(f"owners must lie in [0, {n_keyframes}), got "
                             f"{owners.min()}..{owners.max()}")
        if method != "brute" and faiss is None:
            raise ValueError(f"retrieval={method!r} needs faiss (pip install faiss-cpu); "
                             "retrieval='brute' works without it")
        self.method = method
        self.descriptors = desc
        self.owners = owners.astype(np.int64)
        self.n_keyframes = n_keyframes
        self.n_lists = None
        self.index_kind = "flat" if method == "ivf" and len(desc) < IVF_MIN_DESCRIPTORS else method
        self._index = self._build() if self.index_kind != "brute" else None

    def __len__(self):
        return len(self.descriptors)

    @property
    def n_bytes(self) -> int:
        return int(self.descriptors.shape[1])

    def _build(self):
        bits = 8 * self.n_bytes
        faiss.omp_set_num_threads(1)
        if self.index_kind == "flat":
            index = faiss.IndexBinaryFlat(bits)
        elif self.index_kind == "ivf":
            self.n_lists = ivf_lists(len(self.descriptors))
            index = faiss.IndexBinaryIVF(faiss.IndexBinaryFlat(bits), bits, self.n_lists)
            index.cp.min_points_per_centroid = 1     # no "please provide more points" warning
            index.nprobe = min(IVF_PROBES, self.n_lists)
            index.train(self.descriptors)
        else:
            index = faiss.IndexBinaryHNSW(bits, HNSW_M)
        index.add(self.descriptors)
        return index

    def neighbours(self, query, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``k`` nearest map descriptors of every query row: ``(distances, rows)``.

        ``(len(query), min(k, N))`` arrays; a row of -1 where an approximate
        index found fewer than that.
        """
        if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"the number of neighbours must be an integer >= 1, got {k!r}")
        query = _check_descriptors(query, "the query descriptors", self.n_bytes)
        if self._index is None:
            return brute_force_neighbours(query, self.descriptors, k)
        kn = min(int(k), len(self.descriptors))
        if len(query) == 0:
            return np.zeros((0, kn), np.int32), np.full((0, kn), -1, np.int64)
        faiss.omp_set_num_threads(1)
        if self.index_kind == "hnsw":
            self._index.hnsw.efSearch = max(HNSW_EF_SEARCH, kn)
        return self._index.search(query, kn)

    def votes(self, query, *, neighbours: int, max_distance: int) -> np.ndarray:
        """Votes per keyframe, ``(n_keyframes,)`` int64 (see the module docstring)."""
        dist, rows = self.neighbours(query, neighbours)
        if dist.size == 0:
            return np.zeros(self.n_keyframes, np.int64)
        return votes_from_neighbours(dist, rows, self.owners, self.n_keyframes, max_distance)

    # faiss indexes are SWIG objects: pickle the descriptors and rebuild (deterministic)
    def __getstate__(self):
        state = dict(self.__dict__)
        state["_index"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        if self.index_kind != "brute":
            self._index = self._build()
