"""Wheel odometry of a simulated run: what the robot's encoders would have said.

The robot of the simulator drives straight and turns in place (the segments of
:mod:`kfcore.sim.trajectory`). Between two frames its wheels measure a forward
distance and a rotation; the measurement of step ``k`` (frame ``k - 1`` to
frame ``k``) is

.. code-block:: text

    distance_k = D_k * (1 + scale_error)      + noise_m   * sqrt(D_k / 1 m) * n1 + slip_d
    rotation_k = R_k * (1 + turn_scale_error) + noise_deg * sqrt(W_k / 1 m) * n2 + slip_r

with ``D_k`` the distance driven, ``R_k`` the rotation turned, ``W_k = D_k +
wheel_base / 2 * |R_k|`` the travel of the wheels, ``n1, n2`` standard normal
draws, and ``slip_d, slip_r`` the errors of the wheel slips of the step (a
Poisson number of slips with mean ``slip_rate * W_k``, each adding
``N(0, slip_m^2)`` to the distance and ``N(0, slip_deg^2)`` to the rotation).
The noise is a random walk: its variance grows with the distance travelled,
not with the number of frames, and a robot standing still measures nothing.

The measured pieces are integrated in the order they happened (drive along
the current heading, turn in place) from the ground-truth pose of the first
frame, so with every error set to zero the odometry *is* the ground truth.
While the robot is carried (a kidnap) its wheels do not turn: the carry is not
in the odometry, which then disagrees with the ground truth, as a real
robot's would.

The random draws come from ``numpy.random.default_rng([seed, ODOMETRY_STREAM])``:
the same seed gives the same odometry.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Mapping, Sequence

import numpy as np

from kfcore.camera import wrap_angle
from kfcore.parameters import Parameters, number

__all__ = ["OdometryParams", "WheelOdometry", "simulate_odometry", "odometry_params",
           "ODOMETRY_STREAM"]

#: Second word of the odometry's random seed (keeps its draws apart from the image noise).
ODOMETRY_STREAM = 0x6F646F


@dataclass(frozen=True)
class OdometryParams(Parameters):
    """Errors of the simulated wheel odometry (the ``odometry`` block of a run).

    Parameters
    ----------
    scale_error : float
        Relative error of the measured distance (wrong wheel radius):
        ``0.01`` measures 1.01 m for every metre driven.
    turn_scale_error : float
        Relative error of the measured rotation (wrong wheel base).
    noise_m : float
        Standard deviation of the random distance error after 1 m driven,
        metres (it grows as the square root of the distance).
    noise_deg : float
        Standard deviation of the random heading error after 1 m of wheel
        travel, degrees (grows as the square root of the travel; a turn in
        place of ``a`` radians is ``wheel_base / 2 * a`` metres of travel).
    slip_rate : float
        Mean number of wheel slips per metre of travel.
    slip_m : float
        Standard deviation of the distance error of one slip, metres.
    slip_deg : float
        Standard deviation of the heading error of one slip, degrees.
    wheel_base : float
        Distance between the wheels, metres.
    seed : int or None
        Seed of the random errors; ``None``: the run's seed.
    """

    scale_error: float = number(0.01, low=-0.5, high=0.5)
    turn_scale_error: float = number(0.01, low=-0.5, high=0.5)
    noise_m: float = number(0.005, low=0.0, high=1.0, unit="m")
    noise_deg: float = number(0.2, low=0.0, high=30.0, unit="deg")
    slip_rate: float = number(0.01, low=0.0, high=10.0)
    slip_m: float = number(0.05, low=0.0, high=1.0, unit="m")
    slip_deg: float = number(2.0, low=0.0, high=90.0, unit="deg")
    wheel_base: float = number(0.3, low=0.05, high=2.0, unit="m")
    seed: int | None = number(None, low=0, integer=True, none_means="the run's seed")

    _whole_floats_are_integers = True

    @classmethod
    def exact(cls) -> "OdometryParams":
        """Odometry without any error (it equals the ground truth except across kidnaps)."""
        return cls(scale_error=0.0, turn_scale_error=0.0, noise_m=0.0, noise_deg=0.0,
                   slip_rate=0.0)


@dataclass(frozen=True)
class WheelOdometry:
    """The odometry of a run, one row per frame of its ground truth.

    Attributes
    ----------
    timestamps : (N,) float64
        The frames' timestamps.
    poses : (N, 3) float64
        Integrated odometry ``x, y, heading`` (heading wrapped to ``[-pi, pi)``),
        starting at the ground-truth pose of frame 0.
    true_steps : (N, 2) float64
        What the wheels really did from frame ``k - 1`` to ``k``: distance
        driven (m) and rotation (rad); row 0 is zero; carries count nothing.
    measured_steps : (N, 2) float64
        What the encoders measured for the same steps.
    slips : (N,) int64
        Number of wheel slips in each step.
    params : OdometryParams
    seed : int
        The seed actually used.
    """

    timestamps: np.ndarray
    poses: np.ndarray
    true_steps: np.ndarray
    measured_steps: np.ndarray
    slips: np.ndarray
    params: OdometryParams
    seed: int

    def __len__(self) -> int:
        return int(self.timestamps.size)


def _wheel_pieces(segments: Sequence, timestamps: np.ndarray):
    """The wheel motion cut at the frame times: ``(step, distance, rotation)`` per piece, in order.

    A piece of a ``drive`` segment has a distance, of a ``turn`` a rotation;
    ``pause`` and ``carry`` (the wheels do not turn) give none. ``step`` k is
    the interval from frame ``k - 1`` to frame ``k``; pieces before frame 0
    or after the last frame are dropped.
    """
    ts = np.asarray(timestamps, dtype=np.float64)
    steps, dists, rots = [], [], []
    for seg in segments:
        if seg.kind not in ("drive", "turn") or seg.t1 <= seg.t0:
            continue
        inner = ts[(ts > seg.t0) & (ts < seg.t1)]
        cuts = np.concatenate([[seg.t0], inner, [seg.t1]])
        frac = np.diff(cuts) / (seg.t1 - seg.t0)
        k = np.searchsorted(ts, cuts[:-1], side="right")
        if seg.kind == "drive":
            length = math.hypot(seg.end[0] - seg.start[0], seg.end[1] - seg.start[1])
            d, r = frac * length, np.zeros_like(frac)
        else:
            d, r = np.zeros_like(frac), frac * (seg.end[2] - seg.start[2])
        steps.append(k)
        dists.append(d)
        rots.append(r)
    if not steps:
        return np.zeros(0, np.int64), np.zeros(0), np.zeros(0)
    k, d, r = np.concatenate(steps), np.concatenate(dists), np.concatenate(rots)
    keep = (k >= 1) & (k < ts.size)
    return k[keep].astype(np.int64), d[keep], r[keep]


def simulate_odometry(segments: Sequence, timestamps, start_pose, params: OdometryParams | None = None,
                      *, seed: int = 0) -> WheelOdometry:
    """The wheel odometry at ``timestamps`` of a robot following ``segments``.

    Parameters
    ----------
    segments : sequence of kfcore.sim.trajectory.Segment
        The timed path (``Trajectory.segments``).
    timestamps : (N,) array_like
        Increasing frame times (the ground truth's ``timestamp`` column).
    start_pose : (3,) array_like
        Ground-truth pose of the first frame; the odometry starts there.
    params : OdometryParams, optional
        The errors (default ``OdometryParams()``).
    seed : int
        Used when ``params.seed`` is None.

    Returns
    -------
    WheelOdometry
    """
    params = OdometryParams() if params is None else params
    if not isinstance(params, OdometryParams):
        raise ValueError(f"odometry parameters must be an OdometryParams, got {params!r}")
    ts = np.asarray(timestamps, dtype=np.float64).reshape(-1)
    n = ts.size
    if n == 0:
        raise ValueError("no frames: the odometry needs at least one timestamp")
    if n > 1 and not np.all(np.diff(ts) > 0):
        raise ValueError("frame timestamps must increase")
    used_seed = int(params.seed if params.seed is not None else seed)
    k, d, r = _wheel_pieces(segments, ts)
    true_d = np.bincount(k, weights=d, minlength=n)
    true_r = np.bincount(k, weights=r, minlength=n)
    abs_r = np.bincount(k, weights=np.abs(r), minlength=n)
    travel = true_d + 0.5 * params.wheel_base * abs_r
    # all draws every time, so that changing one error does not reshuffle the others
    rng = np.random.default_rng([used_seed, ODOMETRY_STREAM])
    n_d, n_r = rng.standard_normal(n), rng.standard_normal(n)
    slips = rng.poisson(params.slip_rate * travel)
    s_d, s_r = rng.standard_normal(n), rng.standard_normal(n)
    slips[0] = 0
    noise_d = params.noise_m * np.sqrt(true_d) * n_d + params.slip_m * np.sqrt(slips) * s_d
    noise_r = math.radians(params.noise_deg) * np.sqrt(travel) * n_r \
        + math.radians(params.slip_deg) * np.sqrt(slips) * s_r
    noise_d[0] = noise_r[0] = 0.0
    # pieces in the order they happened, each step closed by its noise piece
    steps = np.arange(n)
    all_k = np.concatenate([k, steps])
    last = np.concatenate([np.zeros(k.size, np.int64), np.ones(n, np.int64)])
    seq = np.concatenate([np.arange(k.size), np.zeros(n, np.int64)])
    order = np.lexsort((seq, last, all_k))
    dist = np.concatenate([d * (1.0 + params.scale_error), noise_d])[order]
    rot = np.concatenate([r * (1.0 + params.turn_scale_error), noise_r])[order]
    x0, y0, h0 = (float(v) for v in start_pose)
    heading_after = h0 + np.cumsum(rot)
    heading_before = heading_after - rot
    xs = x0 + np.cumsum(dist * np.cos(heading_before))
    ys = y0 + np.cumsum(dist * np.sin(heading_before))
    # the state after each step's noise piece (the last piece of the step) is the frame's pose
    ends = np.flatnonzero(np.concatenate([all_k[order][1:] != all_k[order][:-1], [True]]))
    poses = np.column_stack([xs[ends], ys[ends], wrap_angle(heading_after[ends])])
    poses[0] = (x0, y0, float(wrap_angle(h0)))
    measured = np.column_stack([true_d * (1.0 + params.scale_error) + noise_d,
                                true_r * (1.0 + params.turn_scale_error) + noise_r])
    return WheelOdometry(timestamps=ts.copy(), poses=poses,
                         true_steps=np.column_stack([true_d, true_r]), measured_steps=measured,
                         slips=slips.astype(np.int64), params=params, seed=used_seed)


def odometry_params(value: OdometryParams | Mapping | None) -> OdometryParams:
    """An :class:`OdometryParams` from itself, a mapping (a scene file's block) or None (defaults)."""
    if value is None:
        return OdometryParams()
    if isinstance(value, OdometryParams):
        return value
    if isinstance(value, Mapping):
        return OdometryParams.from_dict(value)
    raise ValueError(f"odometry must be an OdometryParams, a mapping or None, got {value!r}")
