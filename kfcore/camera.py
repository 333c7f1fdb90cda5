"""Camera model and every sign convention of the project, in one place.

Conventions
-----------
World frame
    Floor plane ``(X, Y)`` in metres, ``Z`` up. A robot pose is
    ``(x, y, heading)``; ``heading`` is in radians, counter-clockwise from
    the world ``+X`` axis seen from above.
Body frame
    ``forward`` along the heading, ``left`` 90 degrees counter-clockwise of it.
Camera frame
    The camera sits at the robot's position and looks straight up. Its axes in
    the body frame are ``x_c = forward``, ``y_c = left``, ``z_c = up``
    (a proper rotation, so real images are not mirrored). A point at body
    coordinates ``(forward, left)`` and height ``T_z`` above the camera images
    at ::

        u = cx + fx * forward / T_z        (column, to the right)
        v = cy + fy * left    / T_z        (row, downwards)

    which is eq. (4) of the paper with ``Z = 0`` and the image axes named.
Image offsets
    Matching code works on offsets from the principal point,
    ``p = (u - cx, v - cy)``. Dividing by ``(fx, fy)`` and multiplying by
    ``T_z`` gives metres on the ceiling, in the body frame of that frame.
Rigid motion between two frames (eq. 5)
    For ceiling points seen in frames A and B, in *metric* offsets
    ``q = (p_u / fx, p_v / fy) * T_z`` ::

        q_B = R(alpha) @ q_A + tau,    R(a) = [[cos a, -sin a], [sin a, cos a]]

    With poses ``a = (x_a, y_a, h_a)`` and ``b = (x_b, y_b, h_b)``:
    ``alpha = h_a - h_b`` and ``tau = R(-h_b) @ (a_xy - b_xy)``. The paper's
    eq. (5) writes the same motion with ``R(-dH)``; ``dH`` here is always
    ``h_b - h_a`` (:func:`relative_pose_from_motion`).
Global poses (eq. 24)
    Composition in SE(2) rotates the relative translation by the *global*
    heading of the reference: ``b_xy = a_xy + R(h_a) @ d_xy``,
    ``h_b = h_a + d_h`` (:func:`compose`). Eq. (24) as printed rotates by the
    relative heading; the tests on simulated ground truth show that only the
    global-heading reading reproduces the true poses.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
import functools
import math
import os
from pathlib import Path
from typing import Mapping

import numpy as np

from kfcore.yaml_files import read_yaml

__all__ = [
    "Camera",
    "CAMERA_FIELDS",
    "OPTICS_FIELDS",
    "MAX_TILT_DEG",
    "MAX_IMAGE_SIDE",
    "MAX_CEILING_HEIGHT",
    "rotation",
    "wrap_angle",
    "compose",
    "relative",
    "relative_pose_from_motion",
    "motion_from_relative_pose",
    "tilt_matrix",
]


#: The fields of a camera description, in the order :meth:`Camera.to_dict` writes them.
CAMERA_FIELDS = ("fx", "fy", "cx", "cy", "width", "height", "ceiling_height")
#: The optional fields of a camera: OpenCV's lens distortion (``k1, k2, p1, p2, k3``) and the
#: tilt of the mount (degrees), all 0 for the ideal level camera; :meth:`Camera.to_dict` writes
#: the ones that are not 0.
OPTICS_FIELDS = ("k1", "k2", "p1", "p2", "k3", "tilt_deg", "tilt_azimuth_deg")
#: Largest tilt of the optical axis from vertical that is modelled, degrees.
MAX_TILT_DEG = 10.0
#: Largest width or height of a camera's frames, pixels.
MAX_IMAGE_SIDE = 32768
#: Highest ceiling above a camera, metres.
MAX_CEILING_HEIGHT = 100.0


def rotation(angle: float) -> np.ndarray:
    """2-D rotation matrix ``[[cos, -sin], [sin, cos]]`` of ``angle`` radians."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def wrap_angle(angle):
    """Wrap an angle (scalar or array, radians) into ``[-pi, pi)``."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def compose(pose_a, delta) -> np.ndarray:
    """SE(2) composition: pose ``delta`` given in the frame of ``pose_a``.

    Parameters
    ----------
    pose_a : array_like, shape (3,)
        ``(x, y, heading)`` of the reference in the world.
    delta : array_like, shape (3,)
        ``(dx, dy, dheading)`` of the other pose in the reference's body frame.

    Returns
    -------
    numpy.ndarray, shape (3,)
        ``(x, y, heading)`` of the other pose in the world, heading wrapped.
    """
    xa, ya, ha = (float(v) for v in pose_a)
    dx, dy, dh = (float(v) for v in delta)
    c, s = math.cos(ha), math.sin(ha)
    return np.array([xa + c * dx - s * dy, ya + s * dx + c * dy, float(wrap_angle(ha + dh))])


def relative(pose_a, pose_b) -> np.ndarray:
    """Inverse of :func:`compose`: ``pose_b`` expressed in ``pose_a``'s frame."""
    xa, ya, ha = (float(v) for v in pose_a)
    xb, yb, hb = (float(v) for v in pose_b)
    c, s = math.cos(ha), math.sin(ha)
    ddx, ddy = xb - xa, yb - ya
    return np.array([c * ddx + s * ddy, -s * ddx + c * ddy, float(wrap_angle(hb - ha))])


