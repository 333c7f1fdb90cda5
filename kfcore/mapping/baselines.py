"""Two baselines, run on the same frames as the method (the paper's Table 1).

(a) :func:`every_k_map` -- keyframes every ``k`` frames, with the same number
    of keyframes as the method's map (``k ~ N / K``); consecutive keyframes
    linked by the same matching (:func:`kfcore.match`), global poses by the
    same SE(2) composition; localization with the method's
    :class:`kfcore.mapping.localize.Localizer`. It isolates what the similarity-driven
    choice of keyframes brings.
(b) :class:`FeatureOnlyLocalizer` -- feature-only matching, the way ORB-SLAM
    relocalizes: the frame's ORB descriptors are matched with every keyframe's
    (the same features and ratio test as the method), a partial affine motion
    is fitted by RANSAC (``cv2.estimateAffinePartial2D``), and the keyframe
    with the most RANSAC inliers wins; its rotation and translation (scale
    ignored) give the pose. No ceiling-point selection, no content similarity.
    It shows the "similar objects" failure the paper is about: identical lamps
    in two rooms give as many inliers in the wrong room.
"""

from __future__ import annotations

import math
import shlex
import sys

import cv2
import numpy as np

from kfcore.camera import Camera, compose, relative_pose_from_motion
from kfcore.keyframe_map import KeyframeMap, make_provenance
from kfcore.mapping.build import map_from_extraction
from kfcore.mapping.frames import as_gray_uint8, iter_indexed_frames, single_threaded_opencv
from kfcore.mapping.keyframes import KeyframeExtraction
from kfcore.mapping.pair_score import PairScore, score_pair
from kfcore.mapping.localize import FrameLocalization, params_of_map
from kfcore.matching.features import compute_features, match_features
from kfcore.matching.params import MatchParams

__all__ = ["every_k_indices", "every_k_map", "FeatureOnlyLocalizer", "DEFAULT_MIN_INLIERS"]

#: Fewest RANSAC inliers for a feature-only localization.
DEFAULT_MIN_INLIERS = 12


