"""The ceiling mosaic of a keyframe map (the paper's Fig. 17) and the map's coverage.

:func:`make_mosaic` draws the keyframes at their global poses into one image
(:class:`Mosaic`, with its documented world <-> pixel transform);
:func:`keyframe_footprints` gives each keyframe's ceiling view on the floor
plan; :func:`frame_coverage` says which study frames overlap some keyframe.

An honest mosaic (issue 10): the poses of a segment that was never anchored to
the map (:mod:`kfcore.mapping.chain`) are in a frame of their own, so drawing
it with the others puts it on top of them at a meaningless place. The keyframes
fall into *pose frames* (:func:`pose_frames`): the map's frame (the first
segment and every segment anchored to it) and one frame per unanchored
segment. :func:`make_mosaic` draws one pose frame only, by default the map's,
and says in :attr:`Mosaic.left_out` which segments it left out.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import cv2
import numpy as np

from kfcore.camera import Camera, rotation
from kfcore.keyframe_map import KeyframeMap
from kfcore.mapping.health import map_health

__all__ = ["Mosaic", "make_mosaic", "keyframe_footprints", "frame_coverage", "pose_frames",
           "frame_of_segment", "MOSAIC_MEMORY_BUDGET", "MOSAIC_BYTES_PER_PIXEL"]

#: Largest memory :func:`make_mosaic` may take, bytes (1 GiB: a 8192 x 8192 mosaic).
MOSAIC_MEMORY_BUDGET = 1 << 30
#: Memory per mosaic pixel while drawing: image (1), coverage (1), owner (4), best weight (4),
#: and one keyframe's warped image (1), weight (4) and comparison (1), bytes.
MOSAIC_BYTES_PER_PIXEL = 16


def _gib(n_bytes: float) -> str:
    return f"{n_bytes / (1 << 30):.1f} GiB" if n_bytes >= (1 << 30) else \
        f"{n_bytes / (1 << 20):.0f} MiB"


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


def pose_frames(kmap: KeyframeMap) -> list[tuple[int, ...]]:
    """The segments of a map grouped by the frame their poses are in.

    Returns
    -------
    list of tuple of int
        First the map's frame: the first segment and every segment anchored
        to it (:func:`kfcore.mapping.health.map_health`); then one tuple per
        unanchored segment, in segment order.
    """
    if not isinstance(kmap, KeyframeMap):
        raise ValueError(f"pose_frames needs a KeyframeMap, got {type(kmap).__name__}")
    segs = map_health(kmap).segments
    main = tuple(int(s["segment"]) for s in segs if s["anchored"])
    return [main] + [(int(s["segment"]),) for s in segs if not s["anchored"]]


def frame_of_segment(kmap: KeyframeMap, segment: int) -> tuple[int, ...]:
    """The segments whose poses are in the same frame as ``segment``'s (a ValueError when the
    map has no such segment)."""
    if isinstance(segment, bool) or not isinstance(segment, (int, np.integer)):
        raise ValueError(f"segment must be an integer, got {segment!r}")
    for group in pose_frames(kmap):
        if int(segment) in group:
            return group
    known = sorted(int(s) for s in np.unique(kmap.segments))
    raise ValueError(f"the map has no segment {segment} (its segments: "
                     f"{', '.join(map(str, known))})")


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
    segments : tuple of int
        The segments drawn (all in one pose frame, :func:`pose_frames`).
    left_out : tuple of int
        The map's segments not drawn because their poses are in another frame
        (empty when every keyframe is drawn).
    n_left_out : int
        Keyframes of ``left_out``.
    """

    image: np.ndarray
    coverage: np.ndarray
    owner: np.ndarray
    metres_per_pixel: float
    x_min: float
    y_max: float
    keyframes: np.ndarray
    segments: tuple = ()
    left_out: tuple = ()
    n_left_out: int = 0

    @property
    def warning(self) -> str | None:
        """One line saying which segments were left out, or None."""
        if not self.left_out:
            return None
        return (f"{len(self.left_out)} segment(s) ({self.n_left_out} keyframes) left out of "
                f"the mosaic: segment(s) {', '.join(map(str, self.left_out))} are not anchored "
                "to the drawn ones, their poses are in frames of their own")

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
                max_side: int = 4000, segments=None, margin_m: float = 0.2,
                memory_budget: int = MOSAIC_MEMORY_BUDGET) -> Mosaic:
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
        Segments to draw, all in one pose frame (:func:`pose_frames`).
        Default: the map's frame (the first segment and those anchored to
        it); the segments left out are in :attr:`Mosaic.left_out`.
    margin_m : float
        Empty border around the keyframes, metres.
    memory_budget : int
        Largest memory the drawing may take, bytes (default
        :data:`MOSAIC_MEMORY_BUDGET`, 1 GiB); the size is worked out from the
        map's extent and the scale (:data:`MOSAIC_BYTES_PER_PIXEL` a pixel)
        before anything is allocated.

    Returns
    -------
    Mosaic
        The image, the coverage and owner maps, and the world <-> pixel transform.

    Raises
    ------
    ValueError
        Not a map, no keyframe in ``segments``, ``segments`` from different pose
        frames (their poses cannot be drawn together), a scale that is not a positive
        number, ``max_side < 2``, or a mosaic over ``memory_budget`` (naming
        its size).
    """
    if not isinstance(kmap, KeyframeMap):
        raise ValueError(f"make_mosaic needs a KeyframeMap, got {type(kmap).__name__}")
    cam = kmap.camera
    groups = pose_frames(kmap)
    if segments is None:
        drawn = groups[0]
    else:
        drawn = tuple(sorted({int(v) for v in segments}))
        if not drawn or not np.isin(kmap.segments, drawn).any():
            raise ValueError(f"the map has no keyframes in segments {list(segments)}")
        frames = {i for i, g in enumerate(groups) for v in drawn if v in g}
        if len(frames) > 1:
            raise ValueError(f"segments {list(drawn)} are in different pose frames (a segment "
                             "not anchored to the map has poses of its own): draw them one "
                             "frame at a time")
    sel = np.flatnonzero(np.isin(kmap.segments, drawn))
    left_out = tuple(int(v) for v in np.unique(kmap.segments) if int(v) not in drawn)
    n_left_out = int(np.isin(kmap.segments, left_out).sum()) if left_out else 0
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
    needed = float(w) * float(h) * MOSAIC_BYTES_PER_PIXEL
    if needed > memory_budget:
        raise ValueError(
            f"a mosaic of {w} x {h} pixels at {m:.3g} m/pixel would take about {_gib(needed)} "
            f"of memory, over the budget of {_gib(memory_budget)}: choose a coarser "
            "metres_per_pixel (kf mosaic --scale) or a smaller max_side (--max-side)")
    mosaic = Mosaic(image=np.zeros((h, w), np.uint8), coverage=np.zeros((h, w), bool),
                    owner=np.full((h, w), -1, np.int32), metres_per_pixel=m,
                    x_min=float(lo[0]), y_max=float(hi[1]), keyframes=sel,
                    segments=tuple(int(v) for v in np.unique(kmap.segments[sel])),
                    left_out=left_out, n_left_out=n_left_out)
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