def relative_pose_from_motion(alpha: float, tau) -> np.ndarray:
    """Relative pose of frame B in frame A's body frame from the image motion.

    Parameters
    ----------
    alpha : float
        Rotation of the metric rigid motion ``q_B = R(alpha) q_A + tau``.
    tau : array_like, shape (2,)
        Its translation, in metres.

    Returns
    -------
    numpy.ndarray, shape (3,)
        ``(dx, dy, dheading)`` such that ``compose(pose_a, result) == pose_b``.
    """
    tau = np.asarray(tau, dtype=float).reshape(2)
    d_xy = -rotation(-alpha) @ tau
    return np.array([d_xy[0], d_xy[1], float(wrap_angle(-alpha))])


def motion_from_relative_pose(delta) -> tuple[float, np.ndarray]:
    """Inverse of :func:`relative_pose_from_motion`: ``(alpha, tau)`` in metres."""
    dx, dy, dh = (float(v) for v in delta)
    alpha = float(wrap_angle(-dh))
    tau = -rotation(alpha) @ np.array([dx, dy])
    return alpha, tau


@dataclass(frozen=True)
class Camera:
    """Pinhole camera looking straight up at a ceiling ``ceiling_height`` above it.

    Parameters
    ----------
    fx, fy : float
        Focal lengths in pixels (``f / dx`` and ``f / dy`` of eq. 1).
    cx, cy : float
        Principal point in pixels.
    width, height : int
        Image size in pixels.
    ceiling_height : float
        ``T_z`` of the paper: height of the ceiling above the camera, metres.
    k1, k2, p1, p2, k3 : float, optional
        Lens distortion, OpenCV's model, on normalized coordinates
        ``(x, y) = ((u - cx) / fx, (v - cy) / fy)`` of the ideal ray:
        ``x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)``,
        ``y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y``.
        All 0 (the default): no distortion.
    tilt_deg, tilt_azimuth_deg : float, optional
        Tilt of the mount: the optical axis leans ``tilt_deg`` (0 .. :data:`MAX_TILT_DEG`)
        from vertical towards body azimuth ``tilt_azimuth_deg`` (0 = forward, 90 = left),
        as in a simulator scene (:meth:`tilt_rotation`). 0: a level camera.

    The frames of a camera with distortion or tilt are made those of :meth:`level` (same
    ``fx .. ceiling_height``, no distortion, no tilt) by one remap before anything else
    (:class:`kfcore.matching.rectify.Rectifier`); the matching reads only the first seven
    fields.

    Raises
    ------
    ValueError
        One line naming the field, for values no real upward-looking camera
        has: a NaN or infinite value; ``fx``, ``fy`` or ``ceiling_height`` not
        positive; a width or height that is not a positive integer or is over
        :data:`MAX_IMAGE_SIDE`; a ceiling over :data:`MAX_CEILING_HEIGHT`
        metres; a principal point outside the image; ``fx / ceiling_height``
        (``fy / ceiling_height``), the pixels of one ceiling metre, under one
        pixel or over the image width (height); a tilt outside 0 .. :data:`MAX_TILT_DEG`
        degrees; distortion or tilt that cannot be a real camera: the image folds over
        (the distortion stops growing with the radius before the image corners, or a
        corner of the level image falls behind the tilted camera).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    ceiling_height: float
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0
    tilt_deg: float = 0.0
    tilt_azimuth_deg: float = 0.0

    def __post_init__(self):
        # one line per refusal, naming the field first (Camera.from_yaml puts the file's line
        # of that field in front): values that cannot be a real upward-looking camera are
        # refused here, before they reach the matching (fx = 1e300 used to loop forever there)
        for name in ("fx", "fy", "ceiling_height"):
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value) and value > 0):
                raise ValueError(f"Camera.{name} must be a positive finite number, got {value!r}")
        for name in ("cx", "cy"):
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value)):
                raise ValueError(f"Camera.{name} must be a finite number, got {value!r}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool)
                    and value > 0):
                raise ValueError(f"Camera.{name} must be a positive integer, got {value!r}")
            if value > MAX_IMAGE_SIDE:
                raise ValueError(f"Camera.{name} is {value} pixels, more than the "
                                 f"{MAX_IMAGE_SIDE} a frame may have")
        if self.ceiling_height > MAX_CEILING_HEIGHT:
            raise ValueError(f"Camera.ceiling_height is {self.ceiling_height:g} m, higher than "
                             f"any ceiling above a camera (at most {MAX_CEILING_HEIGHT:g} m; "
                             "it is in metres)")
        for name, side in (("cx", "width"), ("cy", "height")):
            value, size = getattr(self, name), getattr(self, side)
            if not -0.5 <= value <= size - 0.5:
                raise ValueError(f"Camera.{name} is {value:g}, outside the image (the principal "
                                 f"point lies within -0.5 .. {size - 0.5:g} for a {side} of "
                                 f"{size} pixels)")
        for name, side in (("fx", "width"), ("fy", "height")):
            per_metre, size = getattr(self, name) / self.ceiling_height, getattr(self, side)
            if not 1.0 <= per_metre <= size:
                what = ("less than one pixel" if per_metre < 1.0
                        else f"more than the image {side} ({size} pixels)")
                raise ValueError(f"Camera.{name} / ceiling_height is {per_metre:.4g} pixels per "
                                 f"ceiling metre, {what}: {name} (pixels) or ceiling_height "
                                 "(metres) is wrong")
        for name in OPTICS_FIELDS:
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value)):
                raise ValueError(f"Camera.{name} must be a finite number, got {value!r}")
        if not 0.0 <= self.tilt_deg <= MAX_TILT_DEG:
            raise ValueError(f"Camera.tilt_deg is {self.tilt_deg:g} deg; a tilt from 0 to "
                             f"{MAX_TILT_DEG:g} deg is modelled (the azimuth, tilt_azimuth_deg, "
                             "gives its direction)")
        _check_optics(self)

    # -- construction -----------------------------------------------------
    @classmethod
    def from_fov(cls, width: int = 320, height: int = 240, *, fov_deg: float = 100.0,
                 ceiling_height: float = 2.5) -> "Camera":
        """Square-pixel camera with horizontal field of view ``fov_deg``."""
        if not 1.0 < fov_deg < 179.0:
            raise ValueError(f"fov_deg must be between 1 and 179 degrees, got {fov_deg!r}")
        f = (width / 2.0) / math.tan(math.radians(fov_deg) / 2.0)
        return cls(fx=f, fy=f, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0,
                   width=int(width), height=int(height), ceiling_height=float(ceiling_height))

    @classmethod
    def from_dict(cls, data: Mapping) -> "Camera":
        """Build from a mapping with the field names; a missing key or a non-number is named.

        Numbers given as text (``"1e2"``) are read; a width or height that is
        not a whole number is refused (never rounded).
        """
        missing = [k for k in CAMERA_FIELDS if k not in data]
        if missing:
            raise ValueError(f"camera description is missing {', '.join(missing)}")
        # a stored optics field of None (an old store never has one) is the default
        return cls(**_field_values(data, "Camera."))

    @classmethod
    def from_yaml(cls, path, *, overrides: Mapping | None = None) -> "Camera":
        """Read a camera file: the only reader of camera YAML in the project.

        Parameters
        ----------
        path : str or os.PathLike
            A YAML file with ``fx, fy, cx, cy`` (pixels), ``width, height``
            (pixels, whole numbers) and ``ceiling_height`` (metres above the
            camera), at the top level or under ``camera:`` (so a simulator
            ``scene.yaml`` is a camera file too); optionally the lens distortion
            ``k1, k2, p1, p2, k3`` and the tilt ``tilt_deg, tilt_azimuth_deg``
            (:data:`OPTICS_FIELDS`). Other keys are ignored.
        overrides : mapping, optional
            Field values that replace the file's or supply the ones it lacks
            (command-line flags such as ``--ceiling-height``).

        Returns
        -------
        Camera

        Raises
        ------
        FileNotFoundError
            ``path`` does not exist.
        ValueError
            One line naming the file and the problem, ``file:line: problem``
            where the line is known: what :func:`kfcore.yaml_files.read_yaml`
            refuses (a folder, over 1 MiB, not UTF-8, a YAML syntax error,
            anchors and aliases, duplicate keys), not a mapping, missing
            fields, a value that is not a number, a width or height that is not
            a whole number, or a value the camera refuses (see the class).
        """
        path = Path(os.fspath(path))
        doc, lines = read_yaml(path, what="camera file")
        block = ()
        if isinstance(doc, dict) and "camera" in doc:
            doc, block = doc["camera"], ("camera",)     # the camera block of a simulator scene.yaml
        if not isinstance(doc, dict):
            raise ValueError(f"{path}: does not describe a camera (expected a mapping with "
                             f"{', '.join(CAMERA_FIELDS)}, at the top level or under 'camera:')")
        overrides = dict(overrides or {})
        data = {**doc, **overrides}
        missing = [k for k in CAMERA_FIELDS if k not in data]
        if missing:
            hint = (" (ceiling_height is the height of the ceiling above the camera, metres)"
                    if "ceiling_height" in missing else "")
            raise ValueError(f"{path}: the camera is missing {', '.join(missing)}{hint}")

        def where(name: str) -> str:
            name = name.rstrip(":")
            line = None if name in overrides else lines.get(block + (name,))
            return f"{path}:{line}: " if line is not None else f"{path}: "

        try:
            values = _field_values(data, "")
        except ValueError as exc:
            raise ValueError(f"{where(str(exc).split(' ', 1)[0])}{exc}") from None
        try:
            return cls(**values)
        except ValueError as exc:
            message = str(exc).removeprefix("Camera.")
            raise ValueError(f"{where(message.split(' ', 1)[0])}{message}") from None

    def to_dict(self) -> dict:
        """The fields as a dict: the seven of :data:`CAMERA_FIELDS`, the optics that are not 0."""
        return {k: v for k, v in asdict(self).items() if k in CAMERA_FIELDS or v != 0}

    def write_yaml(self, path, *, comment: str = "") -> Path:
        """Write the camera file :meth:`from_yaml` reads (atomically: a temporary file renamed).

        ``comment`` (lines of text) goes on top as ``#`` comments. The optics are
        written when not 0. Returns the path.
        """
        path = Path(os.fspath(path))
        lines = [f"# {line}".rstrip() for line in comment.splitlines()]
        for key, value in self.to_dict().items():
            lines.append(f"{key}: {value if isinstance(value, int) else repr(float(value))}")
        tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        try:
            tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        return path

    # -- optics (distortion, tilt) ----------------------------------------------
    @property
    def has_distortion(self) -> bool:
        return any(getattr(self, k) != 0 for k in ("k1", "k2", "p1", "p2", "k3"))

    @property
    def is_tilted(self) -> bool:
        return self.tilt_deg != 0

    @property
    def is_level(self) -> bool:
        """No distortion and no tilt: frames need no rectification."""
        return not (self.has_distortion or self.is_tilted)

    def level(self) -> "Camera":
        """The camera of the rectified frames: the same ``fx .. ceiling_height``, no optics."""
        return Camera(**{k: getattr(self, k) for k in CAMERA_FIELDS})

    def optics(self) -> dict:
        """The :data:`OPTICS_FIELDS` with their values (all of them, 0 included)."""
        return {k: float(getattr(self, k)) for k in OPTICS_FIELDS}

    @property
    def intrinsic_matrix(self) -> np.ndarray:
        """``K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def distortion_coefficients(self) -> np.ndarray:
        """``(k1, k2, p1, p2, k3)``, OpenCV's order."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3], dtype=float)

    def tilt_rotation(self) -> np.ndarray:
        """Rotation (3x3) of the camera's axes in the body frame: ``ray_body = R @ ray_camera``."""
        return tilt_matrix(self.tilt_deg, self.tilt_azimuth_deg)

    def distort_normalized(self, xy) -> np.ndarray:
        """Ideal normalized coordinates ``(..., 2)`` to distorted ones (the model above)."""
        return _distort(np.asarray(xy, dtype=float), self.distortion_coefficients)[0]

    def undistort_normalized(self, xy_distorted) -> np.ndarray:
        """Inverse of :meth:`distort_normalized` (Newton's method); NaN where it has no solution."""
        return _undistort(np.asarray(xy_distorted, dtype=float), self.distortion_coefficients)

    def check_frame_size(self, width: int, height: int, *, name: str = "frame",
                         whose: str = "the camera") -> None:
        """Raise a one-line ValueError when a frame of ``width x height`` is not this camera's size.

        The one frame-vs-camera check of the project (frames, keyframe images,
        sources); ``name`` says which frame, ``whose`` which camera.
        """
        if (int(width), int(height)) != (self.width, self.height):
            raise ValueError(f"{name} is {int(width)} x {int(height)} pixels but {whose} is "
                             f"{self.width} x {self.height}; give the camera of these frames "
                             "(Camera.scaled for a resized video)")

    def scaled(self, width: int, height: int) -> "Camera":
        """The same camera resampled to another image size."""
        sx, sy = width / self.width, height / self.height
        return Camera(fx=self.fx * sx, fy=self.fy * sy, cx=(self.cx + 0.5) * sx - 0.5,
                      cy=(self.cy + 0.5) * sy - 0.5, width=int(width), height=int(height),
                      ceiling_height=self.ceiling_height)

    # -- scale --------------------------------------------------------------
    @property
    def pixels_per_metre(self) -> tuple[float, float]:
        """``s = f / (dx * T_z)`` for the two image axes (pixels per ceiling metre)."""
        return self.fx / self.ceiling_height, self.fy / self.ceiling_height

    @property
    def principal_point(self) -> np.ndarray:
        return np.array([self.cx, self.cy])

    # -- conversions ----------------------------------------------------------
    def pixels_to_offsets(self, uv) -> np.ndarray:
        """Pixel coordinates ``(u, v)`` to offsets from the principal point."""
        return np.asarray(uv, dtype=float) - self.principal_point

    def offsets_to_pixels(self, p) -> np.ndarray:
        return np.asarray(p, dtype=float) + self.principal_point

    def pixels_to_metres(self, uv) -> np.ndarray:
        """Pixels ``(..., 2)`` to ceiling metres ``(forward, left)`` in the body frame."""
        p = self.pixels_to_offsets(uv)
        sx, sy = self.pixels_per_metre
        return p / np.array([sx, sy])

    def metres_to_pixels(self, q) -> np.ndarray:
        """Ceiling metres ``(forward, left)`` ``(..., 2)`` to pixels ``(u, v)``."""
        sx, sy = self.pixels_per_metre
        return np.asarray(q, dtype=float) * np.array([sx, sy]) + self.principal_point

    def project_body(self, points_body) -> np.ndarray:
        """Project body-frame 3-D points ``(forward, left, up)`` (up relative to the camera).

        Points at or below the camera plane give NaN.
        """
        pts = np.asarray(points_body, dtype=float)
        up = pts[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(up > 0, self.cx + self.fx * pts[..., 0] / up, np.nan)
            v = np.where(up > 0, self.cy + self.fy * pts[..., 1] / up, np.nan)
        return np.stack([u, v], axis=-1)

    def project_world(self, points_world, pose, camera_z: float = 0.0) -> np.ndarray:
        """Project world points ``(X, Y, Z)`` seen from robot ``pose``.

        ``camera_z`` is the camera's height above the floor; ``Z`` is measured
        from the floor too.
        """
        pts = np.asarray(points_world, dtype=float)
        x, y, h = (float(v) for v in pose)
        c, s = math.cos(h), math.sin(h)
        dx, dy = pts[..., 0] - x, pts[..., 1] - y
        body = np.stack([c * dx + s * dy, -s * dx + c * dy, pts[..., 2] - camera_z], axis=-1)
        return self.project_body(body)

    def motion_matrix_pixels(self, alpha: float, tau_m) -> np.ndarray:
        """2x3 affine matrix mapping pixels of A to pixels of B for a ceiling motion.

        ``alpha`` and ``tau_m`` (metres) as in the module docstring; with
        ``fx != fy`` the pixel map is affine, not rigid.
        """
        sx, sy = self.pixels_per_metre
        S = np.diag([sx, sy])
        Sinv = np.diag([1.0 / sx, 1.0 / sy])
        A = S @ rotation(alpha) @ Sinv
        c = self.principal_point
        t = S @ np.asarray(tau_m, dtype=float) + c - A @ c
        return np.hstack([A, t[:, None]])


def tilt_matrix(tilt_deg: float, azimuth_deg: float) -> np.ndarray:
    """Rotation (3x3, body from camera) of an optical axis leaning ``tilt_deg`` towards ``azimuth_deg``.

    The axis of the rotation is horizontal, 90 degrees counter-clockwise of the
    azimuth, so the camera's ``z`` axis moves towards body azimuth ``azimuth_deg``
    (0 = forward, 90 = left). No rotation about the optical axis (no yaw).
    """
    t, a = math.radians(tilt_deg), math.radians(azimuth_deg)
    k = np.array([-math.sin(a), math.cos(a), 0.0])
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(t) * kx + (1 - math.cos(t)) * kx @ kx


def _distort(xy: np.ndarray, coeffs: np.ndarray, *, jacobian: bool = False):
    """OpenCV's distortion of normalized points ``(..., 2)`` and, optionally, its Jacobian ``(..., 2, 2)``."""
    k1, k2, p1, p2, k3 = (float(c) for c in coeffs)
    x, y = xy[..., 0], xy[..., 1]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    out = np.stack([xd, yd], axis=-1)
    if not jacobian:
        return out, None
    slope = 2 * k1 + r2 * (4 * k2 + 6 * k3 * r2)       # d radial / d(x or y) = slope * (x or y)
    j = np.empty(xy.shape + (2,))
    j[..., 0, 0] = radial + slope * x * x + 2 * p1 * y + 6 * p2 * x
    j[..., 0, 1] = slope * x * y + 2 * p1 * x + 2 * p2 * y
    j[..., 1, 0] = slope * x * y + 2 * p1 * x + 2 * p2 * y
    j[..., 1, 1] = radial + slope * y * y + 6 * p1 * y + 2 * p2 * x
    return out, j


def _undistort(xy_d: np.ndarray, coeffs: np.ndarray, *, iterations: int = 30) -> np.ndarray:
    """Newton's method for :func:`_distort` ``= xy_d``, from ``xy_d``; NaN where it did not converge."""
    xy = xy_d.copy()
    for _ in range(iterations):
        f, j = _distort(xy, coeffs, jacobian=True)
        r = f - xy_d
        if not np.any(np.abs(r) > 1e-13):            # converged everywhere (NaN carries on)
            break
        det = j[..., 0, 0] * j[..., 1, 1] - j[..., 0, 1] * j[..., 1, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            dx = (j[..., 1, 1] * r[..., 0] - j[..., 0, 1] * r[..., 1]) / det
            dy = (j[..., 0, 0] * r[..., 1] - j[..., 1, 0] * r[..., 0]) / det
        step = np.stack([dx, dy], axis=-1)
        # damped where a full step would jump far (outside the model's monotone range)
        size = np.linalg.norm(step, axis=-1, keepdims=True)
        limit = 0.25 * (1.0 + np.linalg.norm(xy, axis=-1, keepdims=True))
        xy = xy - np.where(size > limit, step * limit / np.maximum(size, 1e-300), step)
    f, j = _distort(xy, coeffs, jacobian=True)
    det = j[..., 0, 0] * j[..., 1, 1] - j[..., 0, 1] * j[..., 1, 0]
    bad = ~(np.linalg.norm(f - xy_d, axis=-1) < 1e-9) | ~(det > 0)
    xy[bad] = np.nan
    return xy


def _image_border_pixels(cam: "Camera", n: int = 16) -> np.ndarray:
    """Pixels ``(4n, 2)`` around the outer edge of the image (pixel edges, -0.5 .. size - 0.5)."""
    w, h = cam.width - 0.5, cam.height - 0.5
    t = np.linspace(0.0, 1.0, n, endpoint=False)
    top = np.column_stack([-0.5 + t * (w + 0.5), np.full(n, -0.5)])
    right = np.column_stack([np.full(n, w), -0.5 + t * (h + 0.5)])
    bottom = np.column_stack([w - t * (w + 0.5), np.full(n, h)])
    left = np.column_stack([np.full(n, -0.5), h - t * (h + 0.5)])
    return np.concatenate([top, right, bottom, left])


def _check_optics(cam: "Camera") -> None:
    """Refuse distortion or tilt under which the image folds over (one line, the field first)."""
    if cam.is_level:
        return
    _check_optics_of(tuple(getattr(cam, f.name) for f in fields(cam)))


@functools.lru_cache(maxsize=64)
def _check_optics_of(values: tuple) -> None:
    """:func:`_check_optics` of a camera's field values (cached: cameras are made often)."""
    cam = object.__new__(Camera)                      # the values were validated one by one
    for f, value in zip(fields(Camera), values):
        object.__setattr__(cam, f.name, value)
    border = _image_border_pixels(cam)
    norm = (border - cam.principal_point) / np.array([cam.fx, cam.fy])
    # the level image's border as rays of the tilted camera (what the rectifying remap samples)
    rays = np.column_stack([norm, np.ones(len(norm))]) @ cam.tilt_rotation()   # R^T @ ray
    if cam.is_tilted:
        if not np.all(rays[:, 2] > 1e-6):
            raise ValueError(f"Camera.tilt_deg {cam.tilt_deg:g} folds the image over: the level "
                             "view's corners fall behind the tilted camera")
        quad = rays[::len(border) // 4, :2] / rays[::len(border) // 4, 2:]
        edges = np.roll(quad, -1, axis=0) - quad
        turns = edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1] - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
        if not (np.all(turns > 0) or np.all(turns < 0)):
            raise ValueError(f"Camera.tilt_deg {cam.tilt_deg:g} folds the image over: the level "
                             "view's corners are not a convex quad in the tilted image")
    if not cam.has_distortion:
        return
    first = next(k for k in ("k1", "k2", "p1", "p2", "k3") if getattr(cam, k) != 0)
    coeffs = cam.distortion_coefficients
    words = ", ".join(f"{k} {getattr(cam, k):g}" for k in ("k1", "k2", "p1", "p2", "k3")
                      if getattr(cam, k) != 0)
    ideal_border = _undistort(norm, coeffs)            # the rays of the recorded image's border
    if not np.all(np.isfinite(ideal_border)):
        raise ValueError(f"Camera.{first}: the distortion ({words}) folds the image over: it "
                         "stops growing before the image border, so no ray reaches the image "
                         "corners (no real lens has these coefficients for this image)")
    sampled = rays[:, :2] / rays[:, 2:]
    reach = max(float(np.abs(ideal_border).max()), float(np.abs(sampled).max()))
    g = np.linspace(-reach, reach, 61)
    grid = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    _, j = _distort(grid, coeffs, jacobian=True)
    det = j[:, 0, 0] * j[:, 1, 1] - j[:, 0, 1] * j[:, 1, 0]
    if not np.all(det > 0):
        worst = grid[int(np.argmin(det))]
        raise ValueError(f"Camera.{first}: the distortion ({words}) folds the image over at "
                         f"normalized radius {float(np.hypot(*worst)):.3g}, within the image "
                         "(no real lens has these coefficients for this image)")


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _number(value) -> float | None:
    """``value`` as a float when it is a number (or text of one, as YAML 1.1 leaves ``1e2``), else None.

    An integer too large for a float is infinite (and then refused as such).
    """
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float, np.integer, np.floating)):
        try:
            return float(value)
        except OverflowError:
            return math.inf if value > 0 else -math.inf
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return None
    return None


def _field_values(data: Mapping, prefix: str) -> dict:
    """The camera fields of ``data`` as numbers (``prefix`` starts each message).

    The seven of :data:`CAMERA_FIELDS` must be there; the :data:`OPTICS_FIELDS` are read
    when present (``None`` is the default, 0).
    """
    values = {}
    for name in CAMERA_FIELDS + OPTICS_FIELDS:
        if name in OPTICS_FIELDS and data.get(name) is None:
            continue
        value = _number(data[name])
        if value is None:
            raise ValueError(f"{prefix}{name} must be a number, got {data[name]!r}")
        if name in ("width", "height"):
            if not (math.isfinite(value) and value == int(value)):
                raise ValueError(f"{prefix}{name} must be a whole number of pixels, "
                                 f"got {data[name]!r}")
            value = int(value)
        values[name] = value
    return values