def every_k_indices(n_frames: int, n_keyframes: int) -> np.ndarray:
    """``n_keyframes`` frame positions evenly spaced over ``n_frames`` (the first is 0)."""
    for name, v in (("n_frames", n_frames), ("n_keyframes", n_keyframes)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    if n_keyframes > n_frames:
        raise ValueError(f"cannot pick {n_keyframes} keyframes from {n_frames} frames")
    return (np.arange(n_keyframes, dtype=np.int64) * n_frames) // n_keyframes


def every_k_map(source, camera: Camera, params=None, *, n_keyframes: int,
                n_frames: int | None = None, origin=(0.0, 0.0, 0.0),
                tqdm_bar: bool = False) -> KeyframeMap:
    """Baseline (a): a map with keyframes every ``k`` frames.

    Parameters
    ----------
    source
        The study frames (streamed once; see :func:`kfcore.mapping.keyframes.iter_indexed_frames`).
    camera : Camera
    params : kfcore.MatchParams, optional
    n_keyframes : int
        Keyframes wanted (the method's count).
    n_frames : int, optional
        Frames in the source (``len(source)`` by default).
    origin : (3,)
        Pose of the first keyframe.

    Returns
    -------
    KeyframeMap
        ``windows`` is empty; a link that does not match (``S = 0``) starts a
        new segment, anchored on the earlier keyframe it matches best (as in
        :func:`kfcore.mapping.build.map_from_extraction`, whose loop closures
        refine the poses too).
    """
    params = MatchParams() if params is None else params
    if n_frames is None:
        try:
            n_frames = len(source)
        except TypeError:
            raise ValueError("every_k_map needs n_frames for a source of unknown length") from None
    wanted = every_k_indices(int(n_frames), int(n_keyframes))
    wanted_set = set(wanted.tolist())
    frame_indices, images = [], []
    for pos, (idx, img) in enumerate(iter_indexed_frames(source)):
        if pos in wanted_set:
            img = as_gray_uint8(img, name=f"frame {idx}")
            camera.check_frame_size(img.shape[1], img.shape[0], name=f"frame {idx}")
            frame_indices.append(idx)
            images.append(img)
    if not images:
        raise ValueError("the frame source is empty")
    links: list[PairScore | None] = []
    segments = [0]
    with single_threaded_opencv():
        feats = [compute_features(img, params) for img in images]
        for n in range(1, len(images)):
            s = score_pair(images[n - 1], feats[n - 1], images[n], feats[n], camera, params,
                           frame_index=frame_indices[n])
            if s.similarity > 0 and s.relative_pose is not None:
                links.append(s)
                segments.append(segments[-1])
            else:
                links.append(None)
                segments.append(segments[-1] + 1)
    ext = KeyframeExtraction(frame_indices=np.array(frame_indices, np.int64),
                             images=np.stack(images), segments=np.array(segments, np.int32),
                             windows=[], scores=[], links=links, frames_read=int(n_frames),
                             cancelled=False, window=1, ratio=1.0)
    prov = make_provenance(getattr(source, "path", None), source_sha256=None,
                           command=" ".join(shlex.quote(a) for a in sys.argv),
                           baseline="every-k keyframes")
    with single_threaded_opencv():
        kmap = map_from_extraction(ext, camera, params, origin=origin, provenance=prov)
    k = int(round(n_frames / n_keyframes))
    kmap.params = {"match": params.to_dict(), "pose_graph": kmap.params["pose_graph"],
                   "baseline": {"name": "every_k", "k": k, "n_keyframes": int(n_keyframes),
                                "n_frames": int(n_frames)}}
    return kmap.validate()


class FeatureOnlyLocalizer:
    """Baseline (b): the keyframe with the most ORB RANSAC inliers wins.

    Parameters
    ----------
    kmap : KeyframeMap
        The keyframes to choose from (the method's map, for a fair comparison).
    params : kfcore.MatchParams, optional
        Feature settings and ratio test (default: the map's).
    min_inliers : int
        Fewer inliers than this: not localized. Stored as ``min_similarity``
        (the "similarity" of this baseline is the inlier count).
    ransac_threshold_px : float
        RANSAC reprojection threshold, pixels.
    """

    def __init__(self, kmap: KeyframeMap, params=None, *, min_inliers: int = DEFAULT_MIN_INLIERS,
                 ransac_threshold_px: float = 3.0):
        if not isinstance(kmap, KeyframeMap):
            raise ValueError(f"FeatureOnlyLocalizer needs a KeyframeMap, got {type(kmap).__name__}")
        if isinstance(min_inliers, bool) or not isinstance(min_inliers, (int, np.integer)) \
                or min_inliers < 3:
            raise ValueError(f"min_inliers must be an integer >= 3, got {min_inliers!r}")
        if not (isinstance(ransac_threshold_px, (int, float)) and ransac_threshold_px > 0):
            raise ValueError(f"ransac_threshold_px must be > 0, got {ransac_threshold_px!r}")
        self.kmap = kmap
        self.camera = kmap.camera
        self.params = params_of_map(kmap) if params is None else params
        self.min_similarity = float(min_inliers)
        sx, sy = self.camera.pixels_per_metre
        self.ransac_threshold_m = float(ransac_threshold_px) * 2.0 / (sx + sy)
        with single_threaded_opencv():
            self.features = [compute_features(img, self.params) for img in kmap.images]
        self.shortlist = None

    def check_frame(self, image, *, name: str = "frame") -> np.ndarray:
        img = as_gray_uint8(image, name=name)
        self.camera.check_frame_size(img.shape[1], img.shape[0], name=name,
                                     whose="the map's camera")
        return img

    def _metres(self, feats, idx) -> np.ndarray:
        px = feats.keypoints[idx] / feats.scale
        return self.camera.pixels_to_metres(px).astype(np.float32)

    def inliers(self, fa, fb):
        """``(n_inliers, relative_pose or None)`` of a keyframe's and a frame's features."""
        if len(fa) < 3 or len(fb) < 3:
            return 0, None
        m = match_features(fa, fb, self.params)
        if len(m) < 3:
            return 0, None
        qa = self._metres(fa, m.pairs[:, 0])
        qb = self._metres(fb, m.pairs[:, 1])
        cv2.setRNGSeed(0)
        M, mask = cv2.estimateAffinePartial2D(qa, qb, method=cv2.RANSAC,
                                              ransacReprojThreshold=self.ransac_threshold_m,
                                              maxIters=2000, confidence=0.99)
        if M is None or mask is None:
            return 0, None
        n = int(mask.sum())
        alpha = math.atan2(M[1, 0], M[0, 0])
        rel = relative_pose_from_motion(alpha, M[:, 2])
        return n, rel

    def localize(self, image, *, frame_index: int = 0, features=None, **_ignored
                 ) -> FrameLocalization:
        """Localize one frame by the most RANSAC inliers (``similarities`` = inlier counts)."""
        with single_threaded_opencv():
            img = self.check_frame(image, name=f"frame {frame_index}")
            fb = compute_features(img, self.params) if features is None else features
            k = len(self.kmap)
            counts = np.zeros(k)
            rels = [None] * k
            for i in range(k):
                counts[i], rels[i] = self.inliers(self.features[i], fb)
        best = int(np.argmax(counts))
        n = float(counts[best])
        ok = n >= self.min_similarity and rels[best] is not None
        return FrameLocalization(
            frame_index=int(frame_index), localized=bool(ok),
            pose=compose(self.kmap.poses[best], rels[best]) if ok else None,
            keyframe=best if n > 0 else None, similarity=n,
            relative_pose=rels[best], similarities=counts, compared=np.arange(k),
            reason=None if ok else f"{int(n)} RANSAC inliers (fewer than {int(self.min_similarity)})")
