"""The tunables of the pose graph and of the localizer, in frozen, validated objects.

:class:`PoseGraphParams` is what :func:`kfcore.mapping.pose_graph.refine_poses`
does with loop closures (which keyframe pairs it compares, which matches it
accepts, how it weighs the links); :func:`kfcore.mapping.build.build_map`
records it in the map's ``params["pose_graph"]``. :class:`LocalizerParams` is
how :class:`kfcore.mapping.localize.Localizer` compares a frame with the
keyframes (threshold, shortlist, staged comparison, search limit); a
:class:`kfcore.mapping.localize_run.LocalizationRun` records it.

Both are immutable, like :class:`kfcore.matching.params.MatchParams`: derive
variants with ``replace`` (validated again); ``to_dict`` / ``from_dict``
round-trip through plain Python types (YAML / JSON / zarr attributes). A bad
value is a one-line :class:`ValueError` naming the field.
"""

from __future__ import annotations

from dataclasses import dataclass

from kfcore.mapping.retrieval import RETRIEVAL_METHODS
from kfcore.parameters import Parameters, choice, flag, number

__all__ = ["LinkCheckParams", "PoseGraphParams", "LocalizerParams", "DEFAULT_MIN_SIMILARITY",
           "TrackerParams"]

#: Default similarity below which a frame is "not localized" (S = N_k * r).
DEFAULT_MIN_SIMILARITY = 10.0


@dataclass(frozen=True)
class LinkCheckParams(Parameters):
    """How keyframe extraction verifies a link by the frames it spans (:mod:`kfcore.mapping.continuity`).

    Parameters
    ----------
    enabled : bool
        Verify (``False``: every fit is trusted, the paper's rule as before).
    max_step_m : float
        Farthest a frame's fit may lie from the previous trusted fit of the
        window (metres), plus as much again per frame without a fit between
        them. The robot moves centimetres between frames; one period of a
        repeated pattern is metres.
    max_step_deg : float
        Largest turn between them (degrees), times ``1 + gap`` likewise: a
        corridor that looks the same turned around is a 180 degree jump.
    max_jump_m : float
        However many frames lack a fit, the budget never exceeds this
        (metres): less than a period of the patterns that repeat ...
    max_jump_deg : float
        ... and this (degrees): less than the half turn of a symmetric ceiling.
    """

    enabled: bool = flag(True)
    max_step_m: float = number(0.4, low=0.0, low_open=True, unit="m")
    max_step_deg: float = number(25.0, low=0.0, high=180.0, low_open=True, unit="deg")
    max_jump_m: float = number(1.2, low=0.0, low_open=True, unit="m")
    max_jump_deg: float = number(60.0, low=0.0, high=180.0, low_open=True, unit="deg")


