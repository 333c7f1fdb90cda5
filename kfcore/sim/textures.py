"""Texture atlas of a scene: ceilings, ceiling objects, walls and furniture faces.

Everything the camera can see is painted once per scene into one image at a
fixed resolution (``pixels_per_metre``), so a frame is one or two
``cv2.remap`` calls:

* the **ceiling part** (top rows) is a map of the whole building's ceiling,
  ``col = (X - X0) * ppm``, ``row = (Y - Y0) * ppm``, with a matching label
  image (``space index + 1``, 0 outside every space);
* the **wall part** (rows below) holds one strip per wall edge and per
  furniture face, ``col = col0 + s * ppm`` (``s`` metres along the edge),
  ``row = row0 + (z_top - z) * ppm``, padded so bilinear lookups never bleed.

Textures are scikit-image's bundled photographs, tiled (mirrored, so seams
are continuous), contrast-scaled and tinted per surface; ceiling objects are
procedural models drawn the same way wherever they repeat.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
import math

import cv2
import numpy as np
import skimage.data

from kfcore.sim.scene_model import CeilingObject, Scene, Surface, WallFeature

__all__ = ["Strip", "Atlas", "build_atlas", "surface_texture", "exact_texture", "anchor_point",
           "strip_phase", "object_model", "load_photo"]

PAD = 3  # pixels of padding around every wall strip


@lru_cache(maxsize=32)
def load_photo(name: str, color: bool) -> np.ndarray:
    """A scikit-image photograph as float32, gray ``(h, w)`` or RGB ``(h, w, 3)``, 0..255."""
    img = np.asarray(getattr(skimage.data, name)())
    if img.ndim == 3:
        img = img[..., :3]
        if not color:
            img = cv2.cvtColor(img.astype(np.uint8), cv2.COLOR_RGB2GRAY)
    elif color:
        img = np.repeat(img[..., None], 3, axis=2)
    img = img.astype(np.float32)
    img.setflags(write=False)
    return img


def _tint(surface: Surface, color: bool) -> np.ndarray:
    t = np.asarray(surface.tint, dtype=np.float32)
    if color:
        return t
    return np.float32(0.299 * t[0] + 0.587 * t[1] + 0.114 * t[2])


def surface_texture(surface: Surface, ppm: float, shape, *, color: bool, offset=(0.0, 0.0)) -> np.ndarray:
    """A ``shape = (rows, cols)`` float32 image of ``surface`` at ``ppm`` pixels per metre.

    The photograph is resized to ``surface.tile`` metres, mirrored-tiled,
    shifted by ``offset`` metres (``(col, row)``: the texture coordinates of
    pixel ``(0, 0)``) so textures are anchored in world or wall coordinates,
    then contrast-scaled around its mean and tinted.

    A surface with an ``anchor`` other than ``world`` or a non-zero
    ``offset`` is laid exactly (:func:`exact_texture`: sub-pixel phase, an
    exact period of ``2 * tile`` metres); a plain ``world`` surface keeps the
    whole-pixel tiling of the first scenes (same bytes as before).
    """
    if surface.anchor != "world" or any(surface.offset):
        return exact_texture(surface, ppm, shape, color=color, offset=offset)
    photo = load_photo(surface.texture, color)
    tile_px = max(4, int(round(surface.tile * ppm)))
    aspect = photo.shape[1] / photo.shape[0]
    tw = max(4, int(round(tile_px * aspect))) if aspect >= 1 else tile_px
    th = tile_px if aspect >= 1 else max(4, int(round(tile_px / aspect)))
    tile = cv2.resize(photo, (tw, th), interpolation=cv2.INTER_AREA if tw < photo.shape[1]
                      else cv2.INTER_CUBIC)
    block = np.concatenate([tile, tile[:, ::-1]], axis=1)
    block = np.concatenate([block, block[::-1]], axis=0)
    rows, cols = int(shape[0]), int(shape[1])
    oc = int(round(offset[0] * ppm)) % block.shape[1]
    orow = int(round(offset[1] * ppm)) % block.shape[0]
    reps = (math.ceil((rows + orow) / block.shape[0]) + 1, math.ceil((cols + oc) / block.shape[1]) + 1)
    big = np.tile(block, reps + ((1,) if block.ndim == 3 else ()))
    out = np.ascontiguousarray(big[orow:orow + rows, oc:oc + cols], dtype=np.float32)
    mean = out.mean(axis=(0, 1), keepdims=True) if out.size else 0.0
    out = mean + surface.contrast * (out - mean)
    out *= _tint(surface, color)
    return out


def _tile_image(surface: Surface, ppm: float, color: bool):
    """The photograph resized to one tile; returns ``(image, (width_m, height_m))``."""
    photo = load_photo(surface.texture, color)
    aspect = photo.shape[1] / photo.shape[0]
    w_m, h_m = (surface.tile * aspect, surface.tile) if aspect >= 1 else \
        (surface.tile, surface.tile / aspect)
    tw, th = max(4, int(round(w_m * ppm))), max(4, int(round(h_m * ppm)))
    tile = cv2.resize(photo, (tw, th), interpolation=cv2.INTER_AREA if tw < photo.shape[1]
                      else cv2.INTER_CUBIC)
    return tile, (w_m, h_m)


def _fold(q: np.ndarray, n: int) -> np.ndarray:
    """Mirrored tiling of ``n`` pixels: tile coordinate (pixel centres at integers) of ``q``."""
    m = np.mod(q, 2 * n)
    return np.where(m < n, m, 2 * n - m) - 0.5


def exact_texture(surface: Surface, ppm: float, shape, *, color: bool,
                  offset=(0.0, 0.0)) -> np.ndarray:
    """The mirrored tiling of ``surface`` sampled at exact texture coordinates.

    Pixel ``(row, col)`` shows texture point ``(X, Y) = offset - surface.offset
    + (col, row) / ppm`` metres; tile corners are at multiples of the tile
    size. The tiling is mirrored, so the texture is symmetric about every
    tile edge (hence under a 180 degree turn about every tile corner) and
    periodic with ``2 * tile``. Contrast is scaled around the photograph's
    mean, so the same surface has the same look in every space.
    """
    tile, (w_m, h_m) = _tile_image(surface, ppm, color)
    th, tw = tile.shape[:2]
    rows, cols = int(shape[0]), int(shape[1])
    x = offset[0] - surface.offset[0] + np.arange(cols) / ppm
    y = offset[1] - surface.offset[1] + np.arange(rows) / ppm
    mapx = np.broadcast_to(_fold(x * (tw / w_m), tw).astype(np.float32)[None, :], (rows, cols))
    mapy = np.broadcast_to(_fold(y * (th / h_m), th).astype(np.float32)[:, None], (rows, cols))
    if rows == 0 or cols == 0:
        return np.zeros((rows, cols) + tile.shape[2:], np.float32)
    out = cv2.remap(tile, np.ascontiguousarray(mapx), np.ascontiguousarray(mapy),
                    cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    mean = tile.mean(axis=(0, 1), keepdims=tile.ndim == 3)
    out = mean + surface.contrast * (out - mean)
    out *= _tint(surface, color)
    return out.astype(np.float32, copy=False)


def anchor_point(surface: Surface, polygon: np.ndarray) -> tuple[float, float]:
    """World point where the texture of a ceiling ``surface`` over ``polygon`` starts.

    ``world``: the origin; ``corner``: the lowest ``x, y`` corner of the
    polygon's bounding box; ``centre``: the box's centre.
    """
    if surface.anchor == "corner":
        return float(polygon[:, 0].min()), float(polygon[:, 1].min())
    if surface.anchor == "centre":
        return (float(polygon[:, 0].min() + polygon[:, 0].max()) / 2,
                float(polygon[:, 1].min() + polygon[:, 1].max()) / 2)
    return 0.0, 0.0


def strip_phase(surface: Surface, key, length: float) -> float:
    """Texture coordinate (metres) at the start of a wall or furniture face of ``length``.

    ``world``: a pseudo-random phase per surface key; ``corner``: 0 (the
    texture starts at the face's start); ``centre``: a tile edge at its middle.
    """
    if surface.anchor == "corner":
        return 0.0
    if surface.anchor == "centre":
        return -length / 2
    return hash_offset(key)


def object_model(model: str, size_m, ppm: float, *, color: bool):
    """Procedural image and alpha mask of a ceiling object at ``ppm``.

    Returns ``(image float32, alpha float32)``; the image is ``(h, w)`` or
    ``(h, w, 3)``, ``w`` along the object's x (its length).
    """
    w = max(3, int(round(size_m[0] * ppm)))
    h = max(3, int(round(size_m[1] * ppm)))
    img = np.zeros((h, w, 3), np.float32)
    alpha = np.zeros((h, w), np.float32)
    b = max(1, int(round(0.02 * ppm)))  # 2 cm frame
    if model in ("lamp_panel", "square_lamp"):
        img[:] = (70, 70, 75)
        alpha[:] = 1
        img[b:h - b, b:w - b] = (250, 248, 235)
        # louvre grid
        nx = 6 if model == "lamp_panel" else 4
        ny = 2 if model == "lamp_panel" else 4
        lw = max(1, int(round(0.012 * ppm)))
        for i in range(1, nx):
            c = int(round(i * w / nx))
            img[b:h - b, max(0, c - lw // 2):c + (lw + 1) // 2] = (150, 150, 150)
        for j in range(1, ny):
            r = int(round(j * h / ny))
            img[max(0, r - lw // 2):r + (lw + 1) // 2, b:w - b] = (150, 150, 150)
    elif model == "ac_outlet":
        img[:] = (205, 205, 200)
        alpha[:] = 1
        img[:b] = img[-b:] = img[:, :b] = img[:, -b:] = (120, 120, 118)
        # concentric slats of a four-way diffuser
        n = 5
        for k in range(1, n):
            f = k / (2.0 * n)
            p0 = (int(round(f * w)), int(round(f * h)))
            p1 = (int(round((1 - f) * w)) - 1, int(round((1 - f) * h)) - 1)
            cv2.rectangle(img, p0, p1, (95, 95, 95), thickness=max(1, int(round(0.015 * ppm))))
        cv2.line(img, (0, 0), (w - 1, h - 1), (140, 140, 140), max(1, int(round(0.01 * ppm))))
        cv2.line(img, (w - 1, 0), (0, h - 1), (140, 140, 140), max(1, int(round(0.01 * ppm))))
        core = (slice(int(0.4 * h), int(0.6 * h) + 1), slice(int(0.4 * w), int(0.6 * w) + 1))
        img[core] = (60, 60, 60)
    elif model == "smoke_detector":
        c = ((w - 1) / 2.0, (h - 1) / 2.0)
        r = min(w, h) / 2.0
        yy, xx = np.mgrid[0:h, 0:w]
        d = np.hypot(xx - c[0], yy - c[1])
        alpha[:] = np.clip(r - d + 0.5, 0, 1)
        img[:] = (235, 235, 230)
        img[np.abs(d - 0.65 * r) < max(0.6, 0.08 * r)] = (120, 120, 120)
        img[d < max(0.8, 0.18 * r)] = (200, 30, 30)
    elif model == "sprinkler":
        c = ((w - 1) / 2.0, (h - 1) / 2.0)
        r = min(w, h) / 2.0
        yy, xx = np.mgrid[0:h, 0:w]
        d = np.hypot(xx - c[0], yy - c[1])
        alpha[:] = np.clip(r - d + 0.5, 0, 1)
        img[:] = (180, 170, 120)
        img[d < 0.4 * r] = (40, 40, 40)
    else:  # pragma: no cover - the scene parser rejects unknown models
        raise ValueError(f"unknown ceiling object model {model!r}")
    if not color:
        img = img @ np.array([0.299, 0.587, 0.114], np.float32)
    return img, alpha


def _paste_object(canvas: np.ndarray, obj: CeilingObject, ppm: float, origin, *, color: bool):
    img, alpha = object_model(obj.model, obj.extent, ppm, color=color)
    h, w = alpha.shape
    cx = (obj.at[0] - origin[0]) * ppm
    cy = (obj.at[1] - origin[1]) * ppm
    a = math.radians(obj.angle_deg)
    c, s = math.cos(a), math.sin(a)
    m = np.array([[c, -s, 0.0], [s, c, 0.0]])
    m[:, 2] = np.array([cx, cy]) - m[:, :2] @ np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    r = int(math.ceil(math.hypot(w, h) / 2)) + 2
    x0, y0 = max(0, int(cx) - r), max(0, int(cy) - r)
    x1, y1 = min(canvas.shape[1], int(cx) + r + 1), min(canvas.shape[0], int(cy) + r + 1)
    if x1 <= x0 or y1 <= y0:
        return
    m_local = m.copy()
    m_local[:, 2] -= (x0, y0)
    size = (x1 - x0, y1 - y0)
    wi = cv2.warpAffine(img, m_local, size, flags=cv2.INTER_LINEAR, borderValue=0)
    wa = cv2.warpAffine(alpha, m_local, size, flags=cv2.INTER_LINEAR, borderValue=0)
    region = canvas[y0:y1, x0:x1]
    if color:
        wa = wa[..., None]
    region[...] = region * (1 - wa) + wi * wa


def _paint_feature(strip: np.ndarray, feature: WallFeature, s_centre: float, z_top: float,
                   ppm: float, *, color: bool):
    """Paint a window or a closed door on a wall strip (``s_centre`` metres along it)."""
    c0 = int(round((s_centre - feature.width / 2) * ppm)) + PAD
    c1 = int(round((s_centre + feature.width / 2) * ppm)) + PAD
    r0 = int(round((z_top - feature.top) * ppm)) + PAD
    r1 = int(round((z_top - feature.bottom) * ppm)) + PAD
    c0, c1 = max(PAD, c0), min(strip.shape[1] - PAD, c1)
    r0, r1 = max(PAD, r0), min(strip.shape[0] - PAD, r1)
    if c1 <= c0 or r1 <= r0:
        return
    fr = max(1, int(round(0.05 * ppm)))
    if feature.kind == "window":
        frame, glass = (230, 230, 225), (175, 205, 235)
        strip[r0:r1, c0:c1] = frame if color else 229
        rows = np.linspace(0, 1, r1 - r0 - 2 * fr, dtype=np.float32)[:, None]
        sky = np.asarray(glass, np.float32) * (0.85 + 0.15 * rows[..., None]) if color else \
            (200.0 * (0.85 + 0.15 * rows)) * np.ones((1, c1 - c0 - 2 * fr), np.float32)
        if color:
            sky = np.broadcast_to(sky, (r1 - r0 - 2 * fr, c1 - c0 - 2 * fr, 3))
        strip[r0 + fr:r1 - fr, c0 + fr:c1 - fr] = sky
        mid = (c0 + c1) // 2
        strip[r0:r1, mid - fr // 2:mid + (fr + 1) // 2] = frame if color else 229
    else:
        wood = (120, 80, 50)
        strip[r0:r1, c0:c1] = wood if color else 88
        strip[r0 + fr:r1, c0 + fr:c1 - fr] *= 0.85
        hr = int(round((z_top - 1.0) * ppm)) + PAD
        hc = c1 - fr - max(2, int(round(0.08 * ppm)))
        strip[max(r0, hr - 2):hr + 2, max(c0, hc - 6):hc] = (210, 210, 200) if color else 208


def _decorate(strip: np.ndarray, decor: str, length: float, z_top: float, ppm: float):
    """Furniture details: shelf boards, cupboard door seams and handles, a person's shading."""
    if decor == "shelf":
        t = max(1, int(round(0.025 * ppm)))
        for z in np.arange(0.4, z_top, 0.4):
            r = int(round((z_top - z) * ppm)) + PAD
            strip[max(0, r - t):r + t] *= 0.35
        strip[:, :PAD + t] *= 0.5
        strip[:, -(PAD + t):] *= 0.5
    elif decor == "cupboard":
        n = max(1, int(round(length / 0.5)))
        t = max(1, int(round(0.01 * ppm)))
        for k in range(1, n):
            c = int(round(k * length / n * ppm)) + PAD
            strip[:, max(0, c - t):c + t] *= 0.4
        for k in range(n):
            c = int(round((k + 0.5) * length / n * ppm)) + PAD
            r = int(round((z_top - 1.0) * ppm)) + PAD
            hh = max(2, int(round(0.06 * ppm)))
            strip[max(0, r - hh):r + hh, max(0, c - t):c + t + 1] = 230
    elif decor == "person":
        rows = np.linspace(0.6, 1.0, strip.shape[0], dtype=np.float32)
        strip *= rows.reshape((-1,) + (1,) * (strip.ndim - 1))


@dataclass(frozen=True)
class Strip:
    """Where a vertical surface lives in the atlas."""

    col0: int
    row0: int
    length: float  # metres along the surface
    z_bottom: float
    z_top: float


@dataclass
class Atlas:
    """The painted scene (see module docstring)."""

    image: np.ndarray  # uint8 (rows, cols) or (rows, cols, 3)
    labels: np.ndarray  # uint8 (ceiling_rows, ceiling_cols): space index + 1
    pixels_per_metre: float
    origin: tuple[float, float]  # world (X0, Y0) of ceiling pixel (0, 0)
    ceiling_shape: tuple[int, int]
    strips: dict = field(default_factory=dict)  # key -> Strip

    def ceiling_pixel(self, xy) -> np.ndarray:
        """Atlas (col, row) of world floor-plane points ``(..., 2)`` on the ceiling map."""
        return (np.asarray(xy, float) - np.asarray(self.origin)) * self.pixels_per_metre


def _pack(sizes, max_width):
    """Shelf packing of ``(w, h)`` rectangles; returns positions and the total size."""
    order = sorted(range(len(sizes)), key=lambda i: -sizes[i][1])
    pos = [None] * len(sizes)
    x = y = shelf_h = width = 0
    for i in order:
        w, h = sizes[i]
        if x + w > max_width and x > 0:
            y += shelf_h
            x = shelf_h = 0
        pos[i] = (x, y)
        x += w
        shelf_h = max(shelf_h, h)
        width = max(width, x)
    return pos, (width, y + shelf_h)


def build_atlas(scene: Scene, pixels_per_metre: float, *, color: bool = False, surfaces=None) -> Atlas:
    """Paint ``scene`` at ``pixels_per_metre`` (ceiling map, labels, wall strips).

    Parameters
    ----------
    scene : Scene
    pixels_per_metre : float
        Resolution; choose about the camera's ``f / T_z`` so the frames
        sample the atlas near 1:1.
    color : bool
        RGB atlas if true, gray otherwise.
    surfaces : list of (key, Surface, length_m, z_bottom, z_top, features, decor), optional
        The vertical surfaces to paint (from :func:`kfcore.sim.render.build_surfaces`).
    """
    ppm = float(pixels_per_metre)
    x0, y0, x1, y1 = scene.bounds()
    pad_m = 0.5
    origin = (x0 - pad_m, y0 - pad_m)
    cols = int(math.ceil((x1 - x0 + 2 * pad_m) * ppm))
    rows = int(math.ceil((y1 - y0 + 2 * pad_m) * ppm))
    chan = (3,) if color else ()
    ceiling = np.zeros((rows, cols) + chan, np.float32)
    labels = np.zeros((rows, cols), np.uint8)
    for i, sp in enumerate(scene.spaces):
        poly_px = np.round((sp.polygon - np.asarray(origin)) * ppm * 16).astype(np.int32)
        mask = np.zeros((rows, cols), np.uint8)
        cv2.fillConvexPoly(mask, poly_px, 1, lineType=cv2.LINE_8, shift=4)
        # grow the painted ceiling 2 px past the polygon so the bilinear lookup at the
        # wall line never mixes in black
        grown = cv2.dilate(mask, np.ones((5, 5), np.uint8))
        rr, cc = np.nonzero(grown)
        r0, r1, c0, c1 = rr.min(), rr.max() + 1, cc.min(), cc.max() + 1
        ax, ay = anchor_point(sp.ceiling, sp.polygon)
        tex = surface_texture(sp.ceiling, ppm, (r1 - r0, c1 - c0), color=color,
                              offset=((c0 / ppm) + origin[0] - ax, (r0 / ppm) + origin[1] - ay))
        for obj in sp.ceiling_objects:
            _paste_object(tex, obj, ppm, (origin[0] + c0 / ppm, origin[1] + r0 / ppm), color=color)
        sel = grown[r0:r1, c0:c1].astype(bool) & (labels[r0:r1, c0:c1] == 0)
        ceiling[r0:r1, c0:c1][sel] = tex[sel]
        labels[r0:r1, c0:c1][mask[r0:r1, c0:c1].astype(bool)] = i + 1
    strips = {}
    painted = []
    sizes = []
    for key, surface, length, zb, zt, features, decor in (surfaces or []):
        w = int(math.ceil(length * ppm)) + 2 * PAD
        h = int(math.ceil((zt - zb) * ppm)) + 2 * PAD
        tex = surface_texture(surface, ppm, (h, w), color=color,
                              offset=(-PAD / ppm + strip_phase(surface, key, length),
                                      (-PAD / ppm) - zt))
        for feat, s_centre in features:
            _paint_feature(tex, feat, s_centre, zt, ppm, color=color)
        _decorate(tex, decor, length, zt, ppm)
        painted.append(tex)
        sizes.append((w, h))
    max_w = max(cols, 4096)
    pos, (pw, ph) = _pack(sizes, max_w) if sizes else ([], (0, 0))
    total = np.zeros((rows + ph, max(cols, pw)) + chan, np.float32)
    total[:rows, :cols] = ceiling
    for (key, surface, length, zb, zt, _, _), (px, py), tex in zip(surfaces or [], pos, painted):
        total[rows + py:rows + py + tex.shape[0], px:px + tex.shape[1]] = tex
        strips[key] = Strip(col0=px + PAD, row0=rows + py + PAD, length=length, z_bottom=zb, z_top=zt)
    if total.shape[0] >= 32767 or total.shape[1] >= 32767:
        raise ValueError(f"the scene is too large for the texture atlas at {ppm:.0f} px/m "
                         f"({total.shape[1]}x{total.shape[0]} px; OpenCV's limit is 32767)")
    image = np.clip(total + 0.5, 0, 255).astype(np.uint8)
    return Atlas(image=image, labels=labels, pixels_per_metre=ppm, origin=origin,
                 ceiling_shape=(rows, cols), strips=strips)


def hash_offset(key) -> float:
    """A deterministic texture offset (metres) per surface key, so walls do not all start alike."""
    h = 0
    for ch in repr(key):
        h = (h * 131 + ord(ch)) % 1000003
    return (h % 997) / 97.0
