"""One ``match(keyframe, frame)`` reduced to what keyframe extraction keeps: :class:`PairScore`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kfcore.camera import Camera
from kfcore.matching.match import match

__all__ = ["PairScore", "score_pair"]


@dataclass(frozen=True)
class PairScore:
    """The summary of one ``match(keyframe, frame)`` that extraction keeps.

    Attributes
    ----------
    frame_index : int
        Source index of the frame compared with the keyframe.
    similarity, n_correct, correlation, reason
        As in :class:`kfcore.matching.match.MatchResult`.
    relative_pose : numpy.ndarray or None
        Pose of the frame in the keyframe's body frame (m, m, rad).
    n_points : int
        Ceiling points of the rigid fit (0 without a fit).
    residual_px : float
        RMS residual of the fit, pixels (NaN without a fit).
    """

    frame_index: int
    similarity: float
    n_correct: int
    correlation: float
    reason: str | None
    relative_pose: np.ndarray | None
    n_points: int
    residual_px: float


def score_pair(keyframe_image, keyframe_features, image, features, camera: Camera, params,
               *, frame_index: int) -> PairScore:
    """Match a keyframe with one frame (cached features) and keep the summary."""
    res = match(keyframe_image, image, camera, params, features_a=keyframe_features,
                features_b=features)
    fit = res.fit
    rel = None if res.relative_pose is None else np.asarray(res.relative_pose, np.float64).copy()
    return PairScore(
        frame_index=int(frame_index),
        similarity=float(res.similarity),
        n_correct=int(res.n_correct),
        correlation=float(res.correlation) if res.correlation is not None else float("nan"),
        reason=res.reason,
        relative_pose=rel,
        n_points=int(fit.n_points) if fit is not None else 0,
        residual_px=float(fit.residual_px) if fit is not None else float("nan"),
    )
