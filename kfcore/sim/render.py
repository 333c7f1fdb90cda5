"""Ray-casting renderer of the upward-looking camera (vectorised numpy + OpenCV).

For a horizontal camera the ceiling point seen by pixel ``(u, v)`` is an
affine function of the pixel (eq. 4), so the ceiling of the current space is
one ``cv2.remap`` of the scene's texture atlas. Only the pixels whose ceiling
hit falls outside the current space (walls, doorways, the next space) or
behind a piece of furniture (its "shadow" on the ceiling) are ray-cast, in
numpy, against the vertical planes near the camera: walls (split around
doorways, with a lintel above each), furniture faces and a walking person.
The candidate pixels of each vertical plane are found by azimuth: pixels are
sorted once by the azimuth of their ray, and a wall only needs the contiguous
range of azimuths it subtends.

Ray parameterisation: world ray ``(x, y, z_cam) + lam * (Dx, Dy, 1)``, i.e.
``lam`` is the height above the camera, ``(Dx, Dy)`` the horizontal offset
per metre of height (``((u - cx) / fx, (v - cy) / fy)`` rotated by the
heading, for an untilted camera).

A tilted camera or one with lens distortion (the scene's ``camera:`` block,
OpenCV's ``k1 .. k3, p1, p2``) is rendered through the same ray geometry: each
pixel's ray is the undistorted ray of that pixel
(:meth:`kfcore.camera.Camera.undistort_normalized`) rotated by the tilt, and
:meth:`Renderer.project` distorts back, so the frames are what such a camera
records.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math

import cv2
import numpy as np

from kfcore.camera import Camera, tilt_matrix
from kfcore.sim.geometry import segment_point_distance
from kfcore.sim.scene_model import Scene, Surface
from kfcore.sim.textures import Atlas, build_atlas

__all__ = ["VerticalQuad", "build_surfaces", "Renderer", "CastResult", "tilt_rotation",
           "make_camera", "PERSON_HEIGHT"]

PERSON_HEIGHT = 1.75
PERSON_SURFACE = Surface(texture="coffee", tint=(0.35, 0.3, 0.32), tile=0.6, contrast=0.8)

#: hit kinds of :class:`CastResult`
HIT_NONE, HIT_CEILING, HIT_WALL, HIT_FURNITURE, HIT_PERSON = 0, 1, 2, 3, 4
# internal: ceiling at the current space's height, already sampled by the main warp
HIT_CEILING_SAME = -1


@dataclass(frozen=True)
class VerticalQuad:
    """A vertical rectangle: floor trace ``a -> b`` (seen from its left), heights ``z0..z1``.

    ``strip`` is its atlas strip key and ``s0`` where ``a`` lies along that
    strip (metres); ``kind`` is a HIT_* constant; ``owner`` the space index.
    """

    a: tuple[float, float]
    b: tuple[float, float]
    z0: float
    z1: float
    strip: tuple
    s0: float
    kind: int
    owner: int
    furniture: int = -1


def make_camera(scene: Scene, size=(320, 240)) -> Camera:
    """The :class:`kfcore.camera.Camera` of a scene at an image size (``T_z`` = default),
    with the scene camera's tilt and lens distortion."""
    w, h = (int(v) for v in size)
    spec = scene.camera
    level = Camera.from_fov(w, h, fov_deg=spec.fov_deg, ceiling_height=scene.tz)
    return replace(level, k1=spec.k1, k2=spec.k2, p1=spec.p1, p2=spec.p2, k3=spec.k3,
                   tilt_deg=spec.tilt_deg, tilt_azimuth_deg=spec.tilt_azimuth_deg)


def tilt_rotation(tilt_deg: float, azimuth_deg: float) -> np.ndarray:
    """Rotation (3x3) of the camera's axes in the body frame for a small tilt.

    The optical axis leans ``tilt_deg`` from vertical towards body azimuth
    ``azimuth_deg`` (0 = forward, 90 = left): :func:`kfcore.camera.tilt_matrix`.
    """
    return tilt_matrix(tilt_deg, azimuth_deg)


