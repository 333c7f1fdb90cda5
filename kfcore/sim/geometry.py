"""Plane geometry of the simulated building: convex polygons, segments, rays.

Everything is in world metres on the floor plane (``X``, ``Y``), heights
``Z`` measured from the floor, as in :mod:`kfcore.camera`.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "polygon_area",
    "is_convex",
    "make_ccw",
    "points_in_convex",
    "clip_convex",
    "segment_point_distance",
    "ray_segment_hits",
]


def polygon_area(poly) -> float:
    """Signed area (positive counter-clockwise) of a polygon ``(n, 2)``."""
    p = np.asarray(poly, dtype=float)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def make_ccw(poly) -> np.ndarray:
    """The polygon with its vertices in counter-clockwise order."""
    p = np.asarray(poly, dtype=float)
    return p if polygon_area(p) >= 0 else p[::-1].copy()


def is_convex(poly, *, tol: float = 1e-9) -> bool:
    """Whether a counter-clockwise polygon is convex (collinear vertices allowed)."""
    p = np.asarray(poly, dtype=float)
    e = np.roll(p, -1, axis=0) - p
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    return bool(np.all(cross >= -tol))


def points_in_convex(poly, points, *, tol: float = 0.0) -> np.ndarray:
    """Boolean mask: which ``points (..., 2)`` lie inside the CCW convex ``poly``.

    ``tol`` (metres) grows the polygon: points up to ``tol`` outside an edge count.
    """
    p = np.asarray(poly, dtype=float)
    pts = np.asarray(points, dtype=float)
    inside = np.ones(pts.shape[:-1], dtype=bool)
    for a, b in zip(p, np.roll(p, -1, axis=0)):
        e = b - a
        n = np.hypot(*e)
        if n == 0:
            continue
        cross = (e[0] * (pts[..., 1] - a[1]) - e[1] * (pts[..., 0] - a[0])) / n
        inside &= cross >= -tol
    return inside


def clip_convex(subject, clip) -> np.ndarray:
    """Sutherland-Hodgman intersection of two CCW convex polygons (may be empty)."""
    out = [tuple(v) for v in np.asarray(subject, dtype=float)]
    c = np.asarray(clip, dtype=float)
    for a, b in zip(c, np.roll(c, -1, axis=0)):
        if not out:
            break
        inp, out = out, []

        def side(q):
            return (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])

        for i, cur in enumerate(inp):
            prev = inp[i - 1]
            sc, sp = side(cur), side(prev)
            if sc >= 0:
                if sp < 0:
                    out.append(_intersect(prev, cur, sp, sc))
                out.append(cur)
            elif sp >= 0:
                out.append(_intersect(prev, cur, sp, sc))
    return np.array(out, dtype=float).reshape(-1, 2)


def _intersect(p, q, sp, sq):
    t = sp / (sp - sq)
    return (p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]))


def segment_point_distance(a, b, points) -> np.ndarray:
    """Distance from ``points (..., 2)`` to the segment ``a``-``b``."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    pts = np.asarray(points, dtype=float)
    e = b - a
    ee = float(e @ e)
    t = np.clip(((pts - a) @ e) / ee, 0.0, 1.0) if ee > 0 else np.zeros(pts.shape[:-1])
    closest = a + t[..., None] * e
    return np.hypot(*(pts - closest).T).T if pts.ndim > 1 else float(np.hypot(*(pts - closest)))


def ray_segment_hits(origin, dx, dy, a, b, *, two_sided: bool = False):
    """Ray parameters where rays from ``origin`` cross the segment ``a``-``b``.

    Rays are ``origin + lam * (dx, dy)`` (``dx``, ``dy`` arrays of the same
    shape; for a camera ray ``lam`` is the height above the camera because the
    directions are scaled to unit vertical component). The segment is the
    floor trace of a vertical plane; with ``two_sided=False`` only rays that
    cross it from its left (the side its normal ``(-e_y, e_x)`` points to)
    count, so a wall is seen only from inside its space.

    Returns
    -------
    lam : numpy.ndarray
        Ray parameter of the crossing, ``inf`` where there is none.
    s : numpy.ndarray
        Position along the segment in ``[0, 1]`` (undefined where ``lam`` is inf).
    """
    ox, oy = float(origin[0]), float(origin[1])
    ex, ey = float(b[0] - a[0]), float(b[1] - a[1])
    wx, wy = float(a[0] - ox), float(a[1] - oy)
    # origin + lam d = a + s e  ->  lam (d x e) = w x e,  s (d x e) = w x d
    den = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / den
        lam = (wx * ey - wy * ex) * inv
        s = (wx * dy - wy * dx) * inv
    ok = (s >= 0) & (s <= 1) & (lam > 0)
    if not two_sided:
        # Ray goes from the left of the segment to its right: d x e > 0.
        ok &= den > 0
    lam = np.where(ok, lam, np.inf)
    return lam, s
