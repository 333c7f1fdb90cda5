"""Wheel odometry: exact without errors, drift as the model says, kidnaps not in it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kfcore import sim
from kfcore.camera import relative, wrap_angle
from kfcore.sim import OdometryParams, SceneError, simulate_odometry

ZERO = OdometryParams.exact()


def _straight(length=44.0, fps=3.0, speed=0.25):
    """A corridor and a run driving straight along it (x from 1 to 1 + length)."""
    data = {"name": "line", "ceiling_height": 2.6,
            "spaces": [{"name": "c", "kind": "corridor", "rect": [0, 0, length + 2, 2],
                        "ceiling": "gravel", "walls": "page"}],
            "runs": {"study": {"fps": fps, "speed": speed, "start": [1, 1, 0],
                               "path": [{"goto": [1 + length, 1]}]}}}
    return sim.simulate(sim.load_scene(data))


def _heading_error(a, b):
    return np.abs(np.asarray(wrap_angle(np.asarray(a) - np.asarray(b))))


@pytest.mark.parametrize("preset,run", [("tiny", "study"), ("paper-site", "localize"),
                                        ("paper-site", "study"), ("twin-rooms", "study")])
def test_without_errors_the_odometry_is_the_ground_truth(preset, run):
    r = sim.simulate(preset, run, odometry=ZERO)
    g = r.groundtruth
    odo = r.odometry
    assert np.array_equal(odo.timestamps, g["timestamp"].to_numpy())
    assert np.abs(odo.poses[:, :2] - g[["x", "y"]].to_numpy()).max() < 1e-9
    assert _heading_error(odo.poses[:, 2], g["heading"]).max() < 1e-9
    assert np.array_equal(odo.measured_steps, odo.true_steps) and odo.slips.sum() == 0
    # the steps are what the robot did: the distances add up to the path length
    drives = [s for s in r.trajectory.segments if s.kind == "drive"]
    length = sum(math.hypot(s.end[0] - s.start[0], s.end[1] - s.start[1]) for s in drives)
    # (the last frame may come up to one frame period before the end of the path)
    assert odo.true_steps[:, 0].sum() == pytest.approx(length, abs=3.0 / r.fps)


def test_kidnaps_are_not_in_the_odometry():
    """The wheels do not turn while the robot is carried: the odometry stays where it was lifted."""
    r = sim.simulate("kidnap-site", "localize", odometry=ZERO)
    g = r.groundtruth
    truth = g[["x", "y", "heading"]].to_numpy()
    odo = r.odometry.poses
    put_down = np.flatnonzero(g["kidnapped"].to_numpy() == 1)
    carries = [s for s in r.trajectory.segments if s.kind == "carry"]
    assert len(put_down) == len(carries) == 8
    # exact up to the first kidnap
    assert np.abs(odo[:put_down[0]] - truth[:put_down[0]]).max() < 1e-9
    # put down: the odometry goes on from where the robot was lifted, the truth from where it
    # was put down, with the same wheel motion since
    first = carries[0]
    assert relative(first.start, odo[put_down[0]]) == pytest.approx(
        relative(first.end, truth[put_down[0]]), abs=1e-9)
    legs = list(put_down) + [len(g)]
    for k, (i, carry) in enumerate(zip(put_down, carries)):
        # the wheels did not see the 2-3 m of the carry
        assert relative(odo[i - 1], odo[i])[:2] == pytest.approx([0, 0], abs=3.0 * 0.25 / r.fps)
        assert 2.0 <= math.hypot(*(np.asarray(carry.end[:2]) - carry.start[:2])) <= 3.1
        # ... and from there on it follows the wheels: same relative motion as the truth
        for j in range(i + 1, legs[k + 1], 7):
            assert relative(odo[i], odo[j]) == pytest.approx(relative(truth[i], truth[j]), abs=1e-9)
    # so it disagrees with the ground truth by metres, as a real robot's would
    assert np.hypot(*(odo[-1, :2] - truth[-1, :2])) > 2.0


def test_carried_frames_stand_still_in_the_odometry():
    scene = sim.load_scene("kidnap-site")
    spec = dataclasses.replace(scene.runs["localize"], keep_carried=True)
    scene = dataclasses.replace(scene, runs={**scene.runs, "localize": spec})
    r = sim.simulate(scene, "localize")  # default, noisy odometry
    flags = r.groundtruth["kidnapped"].to_numpy()
    carried = np.flatnonzero(flags == 2)
    carried = carried[flags[carried - 1] == 2]  # steps entirely within a carry
    assert len(carried) > 50
    steps = r.odometry.measured_steps
    assert np.all(steps[carried] == 0) and np.all(r.odometry.true_steps[carried] == 0)
    assert np.array_equal(r.odometry.poses[carried], r.odometry.poses[carried - 1])


def test_standing_still_measures_nothing():
    r = sim.simulate("paper-site", "localize")  # default, noisy odometry; ends with a pause
    pauses = [s for s in r.trajectory.segments if s.kind == "pause"]
    t = r.groundtruth["timestamp"].to_numpy()
    inside = np.flatnonzero((t - 1.0 / r.fps >= pauses[-1].t0 - 1e-9) & (t <= pauses[-1].t1 + 1e-9))
    assert len(inside) >= 5
    assert np.all(r.odometry.measured_steps[inside] == 0)
    assert np.all(r.odometry.poses[inside] == r.odometry.poses[inside[0] - 1])


def test_scale_errors_are_exact_known_answers():
    r = _straight(40.0)
    t, start = r.groundtruth["timestamp"].to_numpy(), r.pose(0)
    odo = simulate_odometry(r.trajectory.segments, t, start, ZERO.replace(scale_error=0.02))
    # every metre driven measures 1.02 m, the heading stays exact
    assert odo.poses[-1, 0] - 1.0 == pytest.approx(40.0 * 1.02, abs=1e-9)
    assert np.allclose(odo.poses[:, 1], 1.0, atol=1e-12) and np.abs(odo.poses[:, 2]).max() < 1e-12
    travelled = r.groundtruth["x"].to_numpy() - 1.0
    assert np.allclose(odo.poses[:, 0] - 1.0, 1.02 * travelled, atol=1e-9)
    # a turn in place of 180 deg measures 180 * (1 + turn_scale_error)
    data = {"name": "spin", "ceiling_height": 2.6,
            "spaces": [{"name": "r", "rect": [0, 0, 4, 4], "ceiling": "brick", "walls": "page"}],
            "runs": {"s": {"start": [2, 2, 0], "path": [{"turn": 180}]}}}
    spin = sim.simulate(sim.load_scene(data), "s")
    odo = simulate_odometry(spin.trajectory.segments, spin.groundtruth["timestamp"], spin.pose(0),
                            ZERO.replace(turn_scale_error=-0.05))
    assert math.degrees(odo.measured_steps[:, 1].sum()) == pytest.approx(171.0)
    assert odo.poses[-1, :2] == pytest.approx([2, 2], abs=1e-12)


def _final_errors(run, params, seeds, at):
    """Along-track, cross-track and heading errors at frame indices ``at`` for many seeds."""
    t, start = run.groundtruth["timestamp"].to_numpy(), run.pose(0)
    truth = run.groundtruth[["x", "y", "heading"]].to_numpy()[at]
    out = []
    for seed in seeds:
        p = simulate_odometry(run.trajectory.segments, t, start, params, seed=seed).poses[at]
        out.append(np.column_stack([p[:, 0] - truth[:, 0], p[:, 1] - truth[:, 1],
                                    wrap_angle(p[:, 2] - truth[:, 2])]))
    return np.array(out)  # (seeds, len(at), 3)


def test_distance_noise_is_a_random_walk_in_the_distance():
    """The along-track error's std grows as noise_m * sqrt(distance) (fixed seeds)."""
    r = _straight(40.0)
    x = r.groundtruth["x"].to_numpy() - 1.0
    at = np.array([np.argmin(np.abs(x - d)) for d in (10.0, 20.0, 40.0)])
    noise = 0.01
    err = _final_errors(r, ZERO.replace(noise_m=noise), range(400), at)
    std = err[:, :, 0].std(axis=0)
    expected = noise * np.sqrt(x[at])
    assert std == pytest.approx(expected, rel=0.12)
    assert std[2] / std[0] == pytest.approx(2.0, rel=0.15)  # 4 x the distance, 2 x the error
    assert np.abs(err[:, :, 0].mean(axis=0)).max() < 3 * expected.max() / np.sqrt(400)  # unbiased
    assert np.abs(err[:, :, 1:]).max() < 1e-9  # no heading error from distance noise
    # per metre, not per frame: twice the frame rate (twice the steps) gives the same drift
    fast = _straight(40.0, fps=6.0)
    xf = fast.groundtruth["x"].to_numpy() - 1.0
    end = np.array([np.argmin(np.abs(xf - 40.0))])
    std6 = _final_errors(fast, ZERO.replace(noise_m=noise), range(400, 800), end)[:, 0, 0].std()
    assert std6 == pytest.approx(noise * math.sqrt(40.0), rel=0.12)


