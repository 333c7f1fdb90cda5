"""The global keyframe map (eq. 24) and its ceiling mosaic (Fig. 17).

Consecutive keyframes of a segment are linked by their match: the relative
pose of keyframe ``n + 1`` in keyframe ``n``'s body frame, in metres, from
their ceiling points (:func:`kfcore.match`). Global poses are SE(2)
compositions (:func:`kfcore.camera.compose`: the relative translation is
rotated by the *global* heading of keyframe ``n``, the reading of eq. 24 that
reproduces simulated ground truth). Every link keeps its quality: ceiling
points used, fit residual (pixels) and similarity ``S``.

The map's first keyframe sits at ``origin`` (``(0, 0, 0)`` unless given, e.g.
the robot's known starting pose). A break starts a new segment; its first
keyframe is anchored, when possible, by matching it with every earlier
keyframe (the best ``S > 0`` gives its pose, like a relocalization); when
nothing matches it is placed at the pose of the previous keyframe and the map's
provenance says so (``segment_anchors``): poses of such a segment are then in
a frame of their own.

:func:`build_map` ties extraction, links, poses and provenance together and
returns a :class:`kfcore.keyframe_map.KeyframeMap`. :func:`make_mosaic`
draws the keyframes at their global poses into one image.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import shlex
import sys
from typing import Callable

import cv2
import numpy as np

from kfcore.camera import Camera, compose, relative, rotation, wrap_angle
from kfcore.keyframe_map import KeyframeMap, MapLink, make_provenance
from kfcore.mapping.keyframes import Cancelled, KeyframeExtraction, extract_keyframes

__all__ = [
    "links_from_extraction",
    "chain_poses",
    "map_from_extraction",
    "build_map",
    "Mosaic",
    "make_mosaic",
    "keyframe_footprints",
    "map_params",
    "frame_coverage",
    "refine_poses",
    "PoseGraphResult",
]


def _check_pose(pose, what: str) -> np.ndarray:
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise ValueError(f"{what} must be 3 finite numbers (x m, y m, heading rad), got {pose!r}")
    return p


def links_from_extraction(extraction: KeyframeExtraction) -> list[MapLink]:
    """One :class:`MapLink` per pair of consecutive keyframes of the same segment."""
    links = []
    for n, score in enumerate(extraction.links):
        if score is None:
            continue
        if score.relative_pose is None:   # cannot happen: a chosen frame has S > 0
            raise ValueError(f"keyframe {n + 1} was chosen without a rigid fit to keyframe {n}")
        links.append(MapLink(src=n, dst=n + 1, relative_pose=score.relative_pose,
                             n_points=score.n_points,
                             residual_px=score.residual_px if math.isfinite(score.residual_px)
                             else 0.0,
                             similarity=score.similarity))
    return links


def chain_poses(n_keyframes: int, links: list[MapLink], segments, *, origin=(0.0, 0.0, 0.0),
                anchors: dict[int, np.ndarray] | None = None) -> np.ndarray:
    """Global poses by SE(2) composition along the links.

    Parameters
    ----------
    n_keyframes : int
    links : list of MapLink
        Links ``n -> n + 1`` (other links are ignored).
    segments : array_like, (K,)
        Segment of each keyframe.
    origin : (3,)
        Pose of keyframe 0.
    anchors : dict, optional
        Pose of the first keyframe of each later segment (keyframe index ->
        pose); a segment start without an anchor gets the previous keyframe's pose.

    Returns
    -------
    numpy.ndarray, (K, 3)
    """
    segments = np.asarray(segments)
    by_dst = {l.dst: l for l in links if l.dst == l.src + 1}
    poses = np.zeros((n_keyframes, 3))
    if n_keyframes == 0:
        return poses
    poses[0] = _check_pose(origin, "origin")
    anchors = anchors or {}
    for n in range(1, n_keyframes):
        if segments[n] == segments[n - 1] and n in by_dst:
            poses[n] = compose(poses[n - 1], by_dst[n].relative_pose)
        elif n in anchors:
            poses[n] = _check_pose(anchors[n], f"anchor of keyframe {n}")
        else:
            poses[n] = poses[n - 1]
    return poses


def _anchor_segments(extraction: KeyframeExtraction, camera, params, links, origin):
    """Anchor each later segment on the earlier keyframe it matches best."""
    from kfcore.matching.features import compute_features
    from kfcore.matching.match import match

    seg = extraction.segments
    starts = [n for n in range(1, len(seg)) if seg[n] != seg[n - 1]]
    anchors, records = {}, []
    if not starts:
        return anchors, records
    feats = {}

    def f(n):
        if n not in feats:
            feats[n] = compute_features(extraction.images[n], params)
        return feats[n]

    for n in starts:
        poses = chain_poses(n, links, seg[:n], origin=origin, anchors=anchors)
        best, best_s, best_rel = None, 0.0, None
        for m in range(n):
            res = match(extraction.images[m], extraction.images[n], camera, params,
                        features_a=f(m), features_b=f(n))
            if res.relative_pose is not None and res.similarity > best_s:
                best, best_s, best_rel = m, float(res.similarity), np.asarray(res.relative_pose)
        if best is not None:
            anchors[n] = compose(poses[best], best_rel)
            records.append({"segment": int(seg[n]), "keyframe": int(n), "anchored_to": int(best),
                            "similarity": best_s})
        else:
            records.append({"segment": int(seg[n]), "keyframe": int(n), "anchored_to": None,
                            "similarity": 0.0,
                            "note": "no earlier keyframe matches: placed at the previous "
                                    "keyframe's pose, this segment's poses are in a frame "
                                    "of their own"})
    return anchors, records


@dataclass
class PoseGraphResult:
    """What :func:`refine_poses` did.

    Attributes
    ----------
    poses : numpy.ndarray, (K, 3)
        Refined global poses.
    extra_links : list of MapLink
        Accepted links between non-consecutive keyframes (loop closures).
    n_candidates : int
        Keyframe pairs compared.
    n_rejected : int
        Matches rejected (too dissimilar, too few points, or inconsistent with
        the chained poses beyond the gates).
    cost_before, cost_after : float
        Weighted squared residual of all links before and after.
    """

    poses: np.ndarray
    extra_links: list
    n_candidates: int
    n_rejected: int
    cost_before: float
    cost_after: float


def _residuals(flat, fixed0, edges, meas, w_xy, w_h):
    poses = np.vstack([fixed0, flat.reshape(-1, 3)])
    pi, pj = poses[edges[:, 0]], poses[edges[:, 1]]
    c, s = np.cos(pi[:, 2]), np.sin(pi[:, 2])
    dx, dy = pj[:, 0] - pi[:, 0], pj[:, 1] - pi[:, 1]
    rx = c * dx + s * dy - meas[:, 0]
    ry = -s * dx + c * dy - meas[:, 1]
    rh = (pj[:, 2] - pi[:, 2] - meas[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return np.concatenate([rx * w_xy, ry * w_xy, rh * w_h])


_PAIR_STATE = None


def _match_one(pair):
    from kfcore.matching.match import match

    images, feats, camera, params = _PAIR_STATE
    i, j = pair
    res = match(images[i], images[j], camera, params, features_a=feats[i], features_b=feats[j])
    if res.relative_pose is None or res.fit is None:
        return None
    return (float(res.similarity), int(res.fit.n_points), float(res.fit.residual_px),
            np.asarray(res.relative_pose, dtype=np.float64))


def _pool_init_pairs():  # pragma: no cover - child process
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cv2.setNumThreads(1)


def _match_pairs(images, feats, camera, params, pairs, *, workers: int = 1):
    """``match`` summaries of keyframe pairs, serially or on forked processes."""
    global _PAIR_STATE
    import multiprocessing as mp

    _PAIR_STATE = (images, feats, camera, params)
    try:
        if workers <= 1 or len(pairs) < 8:
            return [_match_one(p) for p in pairs]
        with mp.get_context("fork").Pool(workers, initializer=_pool_init_pairs) as pool:
            return pool.map(_match_one, pairs, chunksize=8)
    finally:
        _PAIR_STATE = None


def refine_poses(images, camera: Camera, params, poses, links, segments, *,
                 max_distance_m: float | None = None, max_candidates: int = 6,
                 gate_m: float = 1.0, gate_deg: float = 15.0, min_points: int = 12,
                 min_similarity_share: float = 0.25, sigma_m: float = 0.02,
                 sigma_deg: float = 0.5, features=None, workers: int = 1) -> PoseGraphResult:
    """Loop closures and a least-squares SE(2) pose graph over the keyframes.

    Chaining consecutive links (eq. 24) accumulates every link's error; a
    robot that sweeps a room or comes back along a corridor sees again what
    earlier keyframes saw. Each keyframe is therefore also matched with up to
    ``max_candidates`` earlier, non-consecutive keyframes of its segment whose
    chained positions are within ``max_distance_m``; a match is accepted as an
    extra link when its similarity is at least ``min_similarity_share`` of the
    median similarity of the consecutive links, it has ``min_points`` ceiling
    points, and it agrees with the chained poses within ``gate_m`` /
    ``gate_deg`` (identical lamps in two rooms cannot close a false loop).
    All links then constrain the poses in a robust (Huber) least-squares fit,
    keyframe 0 fixed, each link weighted by ``sigma_m`` and ``sigma_deg``.
    The candidate matches run on ``workers`` forked processes (same result).

    Returns
    -------
    PoseGraphResult
    """
    from scipy.optimize import least_squares

    from kfcore.matching.features import compute_features
    from kfcore.matching.match import match

    poses = np.asarray(poses, dtype=np.float64).copy()
    segments = np.asarray(segments)
    k = len(poses)
    if max_distance_m is None:
        # half the ceiling footprint's smaller side: such keyframes overlap a lot
        sx, sy = camera.pixels_per_metre
        max_distance_m = 0.5 * min(camera.width / sx, camera.height / sy)
    base = [l for l in links if l.dst == l.src + 1]
    if k < 3 or not base:
        return PoseGraphResult(poses, [], 0, 0, 0.0, 0.0)
    med_s = float(np.median([l.similarity for l in base]))
    feats = features if features is not None else {}

    def f(n):
        if n not in feats:
            feats[n] = compute_features(images[n], params)
        return feats[n]

    pairs = []
    for j in range(2, k):
        same = np.flatnonzero((segments[:j - 1] == segments[j]))
        if same.size == 0:
            continue
        d = np.hypot(*(poses[same, :2] - poses[j, :2]).T)
        near = same[d <= max_distance_m]
        near = near[np.argsort(d[d <= max_distance_m], kind="stable")][:max_candidates]
        pairs += [(i, j) for i in sorted(near.tolist())]
    for n in sorted({n for pair in pairs for n in pair}):
        f(n)
    outcomes = _match_pairs(images, feats, camera, params, pairs, workers=workers)
    extra, n_rej = [], 0
    for (i, j), out in zip(pairs, outcomes):
        if out is None:
            n_rej += 1
            continue
        sim_, n_points, residual, rel = out
        pred = relative(poses[i], poses[j])
        dpos = float(np.hypot(*(rel[:2] - pred[:2])))
        dang = abs(math.degrees(float(wrap_angle(rel[2] - pred[2]))))
        if (sim_ < min_similarity_share * med_s or n_points < min_points
                or dpos > gate_m or dang > gate_deg):
            n_rej += 1
            continue
        extra.append(MapLink(src=i, dst=j, relative_pose=rel, n_points=n_points,
                             residual_px=residual, similarity=sim_))
    n_cand = len(pairs)
    all_links = base + extra
    edges = np.array([[l.src, l.dst] for l in all_links], dtype=np.int64)
    meas = np.array([l.relative_pose for l in all_links], dtype=np.float64)
    w_xy, w_h = 1.0 / sigma_m, 1.0 / math.radians(sigma_deg)
    x0 = poses[1:].reshape(-1)
    r0 = _residuals(x0, poses[:1], edges, meas, w_xy, w_h)
    if not extra:
        return PoseGraphResult(poses, [], n_cand, n_rej, float(r0 @ r0), float(r0 @ r0))
    # sparsity: each residual depends on the two poses of its link
    from scipy.sparse import lil_matrix

    m = len(edges)
    sparsity = lil_matrix((3 * m, 3 * (k - 1)), dtype=np.int8)
    for e, (a, b) in enumerate(edges):
        for node in (a, b):
            if node > 0:
                cols = slice(3 * (node - 1), 3 * node)
                for block in range(3):
                    sparsity[block * m + e, cols] = 1
    sol = least_squares(_residuals, x0, args=(poses[:1], edges, meas, w_xy, w_h),
                        jac_sparsity=sparsity, loss="huber", f_scale=3.0, x_scale="jac",
                        max_nfev=200)
    out = np.vstack([poses[:1], sol.x.reshape(-1, 3)])
    out[:, 2] = wrap_angle(out[:, 2])
    r1 = _residuals(sol.x, poses[:1], edges, meas, w_xy, w_h)
    return PoseGraphResult(out, extra, n_cand, n_rej, float(r0 @ r0), float(r1 @ r1))


def map_params(params, *, window: int, ratio: float, extra: dict | None = None) -> dict:
    """The JSON parameters a map records: matching + keyframe rule (+ extra)."""
    out = {"match": params.to_dict(), "keyframes": {"window": int(window), "ratio": float(ratio)}}
    if extra:
        out.update(extra)
    return out


def map_from_extraction(extraction: KeyframeExtraction, camera: Camera, params, *,
                        origin=(0.0, 0.0, 0.0), provenance: dict | None = None,
                        anchor_segments: bool = True, loop_closure: bool = True,
                        workers: int = 1) -> KeyframeMap:
    """Links, global poses and the :class:`KeyframeMap` of an extraction result.

    With ``loop_closure`` (default) the chained poses are refined by
    :func:`refine_poses` and the accepted extra links are added to the map's
    links (``dst != src + 1``); the provenance records the pose-graph figures
    under ``pose_graph``.
    """
    from kfcore.matching.params import MatchParams

    params = MatchParams() if params is None else params
    origin = _check_pose(origin, "origin")
    if len(extraction) == 0:
        raise ValueError("keyframe extraction found no keyframes")
    links = links_from_extraction(extraction)
    anchors, records = ({}, [])
    if anchor_segments:
        anchors, records = _anchor_segments(extraction, camera, params, links, origin)
    poses = chain_poses(len(extraction), links, extraction.segments, origin=origin,
                        anchors=anchors)
    prov = dict(provenance or {})
    if loop_closure and len(extraction) >= 3:
        from kfcore.mapping.keyframes import single_threaded_opencv

        with single_threaded_opencv():
            graph = refine_poses(extraction.images, camera, params, poses, links,
                                 extraction.segments, workers=workers)
        poses = graph.poses
        links = links + graph.extra_links
        prov["pose_graph"] = {"extra_links": len(graph.extra_links),
                              "candidates": graph.n_candidates, "rejected": graph.n_rejected,
                              "cost_before": graph.cost_before, "cost_after": graph.cost_after}
    prov.setdefault("frames_read", int(extraction.frames_read))
    prov["origin"] = [float(v) for v in origin]
    prov["segment_anchors"] = records
    kmap = KeyframeMap(camera=camera, images=extraction.images,
                       frame_indices=extraction.frame_indices, poses=poses,
                       segments=extraction.segments, links=links, windows=extraction.windows,
                       params=map_params(params, window=extraction.window,
                                         ratio=extraction.ratio),
                       provenance=prov)
    return kmap.validate()


def build_map(source, camera: Camera, params=None, *, window: int = 50, ratio: float = 0.5,
              workers: int = 1, origin=(0.0, 0.0, 0.0),
              progress: Callable[[int, int | None], None] | None = None, cancel=None,
              tqdm_bar: bool = False, source_path=None, command: str | None = None,
              loop_closure: bool = True) -> KeyframeMap:
    """Build a keyframe map from a study video or image folder.

    Parameters
    ----------
    source
        A :class:`kfcore.io.frame_source.FrameSource` (or anything
        :func:`kfcore.mapping.keyframes.iter_windows` accepts). Streamed once.
    camera : Camera
        The camera of the frames.
    params : kfcore.MatchParams, optional
    window, ratio, workers
        The keyframe rule's ``W`` and ratio, and processes for the similarities.
    origin : (3,)
        Pose of the first keyframe (x m, y m, heading rad).
    progress, cancel, tqdm_bar
        As in :func:`kfcore.mapping.keyframes.extract_keyframes`.
    source_path : path, optional
        Recorded in the provenance; defaults to ``source.path`` when present.
    command : str, optional
        Recorded in the provenance; defaults to this process's command line.
    loop_closure : bool
        Refine the chained poses with loop closures (:func:`refine_poses`).

    Returns
    -------
    KeyframeMap
        Validated; its provenance records source path and sha256 (when the
        source can hash itself), software version, creation time and command.

    Raises
    ------
    Cancelled
        When ``cancel`` was set before the extraction finished (nothing is built).
    ValueError
        For bad input (empty source, frames of another size than the camera...).
    """
    from kfcore.matching.params import MatchParams

    params = MatchParams() if params is None else params
    origin = _check_pose(origin, "origin")
    extraction = extract_keyframes(source, camera, params, window=window, ratio=ratio,
                                   workers=workers, progress=progress, cancel=cancel,
                                   tqdm_bar=tqdm_bar)
    if extraction.cancelled:
        raise Cancelled(f"map building cancelled after {extraction.frames_read} frames")
    if source_path is None:
        source_path = getattr(source, "path", None)
    sha = None
    if hasattr(source, "sha256"):
        try:
            sha = source.sha256()
        except (OSError, ValueError):
            sha = None
    if command is None:
        command = " ".join(shlex.quote(a) for a in sys.argv)
    prov = make_provenance(source_path, source_sha256=sha, command=command)
    return map_from_extraction(extraction, camera, params, origin=origin, provenance=prov,
                               loop_closure=loop_closure, workers=workers)


# ----------------------------------------------------------------------------- mosaic
def _image_to_world_matrix(camera: Camera, pose) -> np.ndarray:
    """3x3 homogeneous map from keyframe pixels (u, v) to world metres (x, y)."""
    sx, sy = camera.pixels_per_metre
    to_body = np.array([[1.0 / sx, 0.0, -camera.cx / sx],
                        [0.0, 1.0 / sy, -camera.cy / sy],
                        [0.0, 0.0, 1.0]])
    x, y, h = (float(v) for v in pose)
    to_world = np.eye(3)
    to_world[:2, :2] = rotation(h)
    to_world[:2, 2] = (x, y)
    return to_world @ to_body


def keyframe_footprints(kmap: KeyframeMap) -> np.ndarray:
    """World corners (K, 4, 2) of each keyframe's ceiling view (metres)."""
    cam = kmap.camera
    corners = np.array([[-0.5, -0.5, 1], [cam.width - 0.5, -0.5, 1],
                        [cam.width - 0.5, cam.height - 0.5, 1], [-0.5, cam.height - 0.5, 1]]).T
    return np.stack([(_image_to_world_matrix(cam, p) @ corners)[:2].T for p in kmap.poses])


