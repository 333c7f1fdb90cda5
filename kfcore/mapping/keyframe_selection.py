"""The keyframe selection rule of ``method.md`` on one similarity curve (section 3.2).

For keyframe ``n``, ``S`` (eq. 23) of each of the next ``W`` frames makes a
curve; ``S_max`` is its largest value. The next keyframe is the LAST frame,
from the ``S_max`` frame on, whose ``S`` is still ``>= ratio * S_max``; when no
frame after ``S_max`` falls below, the window's last frame ("window end"), or
no keyframe when the video ended inside the window ("end of video"). ``S_max
= 0`` is a break. :func:`select_next_keyframe` is that rule as a pure function;
:func:`kfcore.mapping.keyframes.iter_windows` applies it to every window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# the REASON_* strings are public (stored in maps, compared by tests) but, as before the
# split, not in __all__
__all__ = ["KeyframeSelection", "select_next_keyframe"]

REASON_DROP = "last >= {ratio:g} S_max after S_max"
REASON_WINDOW_END = "window end"
REASON_BREAK = "break: S_max = 0"
REASON_END = "end of video"


@dataclass(frozen=True)
class KeyframeSelection:
    """What the selection rule decided for one similarity curve.

    Attributes
    ----------
    offset : int or None
        Position in the curve of the next keyframe, ``None`` at a break or at
        the end of the video.
    reason : str
        ``"last >= 0.5 S_max after S_max"``, ``"window end"``,
        ``"break: S_max = 0"`` or ``"end of video"``.
    s_max : float
        Largest similarity of the curve (0 for an empty curve).
    argmax : int or None
        Position of ``S_max`` (its first occurrence).
    threshold : float
        ``ratio * S_max``.
    """

    offset: int | None
    reason: str
    s_max: float
    argmax: int | None
    threshold: float

    @property
    def is_break(self) -> bool:
        return self.reason == REASON_BREAK


def select_next_keyframe(similarity, *, ratio: float = 0.5, window: int | None = None
                         ) -> KeyframeSelection:
    """The keyframe selection rule of ``method.md`` on one similarity curve.

    Parameters
    ----------
    similarity : array_like, shape (n,)
        ``S`` of the frames following the keyframe, in order (finite, >= 0).
    ratio : float
        The 0.5 of the rule, in ``(0, 1]``.
    window : int, optional
        ``W``. A curve shorter than ``W`` was cut by the end of the video: if
        it never falls below ``ratio * S_max`` after ``S_max``, there is no
        next keyframe (``"end of video"``) instead of the window's last frame.
        ``None`` treats the curve as a complete window.

    Returns
    -------
    KeyframeSelection

    Raises
    ------
    ValueError
        For a curve that is not 1-D, has NaN / infinite or negative values,
        or a ratio outside ``(0, 1]``.
    """
    s = np.asarray(similarity, dtype=np.float64)
    if s.ndim != 1:
        raise ValueError(f"similarity curve must be 1-D, got shape {s.shape}")
    if not np.isfinite(s).all():
        raise ValueError(f"similarity curve has non-finite values at positions "
                         f"{np.flatnonzero(~np.isfinite(s)).tolist()}")
    if (s < 0).any():
        raise ValueError(f"similarity curve has negative values at positions "
                         f"{np.flatnonzero(s < 0).tolist()}")
    if not (isinstance(ratio, (int, float)) and 0.0 < ratio <= 1.0):
        raise ValueError(f"ratio must be in (0, 1], got {ratio!r}")
    if window is not None and (not isinstance(window, (int, np.integer)) or window < 1):
        raise ValueError(f"window must be a positive integer, got {window!r}")
    n = s.size
    if n == 0:
        return KeyframeSelection(None, REASON_END, 0.0, None, 0.0)
    i_max = int(np.argmax(s))
    s_max = float(s[i_max])
    if not s_max > 0.0:
        return KeyframeSelection(None, REASON_BREAK, 0.0, None, 0.0)
    threshold = ratio * s_max
    after = s[i_max + 1:]
    if (after < threshold).any():
        # the LAST frame (from S_max on) still >= ratio * S_max; a dip below the
        # threshold that recovers later (an occluder, blur, a sweep coming back)
        # does not end the keyframe early
        last = i_max + int(np.flatnonzero(s[i_max:] >= threshold)[-1])
        return KeyframeSelection(last, REASON_DROP.format(ratio=ratio), s_max, i_max, threshold)
    if window is not None and n < window:
        return KeyframeSelection(None, REASON_END, s_max, i_max, threshold)
    return KeyframeSelection(n - 1, REASON_WINDOW_END, s_max, i_max, threshold)