def build_surfaces(scene: Scene):
    """The vertical quads of a scene and the atlas strips they use.

    Returns
    -------
    quads : list of VerticalQuad
    strips : list of (key, Surface, length, z_bottom, z_top, features, decor)
        As :func:`kfcore.sim.textures.build_atlas` expects.
    """
    quads, strips = [], []
    for i, sp in enumerate(scene.spaces):
        H = scene.space_height(sp)
        for k, (a, b) in enumerate(sp.edges()):
            e = b - a
            L = float(np.hypot(*e))
            if L < 1e-9:
                continue
            u = e / L
            key = ("wall", i, k)
            feats = []
            for f in sp.wall_features:
                if segment_point_distance(a, b, np.asarray(f.at)) <= 0.02:
                    feats.append((f, float((np.asarray(f.at) - a) @ u)))
            strips.append((key, sp.walls, L, 0.0, H, feats, "wall"))
            openings = []
            for d in scene.doorways:
                if sp.name in d.between and segment_point_distance(a, b, np.asarray(d.at)) <= 0.02:
                    sc = float((np.asarray(d.at) - a) @ u)
                    openings.append((max(0.0, sc - d.width / 2), min(L, sc + d.width / 2), d.height))
            openings.sort()
            pos = 0.0
            for lo, hi, dh in openings + [(L, L, H)]:
                if lo > pos + 1e-9:
                    quads.append(VerticalQuad(tuple(a + pos * u), tuple(a + lo * u), 0.0, H, key, pos,
                                              HIT_WALL, i))
                if hi > lo and dh < H:
                    quads.append(VerticalQuad(tuple(a + lo * u), tuple(a + hi * u), dh, H, key, lo,
                                              HIT_WALL, i))
                pos = max(pos, hi)
        for j, f in enumerate(sp.furniture):
            fp = f.footprint()
            for k in range(4):
                # reversed CCW edge: the outside of the box is on its left
                a, b = fp[(k + 1) % 4], fp[k]
                L = float(np.hypot(*(b - a)))
                key = ("furniture", i, j, k)
                strips.append((key, f.surface, L, 0.0, f.height, [], f.kind))
                quads.append(VerticalQuad(tuple(a), tuple(b), 0.0, f.height, key, 0.0,
                                          HIT_FURNITURE, i, j))
    strips.append((("person",), PERSON_SURFACE, 0.5, 0.0, PERSON_HEIGHT, [], "person"))
    return quads, strips


@dataclass
class CastResult:
    """Where the rays of some pixels land (what the renderer samples).

    ``points`` ``(n, 3)`` world hit points (``Z`` from the floor), ``kind``
    HIT_* per ray, ``atlas_xy`` ``(n, 2)`` the atlas pixel sampled,
    ``space`` index of the space whose ceiling/wall was hit (-1 otherwise).
    """

    points: np.ndarray
    kind: np.ndarray
    atlas_xy: np.ndarray
    space: np.ndarray


