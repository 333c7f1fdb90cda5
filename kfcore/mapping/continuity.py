"""Verifying a keyframe window by the continuity of the robot's motion (issue #9, part 1).

The robot moves continuously: between a keyframe and the frame chosen as the
next keyframe lie the frames it passed, and every one of them was matched with
the keyframe. Their relative poses (frame in the keyframe's body frame) must
therefore form a continuous path that starts at the keyframe itself (the
identity). A rigid fit that lands one period of a repeated ceiling pattern
away, or turned by 180 degrees on a corridor that looks the same turned
around, is a jump in that path: far more than the robot can move between two
frames.

:func:`check_continuity` walks the window's fits in frame order and keeps the
last *trusted* relative pose (at first the identity at the keyframe) and the
velocity of the trusted path (per frame, from its last two poses). A fit is
continuous when it lies within ``max_step_m`` metres and ``max_step_deg``
degrees of where that velocity predicts it, the budget growing by a quarter
per frame without a trusted fit (``gap``) but never beyond ``max_jump_m`` /
``max_jump_deg``; it then becomes the last trusted pose. Predicting, rather
than comparing with the last trusted pose, matters: fits one period off move
along with the robot, and after enough frames a period-shifted fit comes back
within reach of a pose left behind.
Every other fit is discontinuous and is not trusted. Keyframe extraction
(:func:`kfcore.mapping.keyframes.iter_windows`) chooses the next keyframe only
among continuous frames, so every link of a map is verified by the frames it
spans; the map records the decision of every window
(:attr:`kfcore.keyframe_map.SimilarityWindow.check`).

This is as strong as composing frame-to-frame motions for the errors it is
made for (a jump of metres or tens of degrees between neighbouring frames),
and costs nothing: the window's matches are computed anyway.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from kfcore.camera import wrap_angle
from kfcore.mapping.params import LinkCheckParams

__all__ = ["ContinuityCheck", "check_continuity", "CHECK_VERIFIED"]

#: How fast the budget grows per frame without a trusted fit (a share of ``max_step_*``).
GAP_GROWTH = 0.25

#: The check of a window whose chosen frame is continuous with the keyframe.
CHECK_VERIFIED = "verified: continuous with the frames it spans"


@dataclass(frozen=True)
class ContinuityCheck:
    """The continuity of one window's fits.

    Attributes
    ----------
    continuous : numpy.ndarray, (n,) bool
        The frame's fit is continuous with the path from the keyframe.
    has_fit : numpy.ndarray, (n,) bool
        The frame has a rigid fit (``S > 0`` and a relative pose).
    jump_m, jump_deg : numpy.ndarray, (n,) float
        Distance and turn of each fit from the last trusted pose before it
        (NaN without a fit).
    first_break : int or None
        Position of the first discontinuous fit (None: none).
    params : LinkCheckParams
    """

    continuous: np.ndarray
    has_fit: np.ndarray
    jump_m: np.ndarray
    jump_deg: np.ndarray
    first_break: int | None
    params: LinkCheckParams

    @property
    def n_discontinuous(self) -> int:
        return int((self.has_fit & ~self.continuous).sum())

    def why_not(self, offset: int) -> str:
        """Why the fit at ``offset`` is not trusted, in a few words."""
        if not self.has_fit[offset]:
            return "no rigid fit"
        return (f"jump of {self.jump_m[offset]:.2f} m / {self.jump_deg[offset]:.0f} deg from the "
                "path of the frames before it (a repeated pattern or a symmetric ceiling)")


def check_continuity(relative_poses, similarities, *, params: LinkCheckParams = LinkCheckParams()
                     ) -> ContinuityCheck:
    """Which fits of a window continue the path from the keyframe (module docstring).

    Parameters
    ----------
    relative_poses : sequence of (3,) array or None
        Relative pose of each window frame in the keyframe's body frame
        (``None`` without a fit), in frame order.
    similarities : array_like, (n,)
        ``S`` of each frame (a fit with ``S = 0`` is no fit).
    params : LinkCheckParams

    Returns
    -------
    ContinuityCheck
    """
    if not isinstance(params, LinkCheckParams):
        raise ValueError(f"params must be a LinkCheckParams, got {type(params).__name__}")
    sims = np.asarray(similarities, dtype=np.float64).reshape(-1)
    n = len(relative_poses)
    if sims.size != n:
        raise ValueError(f"{n} relative poses but {sims.size} similarities")
    continuous = np.zeros(n, bool)
    has_fit = np.zeros(n, bool)
    jump_m = np.full(n, np.nan)
    jump_deg = np.full(n, np.nan)
    first_break = None
    last = np.zeros(3)                # the last trusted pose (the keyframe itself at first)
    velocity = np.zeros(3)            # per frame, from the last two trusted poses
    gap = 0
    for j in range(n):
        rel = relative_poses[j]
        if rel is None or not sims[j] > 0:
            gap += 1
            continue
        rel = np.asarray(rel, np.float64)
        has_fit[j] = True
        predicted = last + velocity * (1 + gap)
        d = math.hypot(rel[0] - predicted[0], rel[1] - predicted[1])
        a = abs(math.degrees(float(wrap_angle(rel[2] - predicted[2]))))
        jump_m[j], jump_deg[j] = d, a
        grow = 1.0 + GAP_GROWTH * gap
        budget_m = min(params.max_step_m * grow, params.max_jump_m)
        budget_deg = min(params.max_step_deg * grow, params.max_jump_deg)
        if not params.enabled or (d <= budget_m and a <= budget_deg):
            continuous[j] = True
            step = rel - last
            step[2] = wrap_angle(step[2])
            velocity = step / (1 + gap)
            last = rel
            gap = 0
        else:
            gap += 1
            if first_break is None:
                first_break = j
    return ContinuityCheck(continuous=continuous, has_fit=has_fit, jump_m=jump_m,
                           jump_deg=jump_deg, first_break=first_break, params=params)