@dataclass(frozen=True)
class PoseGraphParams(Parameters):
    """Parameters of the loop closures and the SE(2) pose graph (:func:`refine_poses`).

    Parameters
    ----------
    max_distance_m : float or None
        A keyframe is matched with earlier, non-consecutive keyframes of its
        segment whose chained positions are at most this far (metres).
        ``None`` (default): half the smaller side of the camera's ceiling
        footprint, so that such keyframes overlap a lot.
    max_candidates : int
        At most this many such keyframes per keyframe (the nearest).
    gate_m : float
        A loop-closure match is rejected when its relative position differs
        from the chained poses' by more than this (metres): identical lamps in
        two rooms cannot close a false loop ...
    gate_deg : float
        ... or when its relative heading differs by more than this (degrees).
    min_points : int
        Fewest ceiling points of an accepted loop-closure match.
    min_similarity_share : float
        An accepted match has a similarity ``S`` of at least this share of the
        median ``S`` of the consecutive links.
    sigma_m : float
        Standard deviation (metres) of a link's relative position in the
        least-squares fit (its weight is ``1 / sigma_m``).
    sigma_deg : float
        Standard deviation (degrees) of a link's relative heading.
    chi2_gate : float
        A closure is rejected when it disagrees with the chained poses by more
        than this squared Mahalanobis distance (3 degrees of freedom; 16.27 is
        99.9 %) under the chain's uncertainty and its own: it would move the
        keyframes far beyond their uncertainty. The robust solve switches off
        a closure or anchor whose residual stays above it.
    min_confirmations : int
        A closure is used only when this many other closures between
        neighbouring keyframes (within ``confirm_keyframes`` on both ends)
        agree with it (ORB-SLAM3 confirms a merge in three neighbours); 0
        turns the confirmation off.
    confirm_keyframes : int
        How far (keyframes) a confirming closure's ends may be from this one's.
    confirm_m : float
        Two closures agree when the corrections they ask of the chain differ
        by at most this (metres) ...
    confirm_deg : float
        ... and this (degrees).
    max_retrieved : int
        Besides the nearby keyframes, each keyframe is matched with this many
        earlier keyframes (of its component, not its neighbours) that its ORB
        descriptors vote for most, wherever the chain put them: closures
        found by appearance, so that a big floor closes its loops however far
        the chain drifted (0: proximity only). They pass the same gates.
    """

    max_distance_m: float | None = number(None, low=0.0, low_open=True, none_means="automatic",
                                          unit="m")
    max_candidates: int = number(6, low=1, integer=True)
    gate_m: float = number(1.0, low=0.0, low_open=True, unit="m")
    gate_deg: float = number(15.0, low=0.0, high=180.0, low_open=True, unit="deg")
    min_points: int = number(12, low=0, integer=True)
    min_similarity_share: float = number(0.25, low=0.0)
    sigma_m: float = number(0.02, low=0.0, low_open=True, unit="m")
    sigma_deg: float = number(0.5, low=0.0, low_open=True, unit="deg")
    chi2_gate: float = number(16.27, low=0.0, low_open=True)
    min_confirmations: int = number(1, low=0, integer=True)
    confirm_keyframes: int = number(2, low=1, integer=True)
    confirm_m: float = number(0.15, low=0.0, low_open=True, unit="m")
    confirm_deg: float = number(3.0, low=0.0, high=180.0, low_open=True, unit="deg")
    max_retrieved: int = number(2, low=0, integer=True)


@dataclass(frozen=True)
class LocalizerParams(Parameters):
    """How :class:`kfcore.mapping.localize.Localizer` compares a frame with the keyframes.

    Parameters
    ----------
    min_similarity : float
        Threshold on ``S`` below which a frame is not localized (no pose).
    shortlist : int or None
        Keyframes compared per frame, those with the most descriptor votes
        (``None``: every keyframe, matched in full). A shortlist of the map's
        size or more is no shortlist.
    vote_features : int
        Strongest descriptors of each frame / keyframe used for the votes.
    vote_neighbours : int
        Nearest keyframe descriptors each frame descriptor votes for.
    vote_max_distance : int
        Largest Hamming distance (bits) of a vote.
    retrieval : str
        How the votes find each frame descriptor's nearest keyframe
        descriptors (:mod:`kfcore.mapping.retrieval`): ``"flat"`` (exhaustive,
        faiss; the same votes as ``"brute"``, cv2's brute-force search, the
        reference), ``"ivf"`` (inverted lists, cost ~ sqrt of the map's
        descriptors, approximate) or ``"hnsw"`` (graph, approximate).
    skip_by_bound : bool
        With the shortlist: the staged comparison, which skips or abandons
        keyframes whose upper bound of ``S`` falls below the best ``S`` found
        (exact: the winner and its ``S`` are those of matching every compared
        keyframe in full).
    max_searches : int or None
        With ``skip_by_bound``: at most this many subblock searches per frame
        once the best ``S`` reaches ``min_similarity``; ``None``: no limit (the
        exact best of the shortlist).
    ambiguity_ratio : float or None
        A frame is ``ambiguous`` (no pose by default) when a keyframe that
        places it at a *different place* reaches this share of the best ``S``
        (:mod:`kfcore.mapping.localization_evidence`); those keyframes are
        searched until their ``S`` is known to be below it. ``None``: never
        ambiguous (the best keyframe always wins, as before this check).
    place_separation_m : float
        Two placements of a frame farther apart than this (metres) are
        different places ...
    place_separation_deg : float
        ... and so are two whose headings differ by more than this (degrees):
        a corridor that looks the same turned around.
    """

    min_similarity: float = number(DEFAULT_MIN_SIMILARITY, low=0.0)
    shortlist: int | None = number(8, low=1, integer=True, none_means="every keyframe")
    vote_features: int = number(128, low=1, integer=True)
    vote_neighbours: int = number(4, low=1, integer=True)
    vote_max_distance: int = number(64, low=0, integer=True)
    retrieval: str = choice("flat", RETRIEVAL_METHODS)
    skip_by_bound: bool = flag(True)
    max_searches: int | None = number(3, low=1, integer=True, none_means="no limit")
    ambiguity_ratio: float | None = number(0.7, low=0.0, high=1.0, low_open=True,
                                           none_means="never ambiguous")
    place_separation_m: float = number(0.5, low=0.0, low_open=True, unit="m")
    place_separation_deg: float = number(30.0, low=0.0, high=180.0, low_open=True, unit="deg")