class Renderer:
    """Renders frames of a scene from robot poses.

    Parameters
    ----------
    scene : Scene
    camera : Camera
        The intrinsics (its ``ceiling_height`` is informational here; the
        geometry uses the scene's heights). The tilt and the lens distortion
        rendered are the scene camera's, whatever this camera says.
    color : bool
        RGB output ``(H, W, 3)`` instead of gray ``(H, W)``.
    pixels_per_metre : float, optional
        Atlas resolution; default ``max(fx, fy) / min T_z`` (about 1:1).
    supersample : int, optional
        Rays per pixel side, averaged (a box filter, as a sensor's pixel integrates).
        Default 2 for a camera with lens distortion, else 1: a barrel lens squeezes
        more than one atlas pixel into a pixel of the image's periphery, and one ray
        per pixel would alias there (texture that shimmers from frame to frame).
    """

    def __init__(self, scene: Scene, camera: Camera, *, color: bool = False,
                 pixels_per_metre: float | None = None, supersample: int | None = None,
                 _atlas: Atlas | None = None):
        self.scene = scene
        spec = scene.camera
        #: the camera whose frames are rendered: the given intrinsics, the scene's tilt and lens
        self.camera = replace(camera, k1=spec.k1, k2=spec.k2, p1=spec.p1, p2=spec.p2, k3=spec.k3,
                              tilt_deg=spec.tilt_deg, tilt_azimuth_deg=spec.tilt_azimuth_deg)
        camera = self.camera
        self.color = bool(color)
        cz = scene.camera.height
        self.cz = cz
        self.heights = np.array([scene.space_height(s) for s in scene.spaces], dtype=float)
        if pixels_per_metre is None:
            pixels_per_metre = math.ceil(max(camera.fx, camera.fy) / float(self.heights.min() - cz))
        self.quads, strips = build_surfaces(scene)
        self.supersample = int(supersample if supersample is not None
                               else (2 if camera.has_distortion else 1))
        if self.supersample < 1:
            raise ValueError(f"supersample must be a positive integer, got {supersample!r}")
        self._fine = None
        if self.supersample > 1:
            # the same camera with supersample x the pixels, on the same atlas
            k = self.supersample
            fine = replace(camera.scaled(camera.width * k, camera.height * k), **camera.optics())
            self._fine = Renderer(scene, fine, color=color, pixels_per_metre=pixels_per_metre,
                                  supersample=1, _atlas=_atlas)
            _atlas = self._fine.atlas
        self.atlas: Atlas = _atlas if _atlas is not None else build_atlas(
            scene, pixels_per_metre, color=self.color, surfaces=strips)
        ppm = self.atlas.pixels_per_metre
        self.ppm = ppm
        # per-pixel ray directions in the body frame, scaled to unit vertical component
        w, h = camera.width, camera.height
        uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        self.tilt = tilt_rotation(scene.camera.tilt_deg, scene.camera.tilt_azimuth_deg)
        bx, by = self._body_rays(uu, vv)
        self.bx = bx.astype(np.float32)
        self.by = by.astype(np.float32)
        # the per-pixel ray path (a remap through bx, by) for a tilt or a lens, else eq. (4)
        self.tilted = not camera.is_level
        az = np.arctan2(by, bx).ravel()
        self.order = np.argsort(az, kind="stable")
        self.az_sorted = az[self.order]
        self.bx_sorted = self.bx.ravel()[self.order]
        self.by_sorted = self.by.ravel()[self.order]
        self.r_max = float(np.hypot(bx, by).max())
        self.visible_radius = self.r_max * float(self.heights.max() - cz)
        # quad arrays
        q = self.quads
        self.qa = np.array([x.a for x in q], dtype=float).reshape(-1, 2)
        self.qb = np.array([x.b for x in q], dtype=float).reshape(-1, 2)
        self._strip_geo = {k: v for k, v in self.atlas.strips.items()}
        self.label_lut = np.concatenate([[np.nan], self.heights])
        self.boxes = [(f.footprint(), f.height) for sp in scene.spaces for f in sp.furniture]

    # -- geometry ----------------------------------------------------------
    def _body_rays(self, u, v):
        cam = self.camera
        xy = np.stack([(np.asarray(u, float) - cam.cx) / cam.fx,
                       (np.asarray(v, float) - cam.cy) / cam.fy], axis=-1)
        if cam.has_distortion:
            xy = cam.undistort_normalized(xy)
        d = np.concatenate([xy, np.ones(np.shape(u) + (1,))], axis=-1)
        b = d @ self.tilt.T
        return b[..., 0] / b[..., 2], b[..., 1] / b[..., 2]

    def project(self, points_world, pose) -> np.ndarray:
        """Pixels ``(..., 2)`` of world points ``(..., 3)`` (``Z`` from the floor), tilt included."""
        pts = np.asarray(points_world, dtype=float)
        x, y, h = (float(v) for v in pose)
        c, s = math.cos(h), math.sin(h)
        dx, dy = pts[..., 0] - x, pts[..., 1] - y
        body = np.stack([c * dx + s * dy, -s * dx + c * dy, pts[..., 2] - self.cz], axis=-1)
        camf = body @ self.tilt  # inverse rotation (orthonormal)
        cam = self.camera
        with np.errstate(divide="ignore", invalid="ignore"):
            up = camf[..., 2:]
            xy = np.where(up > 0, camf[..., :2] / up, np.nan)
        if cam.has_distortion:
            xy = cam.distort_normalized(xy)
        return xy * np.array([cam.fx, cam.fy]) + cam.principal_point

    def current_space(self, pose) -> int:
        idx = int(self.scene.region_of(np.asarray(pose[:2], dtype=float)))
        if idx < 0:
            raise ValueError(f"pose ({pose[0]:.3f}, {pose[1]:.3f}) is outside the building")
        return idx

    def _sector(self, c, a, b, heading, azs):
        """Index ranges into azimuth-sorted rays ``azs`` (body frame) that can cross a-b."""
        ta = math.atan2(a[1] - c[1], a[0] - c[0])
        tb = math.atan2(b[1] - c[1], b[0] - c[0])
        span = (tb - ta + math.pi) % (2 * math.pi) - math.pi
        lo = ta if span >= 0 else tb
        width = abs(span) + 2e-3
        lo = (lo - 1e-3 - heading + math.pi) % (2 * math.pi) - math.pi
        hi = lo + width
        if hi <= math.pi:
            return [(int(np.searchsorted(azs, lo)), int(np.searchsorted(azs, hi, side="right")))]
        return [(int(np.searchsorted(azs, lo)), len(azs)),
                (0, int(np.searchsorted(azs, hi - 2 * math.pi, side="right")))]

    def _shadow_polygon(self, footprint, top, pose, lam_c):
        """Image polygon containing every pixel whose ceiling ray a box could block."""
        c = np.asarray(pose[:2], dtype=float)
        if top <= self.cz:
            return None
        rel = footprint - c
        dist = np.hypot(rel[:, 0], rel[:, 1])
        if dist.min() > self.visible_radius + 1e-6:
            return None
        k_min = lam_c / (top - self.cz)
        k_far = max(k_min * 1.01, 1.5 * self.visible_radius / max(dist.min(), 1e-3))
        near = c + k_min * rel
        far = c + min(k_far, 1e4) * rel
        pts = np.concatenate([near, far])
        world = np.column_stack([pts, np.full(len(pts), self.cz + lam_c)])
        px = self.project(world, pose)
        if not np.all(np.isfinite(px)):
            return None
        px = np.clip(px, -1e5, 1e5)
        return cv2.convexHull(np.round(px * 16).astype(np.int32))

    # -- rendering ---------------------------------------------------------
    def render(self, pose, *, person=None) -> np.ndarray:
        """The image seen from ``pose = (x, y, heading)``.

        ``person`` is an optional floor footprint ``(4, 2)`` (CCW) of a walking
        person (the occluder nuisance).
        """
        if self._fine is not None:
            fine = self._fine.render(pose, person=person)
            return cv2.resize(fine, (self.camera.width, self.camera.height),
                              interpolation=cv2.INTER_AREA)
        cam = self.camera
        x, y, h = (float(v) for v in pose)
        cur = self.current_space(pose)
        lam_c = float(self.heights[cur] - self.cz)
        c, s = math.cos(h), math.sin(h)
        ppm = self.ppm
        ox, oy = self.atlas.origin
        k = lam_c * ppm
        if not self.tilted:
            # affine ceiling map (eq. 4): atlas = k * R(h) @ ((u-cx)/fx, (v-cy)/fy) + t
            a11, a12 = k * c / cam.fx, -k * s / cam.fy
            a21, a22 = k * s / cam.fx, k * c / cam.fy
            t1 = (x - ox) * ppm - a11 * cam.cx - a12 * cam.cy
            t2 = (y - oy) * ppm - a21 * cam.cx - a22 * cam.cy
            m = np.array([[a11, a12, t1], [a21, a22, t2]])
            flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
            img = cv2.warpAffine(self.atlas.image, m, (cam.width, cam.height), flags=flags,
                                 borderMode=cv2.BORDER_CONSTANT, borderValue=0)
            labels = cv2.warpAffine(self.atlas.labels, m, (cam.width, cam.height),
                                    flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                                    borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        else:
            mapx = self.bx * np.float32(k * c) - self.by * np.float32(k * s) + np.float32((x - ox) * ppm)
            mapy = self.bx * np.float32(k * s) + self.by * np.float32(k * c) + np.float32((y - oy) * ppm)
            img = cv2.remap(self.atlas.image, mapx, mapy, cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=0)
            labels = cv2.remap(self.atlas.labels, mapx, mapy, cv2.INTER_NEAREST,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        need = (labels != cur + 1).view(np.uint8)
        need = np.ascontiguousarray(need)
        extra = []
        boxes = list(self.boxes)
        if person is not None:
            person = np.asarray(person, dtype=float)
            boxes.append((person, PERSON_HEIGHT))
            for kk in range(4):
                a, b = person[(kk + 1) % 4], person[kk]
                extra.append(VerticalQuad(tuple(a), tuple(b), 0.0, PERSON_HEIGHT, ("person",),
                                          0.5 * kk / 4, HIT_PERSON, cur))
        for fp, top in boxes:
            poly = self._shadow_polygon(fp, top, pose, lam_c)
            if poly is not None:
                cv2.fillConvexPoly(need, poly, 1, lineType=cv2.LINE_8, shift=4)
        ns = need.ravel()[self.order].view(bool)
        if np.any(ns):
            ids = self.order[ns]
            mx, my, kind, _, _ = self._cast_sorted(
                x, y, h, self.bx_sorted[ns], self.by_sorted[ns], self.az_sorted[ns], extra,
                cur=cur, same_labels=labels.ravel()[ids])
            redo = kind != HIT_CEILING_SAME
            ids, mx, my = ids[redo], mx[redo], my[redo]
            if len(ids):
                sub = self._sample(mx, my)
                sub[kind[redo] == HIT_NONE] = 0
                if self.color:
                    img.reshape(-1, 3)[ids] = sub
                else:
                    img.reshape(-1)[ids] = sub
        return img

    def _sample(self, mapx, mapy) -> np.ndarray:
        """Bilinear atlas lookups at ``n`` points (a remap in rows of 1024, OpenCV's size limit)."""
        n = len(mapx)
        rows = -(-n // 1024)
        mx = np.zeros(rows * 1024, np.float32)
        my = np.zeros(rows * 1024, np.float32)
        mx[:n], my[:n] = mapx, mapy
        out = cv2.remap(self.atlas.image, mx.reshape(rows, 1024), my.reshape(rows, 1024),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return out.reshape((rows * 1024,) + out.shape[2:])[:n]

    def _cast_sorted(self, x, y, h, bx, by, az, extra, *, cur, same_labels=None):
        """Cast rays given by body directions ``bx, by`` sorted by their azimuth ``az``.

        ``same_labels`` (optional) are the ceiling labels the main warp already
        sampled for these rays at the current space's height: such ceiling hits
        get kind ``HIT_CEILING_SAME`` and need no resampling.

        Returns ``(mapx, mapy, kind, space, lam)`` per ray (``lam`` = height of
        the hit above the camera, inf for none).
        """
        c, s = math.cos(h), math.sin(h)
        n = len(bx)
        dx = c * bx - s * by
        dy = s * bx + c * by
        best = np.full(n, np.inf, dtype=dx.dtype)
        mapx = np.zeros(n, dtype=np.float32)
        mapy = np.zeros(n, dtype=np.float32)
        kind = np.zeros(n, dtype=np.int8)
        hit_space = np.full(n, -1, dtype=np.int16)
        ppm = self.ppm
        cz = self.cz
        ox, oy = self.atlas.origin
        rows, cols = self.atlas.ceiling_shape
        lam_cur = float(self.heights[cur] - cz)
        # ceilings: every distinct height, valid where a space of that height is hit
        for H in np.unique(self.heights):
            lam = float(H - cz)
            if same_labels is not None and lam == lam_cur:
                lab = same_labels.astype(np.intp)
                ok = (lab > 0) & (self.label_lut[lab] == H)
                best[ok] = lam
                kind[ok] = HIT_CEILING_SAME
                hit_space[ok] = lab[ok] - 1
                continue
            px = (x - ox + lam * dx) * ppm
            py = (y - oy + lam * dy) * ppm
            ci = np.clip(np.round(px), 0, cols - 1).astype(np.intp)
            ri = np.clip(np.round(py), 0, rows - 1).astype(np.intp)
            lab = self.atlas.labels[ri, ci].astype(np.intp)
            inside = (px >= 0) & (px < cols) & (py >= 0) & (py < rows) & (lab > 0)
            ok = inside & (self.label_lut[lab] == H) & (lam < best)
            best[ok] = lam
            mapx[ok] = px[ok]
            mapy[ok] = py[ok]
            kind[ok] = HIT_CEILING
            hit_space[ok] = lab[ok] - 1
        # vertical quads near the camera, each against the rays of its azimuth sector
        if len(self.qa):
            e = self.qb - self.qa
            ee = np.maximum((e * e).sum(1), 1e-12)
            t = np.clip(((np.array([x, y]) - self.qa) * e).sum(1) / ee, 0, 1)
            d = np.hypot(*(self.qa + t[:, None] * e - np.array([x, y])).T)
            near = np.flatnonzero(d < self.visible_radius + 0.05)
        else:
            near = np.array([], dtype=int)
        for q in [self.quads[i] for i in near] + list(extra):
            ax_, ay_ = q.a
            bx_, by_ = q.b
            ex, ey = bx_ - ax_, by_ - ay_
            # the camera must be on the quad's visible (left) side
            if ex * (y - ay_) - ey * (x - ax_) <= 0:
                continue
            wx, wy = ax_ - x, ay_ - y
            zlo, zhi = q.z0 - cz, q.z1 - cz
            strip = self._strip_geo[q.strip]
            L = math.hypot(ex, ey)
            for lo, hi in self._sector((x, y), q.a, q.b, h, az):
                if hi <= lo:
                    continue
                dxp, dyp = dx[lo:hi], dy[lo:hi]
                den = dxp * ey - dyp * ex
                with np.errstate(divide="ignore", invalid="ignore"):
                    inv = 1.0 / den
                    lam = (wx * ey - wy * ex) * inv
                    sp = (wx * dyp - wy * dxp) * inv
                b = best[lo:hi]
                # height above the camera within the quad, nearer than what was hit so far
                ok = (den > 0) & (sp >= 0) & (sp <= 1) & (lam >= zlo) & (lam <= zhi) & (lam < b) \
                    & (lam > 0)
                if not ok.any():
                    continue
                lam_ok, s_ok = lam[ok], sp[ok]
                b[ok] = lam_ok
                mapx[lo:hi][ok] = strip.col0 + (q.s0 + s_ok * L) * ppm
                mapy[lo:hi][ok] = strip.row0 + (strip.z_top - cz - lam_ok) * ppm
                kind[lo:hi][ok] = q.kind
                hit_space[lo:hi][ok] = q.owner if q.kind == HIT_WALL else -1
        return mapx, mapy, kind, hit_space, best

    def cast(self, pose, pixels, *, person=None) -> CastResult:
        """Cast the rays of arbitrary pixels ``(n, 2)`` (float ``u, v``) from ``pose``.

        This is the geometry the renderer uses, exposed for checks: all
        surfaces (including the current space's ceiling) are tested.
        """
        pix = np.asarray(pixels, dtype=float).reshape(-1, 2)
        x, y, h = (float(v) for v in pose)
        cur = self.current_space(pose)
        bx, by = self._body_rays(pix[:, 0], pix[:, 1])
        extra = []
        if person is not None:
            person = np.asarray(person, dtype=float)
            for kk in range(4):
                a, b = person[(kk + 1) % 4], person[kk]
                extra.append(VerticalQuad(tuple(a), tuple(b), 0.0, PERSON_HEIGHT, ("person",),
                                          0.5 * kk / 4, HIT_PERSON, cur))
        az = np.arctan2(by, bx)
        order = np.argsort(az, kind="stable")
        mx, my, kind, space, lam = self._cast_sorted(
            x, y, h, bx[order], by[order], az[order], extra, cur=cur)
        back = np.empty_like(order)
        back[order] = np.arange(len(order))
        mx, my, kind, space, lam = (v[back] for v in (mx, my, kind, space, lam))
        c, s = math.cos(h), math.sin(h)
        pts = np.column_stack([x + lam * (c * bx - s * by), y + lam * (s * bx + c * by),
                               self.cz + lam])
        return CastResult(points=pts, kind=kind, atlas_xy=np.column_stack([mx, my]), space=space)
