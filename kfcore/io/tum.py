"""TUM trajectory files (``timestamp tx ty tz qx qy qz qw``, one pose a line): floor poses
``(x, y, heading)`` with z = 0 and a rotation about ``+z``.

The one reader and writer of the project: localization writes its estimate
with it, the simulator its ground truth, the evaluation reads both.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path

import numpy as np

__all__ = ["Trajectory", "read_tum", "write_tum", "yaw_to_quaternion", "quaternion_to_yaw"]


def yaw_to_quaternion(yaw) -> np.ndarray:
    """``(qx, qy, qz, qw)`` of a rotation by ``yaw`` radians about ``+z``."""
    yaw = np.asarray(yaw, dtype=np.float64)
    return np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)],
                    axis=-1)


def quaternion_to_yaw(q) -> np.ndarray:
    """Yaw (rotation about ``+z``) of quaternions ``(..., 4)`` in ``(qx, qy, qz, qw)`` order."""
    q = np.asarray(q, dtype=np.float64)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


@dataclass
class Trajectory:
    """Timestamped floor poses.

    Attributes
    ----------
    timestamps : (N,) float64, seconds
    poses : (N, 3) float64, ``x, y`` metres and heading radians
    z : (N,) float64, the file's z (0 for floor poses)
    """

    timestamps: np.ndarray
    poses: np.ndarray
    z: np.ndarray | None = None

    def __len__(self):
        return int(self.timestamps.size)

    @property
    def xy(self) -> np.ndarray:
        return self.poses[:, :2]


def read_tum(path) -> Trajectory:
    """Read a TUM trajectory file.

    Raises
    ------
    FileNotFoundError
        When the file does not exist.
    ValueError
        Naming the line of a malformed row (not 8 numbers, NaN), or an empty file.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"trajectory file not found: {path}")
    if path.is_dir():
        raise ValueError(f"{path} is a folder, expected a TUM trajectory file")
    rows = []
    with open(path, encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, 1):
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            parts = text.replace(",", " ").split()
            if len(parts) != 8:
                raise ValueError(f"{path}:{lineno}: a TUM line has 8 numbers "
                                 f"(timestamp x y z qx qy qz qw), got {len(parts)}")
            try:
                vals = [float(p) for p in parts]
            except ValueError:
                raise ValueError(f"{path}:{lineno}: not a number in {text!r}") from None
            if not all(math.isfinite(v) for v in vals):
                raise ValueError(f"{path}:{lineno}: non-finite value in {text!r}")
            rows.append(vals)
    if not rows:
        raise ValueError(f"{path} holds no poses (empty TUM file)")
    a = np.array(rows)
    q = a[:, 4:8]
    norms = np.linalg.norm(q, axis=1)
    if (norms < 1e-9).any():
        bad = int(np.argmax(norms < 1e-9))
        raise ValueError(f"{path}: pose {bad} has a zero quaternion")
    poses = np.column_stack([a[:, 1], a[:, 2], quaternion_to_yaw(q / norms[:, None])])
    return Trajectory(timestamps=a[:, 0], poses=poses, z=a[:, 3])


def write_tum(path, timestamps, poses) -> Path:
    """Write floor poses ``(N, 3)`` as a TUM trajectory (z = 0); returns the path.

    Written to a temporary file beside, then renamed: an interrupted write
    never leaves half a file.
    """
    path = Path(path)
    ts = np.asarray(timestamps, dtype=np.float64).reshape(-1)
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    if ts.size != p.shape[0]:
        raise ValueError(f"{ts.size} timestamps but {p.shape[0]} poses")
    if not (np.isfinite(ts).all() and np.isfinite(p).all()):
        raise ValueError("timestamps and poses must be finite (leave not-localized frames out)")
    q = yaw_to_quaternion(p[:, 2])
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write("# timestamp x y z qx qy qz qw\n")
            for t, (x, y, _), qq in zip(ts, p, q):
                fh.write(f"{t:.6f} {x:.6f} {y:.6f} 0.000000 {qq[0]:.9f} {qq[1]:.9f} "
                         f"{qq[2]:.9f} {qq[3]:.9f}\n")
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)        # an error (disk full, a folder at path) leaves nothing
    return path