def test_heading_noise_drifts_sideways_as_the_model_says():
    """Heading error std noise_deg * sqrt(D); the cross-track error std sigma * D^1.5 / sqrt(3)."""
    r = _straight(40.0)
    x = r.groundtruth["x"].to_numpy() - 1.0
    at = np.array([np.argmin(np.abs(x - d)) for d in (10.0, 40.0)])
    sigma = math.radians(0.5)
    err = _final_errors(r, ZERO.replace(noise_deg=0.5), range(400), at)
    d = x[at]
    assert err[:, :, 2].std(axis=0) == pytest.approx(sigma * np.sqrt(d), rel=0.12)
    assert err[:, :, 1].std(axis=0) == pytest.approx(sigma * d ** 1.5 / math.sqrt(3), rel=0.15)


def test_default_odometry_drifts_more_the_further_it_drives():
    r = _straight(40.0)
    x = r.groundtruth["x"].to_numpy() - 1.0
    at = np.array([np.argmin(np.abs(x - d)) for d in (5.0, 20.0, 40.0)])
    err = _final_errors(r, OdometryParams(), range(100), at)
    rms = np.sqrt((err[:, :, :2] ** 2).sum(axis=2).mean(axis=0))
    assert rms[0] < rms[1] < rms[2]
    # the systematic 1 % of the default scale error is there on average
    assert err[:, 2, 0].mean() == pytest.approx(0.01 * 40.0, rel=0.2)


