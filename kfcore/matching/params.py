"""Every tunable of the matching engine, in one frozen, validated object.

:class:`MatchParams` is passed to every stage of :func:`kfcore.match`. It is
immutable; derive variants with :meth:`MatchParams.replace` (a thin wrapper of
:func:`dataclasses.replace` that validates again). ``to_dict`` / ``from_dict``
round-trip through plain Python types (YAML / JSON / zarr attributes).

Pixel quantities (tolerances, block size, radius, thresholds) are in pixels of
the *working image*: frames wider than ``working_width`` are downsampled to
that width before anything else (see :mod:`kfcore.matching.images`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace as _dc_replace
import math
from typing import Any, Mapping

__all__ = ["MatchParams", "FEATURE_TYPES", "MATCHERS", "SAD_METHODS"]

FEATURE_TYPES = ("orb", "sift")
MATCHERS = ("ratio", "cross_check")
SAD_METHODS = ("fast", "full")


def _check_number(name: str, value: Any, *, low: float | None = None, high: float | None = None,
                  low_open: bool = False, integer: bool = False, allow_none: bool = False):
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (
            integer and not float(value).is_integer()):
        kind = "an integer" if integer else "a number"
        raise ValueError(f"MatchParams.{name} must be {kind}, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"MatchParams.{name} must be finite, got {value!r}")
    if low is not None and (value < low or (low_open and value == low)):
        op = ">" if low_open else ">="
        raise ValueError(f"MatchParams.{name} must be {op} {low}, got {value!r}")
    if high is not None and value > high:
        raise ValueError(f"MatchParams.{name} must be <= {high}, got {value!r}")


@dataclass(frozen=True)
class MatchParams:
    """Parameters of the content-based matching of two frames (section 3.1).

    Parameters
    ----------
    feature_type : {"orb", "sift"}
        Keypoint detector / descriptor. ORB (default) is fast and free; SIFT is
        slower and more repeatable on smooth ceilings. (The paper's SURF is not
        shipped by any OpenCV wheel.)
    n_features : int
        Maximum number of keypoints per frame.
    fast_threshold : int
        ORB's FAST corner threshold (gray levels); lower finds corners on
        weakly textured ceilings. Ignored for SIFT.
    matcher : {"ratio", "cross_check"}
        Lowe's ratio test on the two nearest neighbours, or mutual nearest
        neighbours.
    ratio : float
        Ratio of the ratio test (best distance < ratio * second best).
    max_matches : int
        At most this many descriptor matches (the smallest descriptor
        distances) go to the ceiling-point search, whose memory and time grow
        with the square of their number.
    ceiling_tolerance_px : float
        Eq. (17-19): two matches are consistent when the distance between their
        points in A and in B differ by at most this many pixels ...
    ceiling_tolerance_rel : float
        ... plus this fraction of the distance in A (keypoint localisation
        error grows a little with scale; a point at another height changes
        distances in proportion, so this must stay well below the height ratio
        of the walls / furniture to reject).
    ceiling_seeds : int
        Number of seeds of the consistent-set search (the matches with the most
        consistent partners); the largest consistent set over the seeds wins.
    min_matches : int
        Fewer descriptor matches than this: no alignment (S = 0).
    min_ceiling_points : int
        Fewer ceiling points than this: no alignment (S = 0).
    fit_tolerance_px : float
        After the rigid fit (eq. 5), ceiling points whose residual exceeds this
        are dropped and the fit is repeated once.
    min_overlap : float
        Smallest overlap (share of B's pixels covered by warped A) that is
        compared; below it S = 0.
    block_shape : (int, int)
        Subblock size ``(M, N)`` = (rows, columns) of eq. (20).
    search_radius : int or None
        SAD search radius R in pixels (candidates in [-R, R]^2); ``None`` is the
        paper's exhaustive search over B's whole overlap region.
    sad_method : {"fast", "full"}
        :func:`kfcore.matching.sad.search_blocks` method: the fast path, or the exact
        full search (the reference).
    texture_threshold : float
        Blocks of warped A whose intensity standard deviation (gray levels,
        0-255) is below this are flat: excluded from N_k.
    mismatch_dh_deg, mismatch_dx_px, mismatch_dy_px : float
        ``dH_T, dx_T, dy_T`` of eq. (22): a block at offset ``(x, y)`` from the
        principal point is mismatched when its displacement exceeds, on either
        axis, the displacement of a rotation by ``dH_T`` about the principal
        point plus ``(dx_T, dy_T)`` (see :mod:`kfcore.matching.mismatch`).
    working_width : int or None
        Frames wider than this are downsampled (area interpolation) to this
        width, with :meth:`Camera.scaled` for the camera. ``None`` keeps the
        full resolution.
    """

    feature_type: str = "orb"
    n_features: int = 500
    fast_threshold: int = 12
    matcher: str = "ratio"
    ratio: float = 0.8
    max_matches: int = 1000
    ceiling_tolerance_px: float = 3.0
    ceiling_tolerance_rel: float = 0.02
    ceiling_seeds: int = 4
    min_matches: int = 8
    min_ceiling_points: int = 6
    fit_tolerance_px: float = 3.0
    min_overlap: float = 0.05
    block_shape: tuple[int, int] = (16, 16)
    search_radius: int | None = 8
    sad_method: str = "fast"
    texture_threshold: float = 4.0
    mismatch_dh_deg: float = 1.0
    mismatch_dx_px: float = 2.0
    mismatch_dy_px: float = 2.0
    working_width: int | None = 640

    def __post_init__(self):
        if self.feature_type not in FEATURE_TYPES:
            raise ValueError(f"MatchParams.feature_type must be one of {FEATURE_TYPES}, "
                             f"got {self.feature_type!r}")
        if self.matcher not in MATCHERS:
            raise ValueError(f"MatchParams.matcher must be one of {MATCHERS}, got {self.matcher!r}")
        if self.sad_method not in SAD_METHODS:
            raise ValueError(f"MatchParams.sad_method must be one of {SAD_METHODS}, "
                             f"got {self.sad_method!r}")
        _check_number("n_features", self.n_features, low=1, integer=True)
        _check_number("fast_threshold", self.fast_threshold, low=1, high=254, integer=True)
        _check_number("ratio", self.ratio, low=0.0, high=1.0, low_open=True)
        _check_number("max_matches", self.max_matches, low=2, integer=True)
        _check_number("ceiling_tolerance_px", self.ceiling_tolerance_px, low=0.0, low_open=True)
        _check_number("ceiling_tolerance_rel", self.ceiling_tolerance_rel, low=0.0, high=1.0)
        _check_number("ceiling_seeds", self.ceiling_seeds, low=1, integer=True)
        _check_number("min_matches", self.min_matches, low=2, integer=True)
        _check_number("min_ceiling_points", self.min_ceiling_points, low=2, integer=True)
        _check_number("fit_tolerance_px", self.fit_tolerance_px, low=0.0, low_open=True)
        _check_number("min_overlap", self.min_overlap, low=0.0, high=1.0)
        shape = self.block_shape
        if (not isinstance(shape, (tuple, list)) or len(shape) != 2
                or any(isinstance(s, bool) or not isinstance(s, int) or s < 2 for s in shape)):
            raise ValueError("MatchParams.block_shape must be two integers >= 2 (rows, columns), "
                             f"got {shape!r}")
        object.__setattr__(self, "block_shape", (int(shape[0]), int(shape[1])))
        _check_number("search_radius", self.search_radius, low=0, integer=True, allow_none=True)
        _check_number("texture_threshold", self.texture_threshold, low=0.0)
        _check_number("mismatch_dh_deg", self.mismatch_dh_deg, low=0.0, high=90.0)
        _check_number("mismatch_dx_px", self.mismatch_dx_px, low=0.0)
        _check_number("mismatch_dy_px", self.mismatch_dy_px, low=0.0)
        _check_number("working_width", self.working_width, low=16, integer=True, allow_none=True)
        for name in ("n_features", "fast_threshold", "max_matches", "ceiling_seeds", "min_matches",
                     "min_ceiling_points"):
            object.__setattr__(self, name, int(getattr(self, name)))
        for name in ("search_radius", "working_width"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, int(getattr(self, name)))

    # -- derivation and serialisation ---------------------------------------
    def replace(self, **changes) -> "MatchParams":
        """A copy with some fields changed (validated); an unknown name is a ValueError."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"unknown MatchParams field(s): {', '.join(sorted(unknown))}")
        return _dc_replace(self, **changes)

    def to_dict(self) -> dict:
        """Plain-type dictionary (``block_shape`` as a list)."""
        data = asdict(self)
        data["block_shape"] = list(self.block_shape)
        return data

    @classmethod
    def from_dict(cls, data: Mapping) -> "MatchParams":
        """Inverse of :meth:`to_dict`; missing keys take their defaults, unknown keys are an error."""
        if not isinstance(data, Mapping):
            raise ValueError(f"match parameters must be a mapping, got {type(data).__name__}")
        data = dict(data)
        unknown = set(data) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown MatchParams field(s): {', '.join(sorted(unknown))}")
        if "block_shape" in data and isinstance(data["block_shape"], list):
            data["block_shape"] = tuple(data["block_shape"])
        return cls(**data)

    @property
    def feature_key(self) -> tuple:
        """The fields that determine a frame's features (cached features must agree)."""
        return (self.feature_type, self.n_features, self.fast_threshold, self.working_width)
