"""The place of a localized frame and the share of its evidence on that place.

:func:`places_of_run` gives every frame of a
:class:`kfcore.mapping.localize_run.LocalizationRun` the place (room or
corridor of a :class:`kfcore.mapping.places.PlaceGraph`) of its best keyframe
and the vote share of that place: the part of the frame's similarity
evidence, ``S`` summed over the keyframes compared in full, that falls on
keyframes of that place. :func:`place_of_localization` does the same for one
:class:`kfcore.mapping.localize.FrameLocalization`.

The share is what the localizer saw, not what a full comparison would give:
keyframes ruled out by their upper bound of ``S`` (they could not win) have no
``S`` and count for nothing, so a share of 1 means "no other place was matched
in full", not "no other place looks alike". The ambiguity check of the
localizer (:mod:`kfcore.mapping.localization_evidence`) is what compares the
best keyframe with its runner-up elsewhere.
"""

from __future__ import annotations

import numpy as np

from kfcore.mapping.places import Place, PlaceGraph

__all__ = ["place_of_localization", "places_of_run", "place_shares"]


def place_shares(graph: PlaceGraph, similarities) -> np.ndarray:
    """``(N, P)`` share of each frame's summed ``S`` on each place.

    Parameters
    ----------
    graph : PlaceGraph
    similarities : (N, K) array
        ``S`` of every frame against every keyframe; NaN (not compared) and
        values <= 0 count for nothing.

    Returns
    -------
    numpy.ndarray, (N, P)
        Rows sum to 1; NaN rows for frames with no positive ``S``.
    """
    s = np.asarray(similarities, np.float64)
    if s.ndim != 2 or s.shape[1] != graph.n_keyframes:
        raise ValueError(f"similarities must be (N, {graph.n_keyframes}) for a map of "
                         f"{graph.n_keyframes} keyframes, got shape {s.shape}")
    s = np.where(np.isfinite(s) & (s > 0), s, 0.0)
    onehot = np.zeros((graph.n_keyframes, len(graph)), np.float64)
    onehot[np.arange(graph.n_keyframes), graph.place_of_keyframe] = 1.0
    per_place = s @ onehot
    total = per_place.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, per_place / np.where(total > 0, total, 1.0), np.nan)


def places_of_run(graph: PlaceGraph, similarities, keyframe, status=None):
    """The place and vote share of every frame of a localization run.

    Parameters
    ----------
    graph : PlaceGraph
    similarities : (N, K) array
        ``LocalizationRun.similarities`` (NaN: not compared in full).
    keyframe : (N,) int array
        ``LocalizationRun.keyframe``, the best keyframe (-1: nothing matched).
    status : (N,) str array, optional
        ``LocalizationRun.status``; frames ``not_localized`` get no place.

    Returns
    -------
    (place, share) : ((N,) int64, (N,) float64)
        The place of the best keyframe (-1: none) and the share of the frame's
        ``S``, summed over the keyframes compared in full, that falls on it
        (NaN when there is no place). Keyframes ruled out by their bound of
        ``S`` have no ``S`` and count for nothing, so the share is an upper
        bound of the share a full comparison would give.
    """
    keyframe = np.asarray(keyframe).reshape(-1)
    if keyframe.dtype.kind not in "iu":
        raise ValueError(f"keyframe must be integers, got {keyframe.dtype}")
    shares = place_shares(graph, similarities)
    if shares.shape[0] != keyframe.size:
        raise ValueError(f"similarities has {shares.shape[0]} rows but keyframe {keyframe.size}")
    if ((keyframe < -1) | (keyframe >= graph.n_keyframes)).any():
        raise ValueError(f"keyframe holds an index outside -1..{graph.n_keyframes - 1}")
    has = keyframe >= 0
    if status is not None:
        status = np.asarray(status).reshape(-1)
        if status.size != keyframe.size:
            raise ValueError(f"status has {status.size} values but keyframe {keyframe.size}")
        has &= status != "not_localized"
    place = np.where(has, graph.place_of_keyframe[np.where(has, keyframe, 0)], -1)
    share = np.full(keyframe.size, np.nan)
    rows = np.flatnonzero(has)
    share[rows] = shares[rows, place[rows]]
    return place.astype(np.int64), share


def place_of_localization(graph: PlaceGraph, frame_localization) -> tuple[Place | None, float]:
    """The place of one localized frame with its vote share.

    Parameters
    ----------
    graph : PlaceGraph
    frame_localization : FrameLocalization
        Its ``keyframe``, ``similarities`` and ``status``.

    Returns
    -------
    (Place or None, float)
        The place of the best keyframe and the share of the frame's ``S``
        (over the keyframes compared in full) on that place; ``(None, nan)``
        when the frame is not localized or matched nothing.
    """
    kf = frame_localization.keyframe
    place, share = places_of_run(
        graph, np.asarray(frame_localization.similarities, np.float64).reshape(1, -1),
        np.array([-1 if kf is None else int(kf)], np.int64),
        np.array([getattr(frame_localization, "status", "localized")]))
    if place[0] < 0:
        return None, float("nan")
    return graph.places[int(place[0])], float(share[0])
