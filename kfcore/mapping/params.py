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

from kfcore.parameters import Parameters, flag, number

__all__ = ["PoseGraphParams", "LocalizerParams", "DEFAULT_MIN_SIMILARITY"]

#: Default similarity below which a frame is "not localized" (S = N_k * r).
DEFAULT_MIN_SIMILARITY = 10.0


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
    skip_by_bound: bool = flag(True)
    max_searches: int | None = number(3, low=1, integer=True, none_means="no limit")
    ambiguity_ratio: float | None = number(0.8, low=0.0, high=1.0, low_open=True,
                                           none_means="never ambiguous")
    place_separation_m: float = number(0.5, low=0.0, low_open=True, unit="m")
    place_separation_deg: float = number(30.0, low=0.0, high=180.0, low_open=True, unit="deg")