@dataclass(frozen=True)
class TrackerParams(Parameters):
    """How :func:`kfcore.mapping.tracking.track_frames` follows pose hypotheses over a sequence.

    Parameters
    ----------
    step_m : float
        How far the frame may lie from a hypothesis's last placement, per
        second since that placement (the motion model: constant pose, a gate
        growing with time; at least one frame interval is assumed).
    step_deg : float
        How far its heading may have turned, per second (capped at 180).
    candidates : int
        Keyframes compared per hypothesis: the nearest to its last placement.
    search_radius_m : float
        ... and only those within this distance of it (plus the gate).
    miss_cost : float
        Cost (negative log-likelihood) of a frame a hypothesis does not
        explain; one that explains it with a lower ``S`` than the best
        hypothesis pays ``-log(S / S_best)`` (at most this), nothing when
        ``S`` reaches ``ambiguity_ratio`` of the best (the same place twice).
    kidnap_rate : float
        Expected kidnaps (teleports) per second: switching to another
        hypothesis between two frames ``dt`` seconds apart costs
        ``-log(min(1, kidnap_rate * dt))``, so a pause in the frames makes a
        kidnap more plausible.
    confident_points : int or None
        A placement with fewer ceiling points than this is weak evidence: it
        costs ``log(confident_points / n)`` more (at most ``miss_cost``), so
        that a path of weak matches (another building) loses to the lost
        state. ``None``: a quarter of the median ceiling points of the map's
        chain links (at least 12; 20 for a map without links).
    lost_cost : float
        Cost of a frame on the "lost" state (no hypothesis).
    backtrack : int
        A competitor started by a periodic check is followed back over up to
        this many earlier frames (it may have been there all along).
    prune_margin : float
        A hypothesis whose cost exceeds the best one's by more than this is
        dropped.
    decide_margin : float
        A frame gets the pose of the best path through it only when every
        path placing it elsewhere costs at least this much more; otherwise it
        stays ambiguous.
    max_misses : int
        A hypothesis that explains none of this many frames in a row is dropped.
    max_hypotheses : int
        Most hypotheses kept (the cheapest).
    global_every : int or None
        Frames between checks of the whole map for other places while
        tracking (a competing hypothesis is started where one looks as good);
        ``None``: the whole map is searched only at the start and when no
        hypothesis explains a frame.
    recheck_ratio : float or None
        The whole map is also searched on a frame where every hypothesis's
        ``S`` falls below this share of the median of its last five (a kidnap
        into a look-alike place that the old hypothesis still half explains);
        ``None``: never.
    lost_every : int
        While no hypothesis is alive (lost: outside the map, another
        building), the whole map is searched on every this-many-th frame only
        (the frames between are not localized; the cost of being lost shrinks).
    """

    step_m: float = number(0.75, low=0.0, low_open=True, unit="m/s")
    step_deg: float = number(60.0, low=0.0, low_open=True, unit="deg/s")
    candidates: int = number(2, low=1, integer=True)
    search_radius_m: float = number(3.0, low=0.0, low_open=True, unit="m")
    miss_cost: float = number(1.5, low=0.0, low_open=True)
    kidnap_rate: float = number(0.05, low=0.0, low_open=True, unit="1/s")
    confident_points: int | None = number(None, low=1, integer=True, none_means="automatic")
    lost_cost: float = number(0.5, low=0.0, low_open=True)
    backtrack: int = number(30, low=0, integer=True)
    prune_margin: float = number(6.0, low=0.0, low_open=True)
    decide_margin: float = number(1.0, low=0.0)
    max_misses: int = number(6, low=1, integer=True)
    max_hypotheses: int = number(6, low=1, integer=True)
    global_every: int | None = number(20, low=1, integer=True, none_means="only when lost")
    recheck_ratio: float | None = number(0.5, low=0.0, high=1.0, low_open=True,
                                         none_means="never")
    lost_every: int = number(2, low=1, integer=True)