def test_slips_happen_at_their_rate_and_add_error():
    r = _straight(40.0)
    t, start = r.groundtruth["timestamp"].to_numpy(), r.pose(0)
    params = ZERO.replace(slip_rate=2.0, slip_m=0.05, slip_deg=2.0)
    counts = [simulate_odometry(r.trajectory.segments, t, start, params, seed=s).slips.sum()
              for s in range(30)]
    assert np.mean(counts) == pytest.approx(2.0 * 40.0, rel=0.08)  # Poisson, 30 x 80 events
    odo = simulate_odometry(r.trajectory.segments, t, start, params, seed=1)
    err = np.abs(odo.measured_steps[:, 0] - odo.true_steps[:, 0])
    assert np.all(err[odo.slips == 0] < 1e-12) and err[odo.slips > 0].mean() > 0.02
    assert simulate_odometry(r.trajectory.segments, t, start, ZERO, seed=1).slips.sum() == 0


def test_seeds():
    a = sim.simulate("tiny", seed=3).odometry
    b = sim.simulate("tiny", seed=3).odometry
    c = sim.simulate("tiny", seed=4).odometry
    assert np.array_equal(a.poses, b.poses) and not np.array_equal(a.poses, c.poses)
    fixed = {"seed": 11}
    d = sim.simulate("tiny", seed=3, odometry=fixed).odometry
    e = sim.simulate("tiny", seed=4, odometry=fixed).odometry
    assert np.array_equal(d.poses, e.poses) and d.seed == 11 and a.seed == 3


def test_the_scene_file_sets_the_odometry(scene_data):
    scene_data["runs"]["study"]["odometry"] = {"scale_error": 0.0, "turn_scale_error": 0.0,
                                               "noise_m": 0, "noise_deg": 0, "slip_rate": 0}
    r = sim.simulate(sim.load_scene(scene_data))
    assert r.odometry_params == ZERO
    assert np.abs(r.odometry.poses[:, :2] - r.groundtruth[["x", "y"]].to_numpy()).max() < 1e-9
    assert sim.load_scene(scene_data).to_dict()["runs"]["study"]["odometry"]["noise_m"] == 0


@pytest.mark.bad_input
@pytest.mark.parametrize("block,expected", [
    ({"noise": 0.1}, "runs.study.odometry.noise: unknown key 'noise'"),
    ({"noise_m": -0.1}, "runs.study.odometry.noise_m: noise_m must be >= 0.0"),
    ({"scale_error": 2}, "runs.study.odometry.scale_error: scale_error must be <= 0.5"),
    ({"seed": -1}, "runs.study.odometry.seed: seed must be >= 0"),
    ({"seed": 1.5}, "runs.study.odometry.seed: seed must be an integer"),
    ({"slip_rate": "often"}, "runs.study.odometry.slip_rate: slip_rate must be a number"),
    ("noisy", "runs.study.odometry: expected a mapping"),
])
def test_bad_odometry_blocks_are_one_line(scene_data, block, expected):
    scene_data["runs"]["study"]["odometry"] = block
    with pytest.raises(SceneError) as exc:
        sim.load_scene(scene_data)
    msg = str(exc.value)
    assert expected in msg and "\n" not in msg, msg


@pytest.mark.bad_input
def test_bad_odometry_argument_is_named():
    with pytest.raises(ValueError, match="odometry must be an OdometryParams"):
        sim.simulate("tiny", odometry=0.01)
    with pytest.raises(ValueError, match="unknown OdometryParams field"):
        sim.simulate("tiny", odometry={"drift": 1})