@dataclass
class Mosaic:
    """Keyframes drawn at their global poses into one image (the paper's Fig. 17).

    Geometry (documented scale and origin)
    --------------------------------------
    The mosaic is the ceiling as seen on the floor plan: world ``+x`` points to
    the right (columns), world ``+y`` points up (rows decrease). Pixel
    ``(col, row)`` (centre of the pixel, 0-based) is the world point ::

        x = x_min + col * metres_per_pixel
        y = y_max - row * metres_per_pixel

    so ``extent = (x_min - m/2, x_max + m/2, y_min - m/2, y_max + m/2)`` places
    the image in a matplotlib plot with ``origin="upper"`` in world metres.

    Attributes
    ----------
    image : numpy.ndarray, (H, W) uint8
        The mosaic (0 where no keyframe sees the ceiling).
    coverage : numpy.ndarray, (H, W) bool
        Pixels some keyframe covers.
    owner : numpy.ndarray, (H, W) int32
        Keyframe that gave each pixel (-1 where none): the one seeing it
        closest to its image centre (least wall distortion).
    metres_per_pixel : float
    x_min, y_max : float
        World coordinates of the centre of pixel (0, 0).
    keyframes : numpy.ndarray
        Indices of the keyframes drawn.
    """

    image: np.ndarray
    coverage: np.ndarray
    owner: np.ndarray
    metres_per_pixel: float
    x_min: float
    y_max: float
    keyframes: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.image.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(left, right, bottom, top)`` in metres for ``imshow(..., origin="upper")``."""
        m = self.metres_per_pixel
        h, w = self.image.shape
        return (self.x_min - m / 2, self.x_min + (w - 0.5) * m,
                self.y_max - (h - 0.5) * m, self.y_max + m / 2)

    def world_to_pixel(self, xy) -> np.ndarray:
        """World metres ``(..., 2)`` to mosaic pixels ``(col, row)``."""
        xy = np.asarray(xy, dtype=np.float64)
        m = self.metres_per_pixel
        return np.stack([(xy[..., 0] - self.x_min) / m, (self.y_max - xy[..., 1]) / m], axis=-1)

    def pixel_to_world(self, cr) -> np.ndarray:
        """Mosaic pixels ``(col, row)`` ``(..., 2)`` to world metres."""
        cr = np.asarray(cr, dtype=np.float64)
        m = self.metres_per_pixel
        return np.stack([self.x_min + cr[..., 0] * m, self.y_max - cr[..., 1] * m], axis=-1)

    @property
    def world_to_pixel_matrix(self) -> np.ndarray:
        """2x3 affine matrix: ``[col, row] = M @ [x, y, 1]``."""
        m = self.metres_per_pixel
        return np.array([[1.0 / m, 0.0, -self.x_min / m], [0.0, -1.0 / m, self.y_max / m]])


def make_mosaic(kmap: KeyframeMap, *, metres_per_pixel: float | None = None,
                max_side: int = 4000, segments=None, margin_m: float = 0.2) -> Mosaic:
    """Draw the keyframes of a map at their global poses into one image.

    Parameters
    ----------
    kmap : KeyframeMap
    metres_per_pixel : float, optional
        Mosaic scale. Defaults to the keyframes' own ceiling resolution,
        ``1 / s`` with ``s = f / (dx * T_z)`` (the mean of the two axes), raised
        if needed so that neither side exceeds ``max_side`` pixels.
    max_side : int
        Largest mosaic side, pixels.
    segments : iterable of int, optional
        Segments to draw (default: all; segments of their own frame overlap).
    margin_m : float
        Empty border around the keyframes, metres.

    Returns
    -------
    Mosaic
        The image, the coverage and owner maps, and the world <-> pixel transform.
    """
    if not isinstance(kmap, KeyframeMap):
        raise ValueError(f"make_mosaic needs a KeyframeMap, got {type(kmap).__name__}")
    cam = kmap.camera
    sel = np.arange(len(kmap))
    if segments is not None:
        sel = sel[np.isin(kmap.segments, list(segments))]
        if sel.size == 0:
            raise ValueError(f"the map has no keyframes in segments {list(segments)}")
    if metres_per_pixel is None:
        sx, sy = cam.pixels_per_metre
        metres_per_pixel = 2.0 / (sx + sy)
    if not (isinstance(metres_per_pixel, (int, float)) and math.isfinite(metres_per_pixel)
            and metres_per_pixel > 0):
        raise ValueError(f"metres_per_pixel must be a positive number, got {metres_per_pixel!r}")
    corners = keyframe_footprints(kmap)[sel].reshape(-1, 2)
    lo = corners.min(0) - margin_m
    hi = corners.max(0) + margin_m
    span = hi - lo
    if isinstance(max_side, bool) or not isinstance(max_side, (int, np.integer)) or max_side < 2:
        raise ValueError(f"max_side must be an integer >= 2, got {max_side!r}")
    m = float(max(metres_per_pixel, span.max() / (max_side - 1)))
    w = int(math.ceil(span[0] / m - 1e-9)) + 1
    h = int(math.ceil(span[1] / m - 1e-9)) + 1
    mosaic = Mosaic(image=np.zeros((h, w), np.uint8), coverage=np.zeros((h, w), bool),
                    owner=np.full((h, w), -1, np.int32), metres_per_pixel=m,
                    x_min=float(lo[0]), y_max=float(hi[1]), keyframes=sel)
    # Weight of a keyframe pixel: 1 at the principal point, falling towards the
    # border (walls and furniture are seen there, distorted).
    vv, uu = np.mgrid[0:cam.height, 0:cam.width].astype(np.float32)
    ru = (uu - cam.cx) / (cam.width / 2.0)
    rv = (vv - cam.cy) / (cam.height / 2.0)
    weight = (1.0 - np.maximum(np.abs(ru), np.abs(rv)) * 0.999).astype(np.float32) + 1e-3
    best = np.zeros((h, w), np.float32)
    w2p = np.vstack([mosaic.world_to_pixel_matrix, [0, 0, 1]])
    for k in sel:
        M = (w2p @ _image_to_world_matrix(cam, kmap.poses[k]))[:2]
        # the image replicates its border (no dark seams); the weight is 0 exactly
        # outside the keyframe (nearest neighbour), so coverage is the footprint
        img = cv2.warpAffine(kmap.images[k], M, (w, h), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REPLICATE)
        wk = cv2.warpAffine(weight, M, (w, h), flags=cv2.INTER_NEAREST,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        better = wk > best
        mosaic.image[better] = img[better]
        mosaic.owner[better] = k
        best[better] = wk[better]
    mosaic.coverage[:] = mosaic.owner >= 0
    return mosaic


def frame_coverage(kmap: KeyframeMap, n_frames: int | None = None) -> np.ndarray:
    """Which study frames overlap some keyframe, from the extraction windows.

    A frame is covered when it is a keyframe or when some window compared it
    with a keyframe and found ``S > 0`` (a rigid alignment and matched
    blocks: a real overlap). Every frame after keyframe ``n`` and up to
    keyframe ``n + 1`` lies in window ``n``, so this checks them all.

    Parameters
    ----------
    kmap : KeyframeMap
    n_frames : int, optional
        Study frames (default: the provenance's ``frames_read``).

    Returns
    -------
    numpy.ndarray, (n_frames,) bool
    """
    if n_frames is None:
        n_frames = int(kmap.provenance.get("frames_read", 0))
    covered = np.zeros(int(n_frames), bool)
    fi = kmap.frame_indices[kmap.frame_indices < n_frames]
    covered[fi] = True
    for w in kmap.windows:
        idx = w.frame_indices[(w.similarity > 0) & (w.frame_indices < n_frames)]
        covered[idx] = True
    return covered
