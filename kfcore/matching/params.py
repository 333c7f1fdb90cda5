"""Every tunable of the matching engine, in one frozen, validated object.

:class:`MatchParams` is passed to every stage of :func:`kfcore.match`. It is
immutable; derive variants with :meth:`MatchParams.replace` (validated again).
``to_dict`` / ``from_dict`` round-trip through plain Python types (YAML / JSON /
zarr attributes). Each field's rule (bounds, choices, what ``None`` means) is
declared once, in its metadata (:mod:`kfcore.parameters`): the validation and
the workbench's widgets both read it.

Pixel quantities (tolerances, block size, radius, thresholds) are in pixels of
the *working image*: frames wider than ``working_width`` are downsampled to
that width before anything else (see :mod:`kfcore.matching.images`).
"""

from __future__ import annotations

from dataclasses import dataclass

from kfcore.parameters import Parameters, choice, int_pair, number

__all__ = ["MatchParams", "FEATURE_TYPES", "MATCHERS", "SAD_METHODS"]

FEATURE_TYPES = ("orb", "sift")
MATCHERS = ("ratio", "cross_check")
SAD_METHODS = ("fast", "full")


@dataclass(frozen=True)
class MatchParams(Parameters):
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
    min_support : float
        Trust check after eq. (23) (:mod:`kfcore.matching.trust`): the share
        ``N_s / K`` of the overlap's textured blocks (the ``K`` blocks the SAD
        search of eq. 20 compared) that must support the fit: matched by
        eq. (21-22) and correlating with the block of B they were placed on
        by at least ``support_correlation``. Below it the rotation is not
        supported by the overlap and S = 0. On the real ceiling pairs a wrong
        fit on the repeated tile grid has 0.5 %, the true pairs 13.5 % or
        more. 0 turns the check off.
    support_correlation : float
        Pearson correlation (-1 to 1) a matched block needs with its match in
        B to count as supporting the fit (``min_support``).
    min_ceiling_spread : float
        Trust check of the ceiling points of eq. (17-19) behind the fit of
        eq. (5): their spread over B's image, ``sqrt(12 sqrt(det C) / (W H))``
        for their pixel covariance ``C`` (1 = spread evenly over the whole
        frame, 0 = one spot or a line). Points less spread than this are
        bunched: their short mutual distances agree between A and B whatever
        the motion, so the fit needs ``min_bunched_support``. 0 turns the
        check off.
    min_bunched_support : float
        The share ``N_k / K`` (as ``min_support``) a fit carried by bunched
        ceiling points needs; below it S = 0.
    contrast_floor : float
        Dark and low-contrast frames (:func:`kfcore.matching.features.normalise_contrast`):
        a working image whose spread of gray levels (99th minus 1st
        percentile) is below this is stretched linearly, about its 1st
        percentile, to exactly this spread before its features are detected
        and its subblocks compared. Frames at or above it are untouched (well-lit
        frames keep their bytes), and the stretch is continuous at the floor
        (a frame just below it is stretched by just over 1). 0 turns it off.
    blank_spread : float
        A working image whose spread is below this is blank (a covered lens,
        the lights off: sensor noise only). It is neither stretched nor
        searched with a lowered threshold, so its noise gives no keypoints.
    exposure_tolerance : float or None
        When B is brighter or darker than warped A over their overlap by more
        than this gain (0.15: 15 %), A's blocks are brought to B's exposure
        before the SAD search (:func:`kfcore.matching.subblocks.exposure_match`);
        ``None`` never. Frames of about the same exposure are untouched.
    min_keypoints : int
        When the detector finds fewer keypoints than this, its threshold is
        lowered step by step (ORB: the FAST threshold halved, down to 1; SIFT:
        the contrast threshold halved, at most 4 times) until it finds this
        many or cannot go lower; the most keypoints found are kept. Frames that
        reach it at the first try are untouched. 0 turns it off.
    """

    _whole_floats_are_integers = True       # 16.0 from a YAML file is the integer 16

    feature_type: str = choice("orb", FEATURE_TYPES)
    n_features: int = number(500, low=1, integer=True)
    fast_threshold: int = number(12, low=1, high=254, integer=True)
    matcher: str = choice("ratio", MATCHERS)
    ratio: float = number(0.8, low=0.0, high=1.0, low_open=True)
    max_matches: int = number(1000, low=2, integer=True)
    ceiling_tolerance_px: float = number(3.0, low=0.0, low_open=True, unit="px")
    ceiling_tolerance_rel: float = number(0.02, low=0.0, high=1.0)
    ceiling_seeds: int = number(4, low=1, integer=True)
    min_matches: int = number(8, low=2, integer=True)
    min_ceiling_points: int = number(6, low=2, integer=True)
    fit_tolerance_px: float = number(3.0, low=0.0, low_open=True, unit="px")
    min_overlap: float = number(0.05, low=0.0, high=1.0)
    block_shape: tuple[int, int] = int_pair((16, 16), low=2, what="rows, columns")
    search_radius: int | None = number(8, low=0, integer=True, none_means="exhaustive", unit="px")
    sad_method: str = choice("fast", SAD_METHODS)
    texture_threshold: float = number(4.0, low=0.0)
    mismatch_dh_deg: float = number(1.0, low=0.0, high=90.0, unit="deg")
    mismatch_dx_px: float = number(2.0, low=0.0, unit="px")
    mismatch_dy_px: float = number(2.0, low=0.0, unit="px")
    working_width: int | None = number(640, low=16, integer=True, none_means="full resolution",
                                       unit="px")
    min_support: float = number(0.06, low=0.0, high=1.0)
    support_correlation: float = number(0.8, low=-1.0, high=1.0)
    min_ceiling_spread: float = number(0.2, low=0.0, high=1.0)
    min_bunched_support: float = number(0.10, low=0.0, high=1.0)
    contrast_floor: float = number(48.0, low=0.0, high=255.0, unit="gray levels")
    blank_spread: float = number(10.0, low=0.0, high=255.0, unit="gray levels")
    min_keypoints: int = number(100, low=0, integer=True)
    exposure_tolerance: float | None = number(0.15, low=0.0, high=1.0, none_means="never")

    @property
    def feature_key(self) -> tuple:
        """The fields that determine a frame's features (cached features must agree)."""
        return (self.feature_type, self.n_features, self.fast_threshold, self.working_width,
                self.contrast_floor, self.blank_spread, self.min_keypoints)
