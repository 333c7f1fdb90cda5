"""Nuisances: each parameter does what it says, seeded and frame-addressable."""

from __future__ import annotations

import numpy as np
import pytest

from kfcore import sim
from kfcore.sim.nuisances import (Nuisances, apply_photometric, exposure_gain,
                                  motion_blur_kernel, occluder_footprint)
from kfcore.sim.render import HIT_PERSON


def test_sensor_noise_has_the_asked_sigma():
    img = np.full((240, 320), 128, np.uint8)
    out = apply_photometric(img, Nuisances(noise_sigma=4.0), index=3, timestamp=1.0, seed=1)
    d = out.astype(float) - 128
    assert abs(d.mean()) < 0.1 and d.std() == pytest.approx(4.0, rel=0.03)
    again = apply_photometric(img, Nuisances(noise_sigma=4.0), index=3, timestamp=1.0, seed=1)
    other = apply_photometric(img, Nuisances(noise_sigma=4.0), index=4, timestamp=1.0, seed=1)
    assert np.array_equal(out, again) and not np.array_equal(out, other)


def test_exposure_drift_is_slow_and_bounded():
    nz = Nuisances(exposure_drift=0.1, drift_period_s=60)
    g = np.array([exposure_gain(nz, t, 0) for t in np.arange(0, 600, 1 / 3)])
    assert g.min() >= 0.9 - 1e-9 and g.max() <= 1.1 + 1e-9 and np.ptp(g) > 0.1
    assert np.max(np.abs(np.diff(g))) < 0.01  # slow: < 1 % per frame at 3 fps
    assert exposure_gain(Nuisances(), 5.0, 0) == 1.0


def test_motion_blur_kernel_is_a_normalised_line():
    k = motion_blur_kernel((6.0, 0.0))
    assert k.sum() == pytest.approx(1.0)
    rows = np.flatnonzero(k.sum(1) > 1e-6)
    assert len(rows) == 1  # a horizontal line
    cols = np.flatnonzero(k.sum(0) > 1e-6)
    assert 6 <= len(cols) <= 8
    yy, xx = np.mgrid[: k.shape[0], : k.shape[1]]
    c = (k.shape[1] - 1) / 2
    assert (k * xx).sum() == pytest.approx(c)  # centred: blur does not shift the image
    assert motion_blur_kernel((0.2, 0.1)) is None


def test_motion_blur_follows_the_speed():
    fast = sim.simulate("tiny", nuisances=Nuisances(motion_blur_s=0.3))
    clean = sim.simulate("tiny", nuisances=Nuisances())
    i = 5  # driving straight ahead at 0.3 m/s
    sharp, blurred = clean.render(i).astype(float), fast.render(i).astype(float)
    gx = lambda im: np.abs(np.diff(im, axis=1)).mean()  # noqa: E731
    gy = lambda im: np.abs(np.diff(im, axis=0)).mean()  # noqa: E731
    # forward motion = along u: the u gradients lose much more than the v gradients
    assert gx(blurred) / gx(sharp) < gy(blurred) / gy(sharp) - 0.1
    assert np.array_equal(fast.render(0), clean.render(0))  # first frame: no previous motion


def test_occluder_walks_past_and_is_ray_cast():
    nz = Nuisances(occluder=True, occluder_period_s=6.0)
    run = sim.simulate("paper-site", nuisances=nz)
    seen = [i for i in range(0, 60) if run.person_at(i) is not None]
    assert seen, "the person never shows up in the first 20 s"
    i = seen[len(seen) // 2]
    fp = run.person_at(i)
    clean = sim.simulate("paper-site", nuisances=Nuisances())
    assert not np.array_equal(run.render(i), clean.render(i))
    # the pixel above the person's centre at 1.5 m sees the person
    centre = fp.mean(0)
    pix = run.renderer.project(np.array([[centre[0], centre[1], 1.5]]), run.pose(i))
    if np.all((pix >= 0) & (pix < [320, 240])):
        res = run.renderer.cast(run.pose(i), pix, person=fp)
        assert res.kind[0] == HIT_PERSON
    # the footprint is seeded and timed
    a = occluder_footprint(nz, 1.0, (0, 0, 0), 1)
    assert np.allclose(a, occluder_footprint(nz, 1.0, (0, 0, 0), 1))
    assert occluder_footprint(nz, 4.0, (0, 0, 0), 1) is None  # second half of the period


def test_bad_nuisances_are_named():
    with pytest.raises(ValueError, match="noise_sigma"):
        Nuisances(noise_sigma=-1)
    with pytest.raises(ValueError, match="occluder"):
        Nuisances(occluder=3)
    with pytest.raises(ValueError, match="unknown nuisance 'fog'"):
        Nuisances.from_dict({"fog": 1})
