"""Stage 1: keypoints, descriptors and descriptor matching (ORB default, SIFT option).

Features are computed once per frame (:func:`compute_features`) and reused for
every comparison that frame takes part in: :class:`Features` keeps the working
gray image, so :func:`kfcore.match` needs nothing else from the frame.

Dark and low-contrast frames (issue 10): a working image whose gray levels
spread less than ``MatchParams.contrast_floor`` is stretched to that spread
(:func:`normalise_contrast`) before anything else, and the stretched image is
also what the subblock stage compares (two dim frames of a pair then have the
same spread, whatever their exposures; an exposure step between well-lit
frames is taken out at the subblock stage, :mod:`kfcore.matching.subblocks`). A detector
that finds fewer than ``MatchParams.min_keypoints`` keypoints is run again
with a lower threshold (:func:`detect_adaptive`). Both leave a well-lit,
textured frame exactly as it was.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools

import cv2
import numpy as np

from kfcore.matching.images import to_gray_float, working_image
from kfcore.matching.params import MatchParams
from kfcore.matching.sad_tables import ImageTables

__all__ = ["Features", "FeatureMatches", "ContrastNormalisation", "normalise_contrast",
           "gray_spread", "detect_adaptive", "compute_features", "match_features"]

#: Percentiles whose difference is a frame's spread of gray levels (:func:`gray_spread`).
SPREAD_PERCENTILES = (1.0, 99.0)
#: At most this many lower thresholds are tried by :func:`detect_adaptive` for SIFT.
SIFT_THRESHOLD_STEPS = 4
#: OpenCV's default SIFT contrast threshold (the first one tried).
SIFT_CONTRAST_THRESHOLD = 0.04


@dataclass(frozen=True, eq=False)
class Features:
    """Keypoints and descriptors of one frame, at the working scale.

    Attributes
    ----------
    keypoints : ndarray, (N, 2) float64
        Pixel coordinates ``(u, v)`` (column, row) in ``image``.
    descriptors : ndarray, (N, D)
        uint8 (ORB, 32 bytes) or float32 (SIFT, 128 values).
    response : ndarray, (N,) float64
        Detector response of each keypoint.
    size : ndarray, (N,) float64
        Keypoint diameter in pixels (detector scale).
    image : ndarray, (H, W) float32
        The gray working image (0-255) the features were computed on.
    scale : float
        ``image`` width / frame width (1.0 when the frame was not downsampled).
    frame_shape : (int, int)
        ``(height, width)`` of the original frame.
    feature_key : tuple
        :attr:`MatchParams.feature_key` of the parameters used; cached features
        are only reused with parameters that agree on it.
    image_u8 : ndarray, (H, W) uint8
        ``image`` rounded to uint8 (what the detector saw, and what the
        subblock stage compares).
    contrast : ContrastNormalisation or None
        The spread of the frame's gray levels and the stretch applied to it
        (gain 1 when it was left as it was); None when not recorded.
    detector_threshold : float or None
        The detector threshold that gave these keypoints (ORB: FAST threshold
        in gray levels; SIFT: contrast threshold); lower than the parameters'
        when :func:`detect_adaptive` had to lower it.

    ``search_tables`` (the :class:`kfcore.matching.sad_tables.ImageTables` of ``image_u8``)
    and ``hamming_rows`` (the descriptors as the Hamming search reads them)
    are computed on first use and kept, so that every match against this
    frame shares them; they are not pickled.
    """

    keypoints: np.ndarray
    descriptors: np.ndarray
    response: np.ndarray
    size: np.ndarray
    image: np.ndarray
    scale: float
    frame_shape: tuple[int, int]
    feature_key: tuple
    image_u8: np.ndarray | None = None
    contrast: "ContrastNormalisation | None" = None
    detector_threshold: float | None = None

    def __post_init__(self):
        if self.image_u8 is None:
            object.__setattr__(self, "image_u8",
                               np.clip(np.rint(self.image), 0, 255).astype(np.uint8))

    def __len__(self) -> int:
        return int(self.keypoints.shape[0])

    @property
    def feature_type(self) -> str:
        return self.feature_key[0]

    @functools.cached_property
    def search_tables(self) -> ImageTables:
        """Tile sums of ``image_u8`` for the subblock search against this frame (kept)."""
        return ImageTables(self.image_u8)

    @functools.cached_property
    def hamming_rows(self) -> np.ndarray:
        """``descriptors`` (binary) widened with zero bytes for OpenCV's Hamming kernel (kept).

        ``cv::hal::normHamming`` counts the bits of whole vector registers and
        the bytes left over one at a time through a table; with AVX-512 a
        32-byte ORB descriptor is all left-over. Zero bytes appended to every
        descriptor of both frames add no differing bit: the distances, hence
        the neighbours and their ties, are the same at any width.
        """
        width = _hamming_row_bytes()
        d = self.descriptors
        if d.dtype != np.uint8 or d.ndim != 2 or d.shape[1] >= width:
            return d
        rows = np.zeros((d.shape[0], width), np.uint8)
        rows[:, :d.shape[1]] = d
        return rows

    def __getstate__(self):
        # the cached tables and rows are derived data: leave them out of pickles
        state = dict(self.__dict__)
        state.pop("search_tables", None)
        state.pop("hamming_rows", None)
        return state


@functools.lru_cache(maxsize=1)
def _hamming_row_bytes() -> int:
    """Descriptor width (bytes) at which OpenCV's Hamming distance runs vectorised.

    64 (one AVX-512 register) when OpenCV dispatches its AVX-512 code on this
    CPU (``*AVX512-SKX`` in :func:`cv2.getCPUFeaturesLine`), else 0 (no
    widening: 32-byte rows fill AVX2 registers as they are).
    """
    return 64 if "*AVX512-SKX" in cv2.getCPUFeaturesLine().split() else 0


@dataclass(frozen=True, eq=False)
class FeatureMatches:
    """Descriptor matches between two :class:`Features`.

    Attributes
    ----------
    pairs : ndarray, (M, 2) int64
        ``(index in A, index in B)``.
    distances : ndarray, (M,) float64
        Descriptor distance of each match (Hamming bits for ORB, L2 for SIFT).
    """

    pairs: np.ndarray
    distances: np.ndarray

    def __len__(self) -> int:
        return int(self.pairs.shape[0])

    def __iter__(self):
        """Unpack as ``pairs, distances = match_features(...)``."""
        return iter((self.pairs, self.distances))


@dataclass(frozen=True)
class ContrastNormalisation:
    """What :func:`normalise_contrast` found and did.

    Attributes
    ----------
    low, high : int
        The 1st and 99th percentiles of the working image's gray levels.
    spread : int
        ``high - low``.
    gain : float
        The stretch (1.0: the image was left as it was).
    blank : bool
        The spread was below ``MatchParams.blank_spread``: sensor noise only.
    """

    low: int
    high: int
    spread: int
    gain: float
    blank: bool = False

    @property
    def applied(self) -> bool:
        return self.gain != 1.0


def gray_spread(image_u8: np.ndarray) -> tuple[int, int]:
    """The 1st and 99th percentiles of a uint8 image (the lowest gray level reaching each share).

    Read off the histogram: exact, and fast on a working image.
    """
    img = np.asarray(image_u8)
    if img.dtype != np.uint8 or img.size == 0:
        raise ValueError(f"gray_spread needs a non-empty uint8 image, got {img.dtype} {img.shape}")
    cum = np.cumsum(np.bincount(img.ravel(), minlength=256))
    lo_q, hi_q = SPREAD_PERCENTILES
    low = int(np.searchsorted(cum, lo_q / 100.0 * img.size))
    high = int(np.searchsorted(cum, hi_q / 100.0 * img.size))
    return low, high


def normalise_contrast(work: np.ndarray, image_u8: np.ndarray, floor: float,
                       blank: float = 0.0
                       ) -> tuple[np.ndarray, np.ndarray, ContrastNormalisation]:
    """Stretch a dark or low-contrast working image to the spread ``floor``.

    Parameters
    ----------
    work : ndarray, (H, W) float32
        The working image, gray levels 0-255.
    image_u8 : ndarray, (H, W) uint8
        ``work`` rounded (its percentiles are read there).
    floor : float
        ``MatchParams.contrast_floor``; 0 leaves every image as it is.
    blank : float
        ``MatchParams.blank_spread``: an image whose spread is below this is
        blank (sensor noise only) and left as it is.

    Returns
    -------
    work, image_u8 : ndarray
        The inputs themselves (the same objects) when the spread ``high - low``
        of the 1st and 99th percentiles is at least ``floor``, or below
        ``blank``, or zero (a flat image has nothing to stretch); otherwise ``low + (work - low) * g``
        with ``g = floor / spread``, clipped to 0-255, and its rounding.
    ContrastNormalisation
        The percentiles, the spread and the gain ``g`` (1.0 when untouched).
    """
    low, high = gray_spread(image_u8)
    spread = high - low
    is_blank = spread < blank
    if floor <= 0 or spread >= floor or spread <= 0 or is_blank:
        return work, image_u8, ContrastNormalisation(low, high, spread, 1.0, is_blank)
    gain = float(floor) / spread
    out = (work - np.float32(low)) * np.float32(gain) + np.float32(low)
    np.clip(out, 0.0, 255.0, out=out)
    out = np.ascontiguousarray(out, dtype=np.float32)
    return out, np.clip(np.rint(out), 0, 255).astype(np.uint8), \
        ContrastNormalisation(low, high, spread, gain)


def _detector(params: MatchParams, threshold=None):
    if params.feature_type == "orb":
        return cv2.ORB_create(nfeatures=params.n_features,
                              fastThreshold=params.fast_threshold if threshold is None
                              else int(threshold))
    if threshold is None:
        return cv2.SIFT_create(nfeatures=params.n_features)
    return cv2.SIFT_create(nfeatures=params.n_features, contrastThreshold=float(threshold))


def _lower_thresholds(params: MatchParams) -> list:
    """The thresholds :func:`detect_adaptive` tries after the parameters' own."""
    if params.feature_type == "orb":
        out, t = [], params.fast_threshold
        while t > 1:
            t = max(1, t // 2)
            out.append(t)
        return out
    return [SIFT_CONTRAST_THRESHOLD / 2 ** k for k in range(1, SIFT_THRESHOLD_STEPS + 1)]


def detect_adaptive(img8: np.ndarray, params: MatchParams, *, lower: bool = True):
    """Keypoints and descriptors of a uint8 image, lowering the threshold when they are too few.

    The detector runs with the parameters' threshold first; when it finds
    fewer than ``min(params.min_keypoints, params.n_features)`` keypoints it
    runs again with each lower threshold of :func:`_lower_thresholds` until it
    finds that many. The run with the most keypoints is kept (the first on a
    tie, so a frame that reached the target at once is untouched). ``lower =
    False`` (a blank frame) runs the first threshold only.

    Returns
    -------
    keypoints : tuple of cv2.KeyPoint
    descriptors : ndarray or None
    threshold : float
        The threshold of the kept run.
    """
    first = float(params.fast_threshold) if params.feature_type == "orb" \
        else SIFT_CONTRAST_THRESHOLD
    kps, desc = _detector(params).detectAndCompute(img8, None)
    best = (kps, desc, first)
    target = min(params.min_keypoints, params.n_features)
    if len(kps) >= target or not lower:
        return best
    for t in _lower_thresholds(params):
        kps, desc = _detector(params, t).detectAndCompute(img8, None)
        if len(kps) > len(best[0]):
            best = (kps, desc, float(t))
        if len(kps) >= target:
            break
    return best


def compute_features(frame, params: MatchParams | None = None, *, name: str = "frame") -> Features:
    """Detect and describe the keypoints of one frame.

    Parameters
    ----------
    frame : array_like
        Gray or colour image, uint8 or float (see :mod:`kfcore.matching.images`).
    params : MatchParams, optional
        ``feature_type``, ``n_features``, ``fast_threshold``,
        ``working_width``, ``contrast_floor`` and ``min_keypoints`` are used.
        Defaults to ``MatchParams()``.
    name : str
        What to call the frame in error messages.

    Returns
    -------
    Features
        Possibly empty (a flat frame has no keypoints); never raises for that.

    Raises
    ------
    ValueError
        When the frame is not a valid image (see :func:`kfcore.matching.images.to_gray_float`).
    """
    params = MatchParams() if params is None else params
    gray = to_gray_float(frame, name=name)
    work = working_image(gray, params.working_width)
    img8 = np.clip(np.rint(work), 0, 255).astype(np.uint8)
    work, img8, contrast = normalise_contrast(work, img8, params.contrast_floor,
                                              params.blank_spread)
    kps, desc, threshold = detect_adaptive(img8, params, lower=not contrast.blank)
    n = len(kps)
    if n:
        keypoints = np.array([kp.pt for kp in kps], dtype=np.float64)
        response = np.array([kp.response for kp in kps], dtype=np.float64)
        size = np.array([kp.size for kp in kps], dtype=np.float64)
    else:
        keypoints = np.zeros((0, 2))
        response = np.zeros(0)
        size = np.zeros(0)
        desc = np.zeros((0, 32 if params.feature_type == "orb" else 128),
                        dtype=np.uint8 if params.feature_type == "orb" else np.float32)
    return Features(keypoints=keypoints, descriptors=desc, response=response, size=size,
                    image=work, scale=work.shape[1] / gray.shape[1],
                    frame_shape=(int(gray.shape[0]), int(gray.shape[1])),
                    feature_key=params.feature_key, image_u8=img8, contrast=contrast,
                    detector_threshold=threshold)


def _empty_matches() -> FeatureMatches:
    return FeatureMatches(np.zeros((0, 2), dtype=np.int64), np.zeros(0))


def match_features(features_a: Features, features_b: Features,
                   params: MatchParams | None = None) -> FeatureMatches:
    """Match descriptors of A to B by the ratio test or by cross-check.

    Parameters
    ----------
    features_a, features_b : Features
        Computed with the same feature type.
    params : MatchParams, optional
        ``matcher`` and ``ratio`` are used.

    Returns
    -------
    FeatureMatches
        Each keypoint of B is used at most once (for the ratio test, the
        duplicate with the larger distance is dropped). Empty when either side
        has too few keypoints.

    Raises
    ------
    ValueError
        When the two feature sets are of different types.
    """
    params = MatchParams() if params is None else params
    if features_a.feature_type != features_b.feature_type:
        raise ValueError(f"cannot match {features_a.feature_type} features of A with "
                         f"{features_b.feature_type} features of B")
    da, db = features_a.descriptors, features_b.descriptors
    if len(da) == 0 or len(db) == 0:
        return _empty_matches()
    norm = cv2.NORM_HAMMING if features_a.feature_type == "orb" else cv2.NORM_L2
    if params.matcher == "cross_check":
        found = cv2.BFMatcher(norm, crossCheck=True).match(da, db)
        if not found:
            return _empty_matches()
        arr = np.array([(m.queryIdx, m.trainIdx, m.distance) for m in found], dtype=np.float64)
        pairs, dist = arr[:, :2].astype(np.int64), arr[:, 2]
    else:
        if len(db) < 2:
            return _empty_matches()
        # the two nearest neighbours as arrays: cv2.batchDistance is the search that
        # BFMatcher.knnMatch runs (same neighbours, same ties) without the DMatch objects
        if norm == cv2.NORM_HAMMING:
            da, db = features_a.hamming_rows, features_b.hamming_rows
        dist2, nidx = cv2.batchDistance(da, db, cv2.CV_32S if norm == cv2.NORM_HAMMING
                                        else cv2.CV_32F, normType=norm, K=2)
        if dist2.dtype == np.int32:
            pairs, dist = _ratio_test_int(dist2, nidx, params.ratio, len(db))
        else:
            pairs, dist = _ratio_test(dist2, nidx, params.ratio)
    return FeatureMatches(pairs=pairs, distances=dist)


def _ratio_test(dist2, nidx, ratio):
    """Matches passing the ratio test, one A keypoint per B keypoint (the closest; ties:
    the first A keypoint), in the order of A."""
    good = nidx[:, 1] >= 0
    arr = np.column_stack([np.flatnonzero(good), nidx[good, 0], dist2[good, 0],
                           dist2[good, 1]]).astype(np.float64)
    keep = arr[:, 2] < ratio * arr[:, 3]
    arr = arr[keep]
    # one A keypoint per B keypoint: keep the closest
    order = np.lexsort((arr[:, 2], arr[:, 1]))
    arr = arr[order]
    first = np.ones(len(arr), dtype=bool)
    first[1:] = arr[1:, 1] != arr[:-1, 1]
    arr = arr[first]
    arr = arr[np.argsort(arr[:, 0], kind="stable")]
    return arr[:, :2].astype(np.int64), arr[:, 2]


def _ratio_test_int(dist2, nidx, ratio, n_b):
    """:func:`_ratio_test` for integer (Hamming) distances, without sorting.

    The closest A keypoint of each B keypoint (ties: the first) is the one with
    the smallest ``(distance, index in A)``, i.e. the smallest int64 key
    ``distance * 2**32 + index``; the matches keep the order of A.
    """
    ia = np.flatnonzero(nidx[:, 1] >= 0)
    d0, d1 = dist2[ia, 0], dist2[ia, 1]
    # the test in float64, as on the float64 table of the former version
    keep = d0.astype(np.float64) < ratio * d1.astype(np.float64)
    ia, ib, d0 = ia[keep], nidx[ia[keep], 0], d0[keep]
    if len(ia) and (int(ia.max()) >= 2**32 or int(d0.min()) < 0):
        return _ratio_test(dist2, nidx, ratio)           # not representable in the keys
    key = (d0.astype(np.int64) << 32) | ia
    best = np.full(n_b, np.iinfo(np.int64).max)
    np.minimum.at(best, ib, key)
    win = key == best[ib]
    pairs = np.column_stack([ia[win], ib[win]]).astype(np.int64)
    return pairs, d0[win].astype(np.float64)
