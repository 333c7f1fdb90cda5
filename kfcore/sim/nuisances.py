"""Image nuisances of the simulator, each a parameter, all driven by one seed.

Sensor noise, exposure (illumination) drift, motion blur from the speed
between frames, a moving occluder (a person walking past the robot), a dim
or low-contrast camera (``brightness``, ``contrast``: a dark corridor, a
washed-out sensor) and a blackout (the lens covered, the lights off: frames
that show nothing but sensor noise, which break the map's chain). The
random draws of frame ``i`` come from ``numpy.random.default_rng([seed, i])``,
so any frame can be rendered alone and the same seed gives the same bytes.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
import math
from typing import Mapping

import cv2
import numpy as np

__all__ = ["Nuisances", "exposure_gain", "motion_blur_kernel", "apply_photometric",
           "occluder_footprint"]


@dataclass(frozen=True)
class Nuisances:
    """Parameters of the image nuisances (all off by default).

    Parameters
    ----------
    noise_sigma : float
        Standard deviation of additive Gaussian sensor noise, gray levels.
    exposure_drift : float
        Relative amplitude of the slow exposure/illumination gain drift
        (0.1 = the image brightness wanders by about +-10 %).
    drift_period_s : float
        Main period of that drift, seconds.
    motion_blur_s : float
        Exposure time in seconds; the blur is the image motion of the
        ceiling during that time (speed between frames times exposure).
    occluder : bool
        A person (a dark vertical box) walks past in front of the robot.
    occluder_period_s : float
        One person passage every this many seconds (half of it visible).
    brightness : float
        Gain of the whole image (1 = as rendered, 0.2 = a dim corridor: the
        gray levels are five times smaller), applied after ``contrast``.
    contrast : float
        Scale of the gray levels about mid-gray 128 (1 = as rendered, 0.25 = a
        washed-out, low-contrast sensor).
    blackout_start_s, blackout_s : float
        Frames with a timestamp in ``[blackout_start_s, blackout_start_s +
        blackout_s)`` are black (gray level 0, plus the sensor noise);
        ``blackout_s = 0`` (default) is no blackout.
    """

    noise_sigma: float = 0.0
    exposure_drift: float = 0.0
    drift_period_s: float = 60.0
    motion_blur_s: float = 0.0
    occluder: bool = False
    occluder_period_s: float = 30.0
    brightness: float = 1.0
    contrast: float = 1.0
    blackout_start_s: float = 0.0
    blackout_s: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "occluder":
                if not isinstance(v, (bool, np.bool_)):
                    raise ValueError(f"nuisance 'occluder' must be true or false, got {v!r}")
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"nuisance {f.name!r} must be a number >= 0, got {v!r}")
        if self.drift_period_s <= 0 or self.occluder_period_s <= 0:
            raise ValueError("nuisance periods must be > 0")
        if self.exposure_drift >= 0.9:
            raise ValueError(f"nuisance 'exposure_drift' must be < 0.9, got {self.exposure_drift}")
        for name in ("brightness", "contrast"):
            if not 0 < getattr(self, name) <= 4:
                raise ValueError(f"nuisance {name!r} must be > 0 and <= 4, "
                                 f"got {getattr(self, name)!r}")

    @classmethod
    def from_dict(cls, data: Mapping | None) -> "Nuisances":
        """Build from a mapping; an unknown key is named."""
        data = dict(data or {})
        names = [f.name for f in fields(cls)]
        for k in data:
            if k not in names:
                raise ValueError(f"unknown nuisance {k!r}; known: {', '.join(names)}")
        return cls(**data)

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def photometric(self) -> bool:
        return (self.noise_sigma > 0 or self.exposure_drift > 0 or self.motion_blur_s > 0
                or self.brightness != 1.0 or self.contrast != 1.0 or self.blackout_s > 0)

    def blacked_out(self, timestamp: float) -> bool:
        """Whether the frame at ``timestamp`` falls in the blackout."""
        return (self.blackout_s > 0
                and self.blackout_start_s <= timestamp < self.blackout_start_s + self.blackout_s)


def exposure_gain(nuisances: Nuisances, timestamp: float, seed: int) -> float:
    """Brightness gain at ``timestamp``: two seeded sinusoids, amplitude ``exposure_drift``."""
    if nuisances.exposure_drift <= 0:
        return 1.0
    rng = np.random.default_rng([int(seed), 7919])
    ph1, ph2 = rng.uniform(0, 2 * np.pi, 2)
    p = nuisances.drift_period_s
    w = 0.7 * math.sin(2 * math.pi * timestamp / p + ph1) + \
        0.3 * math.sin(2 * math.pi * timestamp / (0.37 * p) + ph2)
    return 1.0 + nuisances.exposure_drift * w


def motion_blur_kernel(shift_px) -> np.ndarray | None:
    """Normalised line kernel for a blur of ``shift_px = (du, dv)`` pixels, or None if < 0.5 px."""
    du, dv = (float(v) for v in shift_px)
    length = math.hypot(du, dv)
    if length < 0.5:
        return None
    half = int(math.ceil(length / 2)) + 1
    k = np.zeros((2 * half + 1, 2 * half + 1), np.float32)
    n = max(2, int(math.ceil(length * 4)))
    for t in np.linspace(-0.5, 0.5, n):
        x, y = half + t * du, half + t * dv
        x0, y0 = int(math.floor(x)), int(math.floor(y))
        fx, fy = x - x0, y - y0
        k[y0, x0] += (1 - fx) * (1 - fy)
        k[y0, x0 + 1] += fx * (1 - fy)
        k[y0 + 1, x0] += (1 - fx) * fy
        k[y0 + 1, x0 + 1] += fx * fy
    return k / k.sum()


def apply_photometric(image: np.ndarray, nuisances: Nuisances, *, index: int, timestamp: float,
                      seed: int, blur_px=(0.0, 0.0)) -> np.ndarray:
    """Blur, gain and noise on a rendered uint8 image; returns uint8 of the same shape."""
    if not nuisances.photometric:
        return image
    img = image
    if nuisances.motion_blur_s > 0:
        k = motion_blur_kernel(blur_px)
        if k is not None:
            img = cv2.filter2D(img, -1, k, borderType=cv2.BORDER_REPLICATE)
    gain = exposure_gain(nuisances, timestamp, seed)
    tone = nuisances.brightness != 1.0 or nuisances.contrast != 1.0
    dark = nuisances.blacked_out(timestamp)
    if nuisances.noise_sigma <= 0 and not tone and not dark:
        if gain == 1.0:
            return img
        return cv2.convertScaleAbs(img, alpha=gain)
    out = img.astype(np.float32)
    if dark:
        out[:] = 0.0
    elif tone:
        # contrast about mid-gray, then the dim gain: out = b * (128 + c * (img - 128))
        out = np.float32(nuisances.brightness) * (
            np.float32(128.0) + np.float32(nuisances.contrast) * (out - np.float32(128.0)))
    out *= gain
    if nuisances.noise_sigma > 0:
        rng = np.random.default_rng([int(seed), int(index)])
        noise = rng.standard_normal(img.shape, dtype=np.float32)
        out += noise * np.float32(nuisances.noise_sigma)
    np.clip(out, 0, 255, out=out)
    return (out + 0.5).astype(np.uint8)


def occluder_footprint(nuisances: Nuisances, timestamp: float, anchor_pose, seed: int):
    """Floor footprint ``(4, 2)`` of the walking person at ``timestamp``, or None.

    In each period the person crosses in front of the pose the robot had at
    the start of the period (``anchor_pose``), from its right to its left, at
    a seeded distance of 0.8-1.6 m, during the first half of the period.
    """
    if not nuisances.occluder:
        return None
    p = nuisances.occluder_period_s
    k = int(math.floor(timestamp / p))
    phase = (timestamp - k * p) / p
    if phase >= 0.5:
        return None
    rng = np.random.default_rng([int(seed), 104729, k])
    ahead = rng.uniform(0.8, 1.6)
    lateral = -2.0 + 4.0 * (phase / 0.5)
    x, y, h = (float(v) for v in anchor_pose)
    c, s = math.cos(h), math.sin(h)
    centre = np.array([x + c * ahead - s * lateral, y + s * ahead + c * lateral])
    half = np.array([[-0.12, -0.22], [0.12, -0.22], [0.12, 0.22], [-0.12, 0.22]])
    rot = np.array([[c, -s], [s, c]])
    return half @ rot.T + centre
