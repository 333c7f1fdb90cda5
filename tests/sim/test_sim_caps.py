"""Runs that cannot be real are refused when the scene is loaded, in one line, before any work."""

from __future__ import annotations

import dataclasses
import re
import tracemalloc

import pytest

from kfcore import sim
from kfcore.cli import main as kf_main
from kfcore.sim import MAX_FRAMES_PER_RUN, SceneError
from kfcore.sim.trajectory import sample_trajectory


def _error(data) -> str:
    tracemalloc.start()
    try:
        with pytest.raises(SceneError) as exc:
            sim.load_scene(data)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    msg = str(exc.value)
    assert "\n" not in msg
    assert peak < 50e6, f"refusing the run took {peak / 1e6:.0f} MB"  # nothing was allocated for it
    return msg


def _path(scene_data, *steps):
    scene_data["runs"]["study"]["path"] = [{"goto": [10.0, 6.0]}, *steps]
    return scene_data


@pytest.mark.bad_input
@pytest.mark.parametrize("edit,expected", [
    (lambda d: _path(d, {"pause": 1e7}), "runs.study.path[1].pause: 10000000.0 s cannot be real"),
    (lambda d: d["runs"]["study"].update(speed=1e-9), "runs.study.speed: 1e-09 m/s cannot be real"),
    (lambda d: _path(d, {"speed": 1e-9}), "runs.study.path[1].speed: 1e-09 m/s cannot be real"),
    (lambda d: _path(d, {"goto": [12.0, 6.0], "speed": 1e-9}),
     "runs.study.path[1].speed: 1e-09 m/s cannot be real"),
    (lambda d: d["runs"]["study"].update(fps=1e6),
     "runs.study.fps: 1000000.0 frames/s cannot be real: it must be between 0.01 and 120"),
    (lambda d: d["runs"]["study"].update(turn_rate_deg=1e-9), "runs.study.turn_rate_deg: 1e-09 deg/s"),
    (lambda d: _path(d, {"turn": 90, "rate": 1e9}), "runs.study.path[1].rate: 1000000000.0 deg/s"),
    (lambda d: _path(d, {"kidnap": [3.0, 3.0, 0], "carry": 1e7}), "runs.study.path[1].carry"),
    (lambda d: _path(d, {"coverage": "hall", "spacing": 1e-9}), "runs.study.path[1].spacing"),
])
def test_values_that_cannot_be_real(scene_data, edit, expected):
    edit(scene_data)
    msg = _error(scene_data)
    assert expected in msg, msg


@pytest.mark.bad_input
@pytest.mark.parametrize("steps,frames", [
    # legal numbers, too many frames in all: 10 hour-long pauses at 30 frames/s
    ([{"pause": 3600}] * 10, 1_080_000),
    # a turn of a billion degrees at the default 30 deg/s
    ([{"turn": 1e9}], None),
])
def test_a_run_may_produce_at_most_the_frame_cap(scene_data, steps, frames):
    scene_data["runs"]["study"]["fps"] = 30
    _path(scene_data, *steps)
    msg = _error(scene_data)
    assert msg.startswith("<dict>: runs.study: the run would produce ")
    assert f"at most {MAX_FRAMES_PER_RUN:,} frames" in msg
    if frames is not None:
        n = int(re.search(r"produce ([\d,]+) frames", msg).group(1).replace(",", ""))
        assert frames < n < frames + 30 * 20  # the pauses and the 4 m drive before them


@pytest.mark.bad_input
def test_the_cap_names_the_file_line_and_run(tmp_path):
    text = ("name: long\nceiling_height: 2.6\nspaces:\n"
            "  - {name: r, rect: [0, 0, 4, 4], ceiling: brick, walls: page}\n"
            "runs:\n  short:\n    start: [1, 1, 0]\n    path: [{goto: [3, 1]}]\n"
            "  forever:\n    fps: 60\n    start: [1, 1, 0]\n    path:\n" + "      - pause: 3600\n" * 2)
    (tmp_path / "s.yaml").write_text(text)
    msg = _error(tmp_path / "s.yaml")
    # (the line of the run's block)
    assert msg.startswith(f"{tmp_path / 's.yaml'}:10: runs.forever: the run would produce 432,001 frames")
    # the command line: exit 2, one line, nothing written
    assert kf_main(["simulate", str(tmp_path / "s.yaml"), "--run", "forever", "--out",
                    str(tmp_path / "out"), "--quiet"]) == 2
    assert not (tmp_path / "out").exists()


@pytest.mark.bad_input
def test_the_cap_holds_for_scenes_built_in_python(scene_data):
    """A run changed in code (not through the parser) is checked when it is planned."""
    scene = sim.load_scene(scene_data)
    spec = dataclasses.replace(scene.runs["study"], fps=1e5)
    fast = dataclasses.replace(scene, runs={"study": spec})
    with pytest.raises(SceneError, match=r"runs\.study: the run would produce [\d,]+ frames"):
        sim.simulate(fast)
    with pytest.raises(SceneError, match="at most 200,000 frames"):
        sample_trajectory(fast, spec, segments=sim.simulate(scene).trajectory.segments)


@pytest.mark.bad_input
def test_a_building_too_big_to_be_real(scene_data):
    scene_data["spaces"][1]["rect"] = [16.0, 5.0, 2000.0, 7.0]
    assert "spaces: the building spans 2000 m; a site may span at most 1000 m" in _error(scene_data)


def test_just_under_the_cap_is_fine(scene_data):
    """The bounds are not in the way of long real runs: 18 h at 3 frames/s plans in a moment."""
    scene_data["runs"]["study"]["fps"] = 3
    _path(scene_data, *([{"pause": 3600}] * 18))
    run = sim.simulate(sim.load_scene(scene_data))
    assert 194_000 < len(run) <= MAX_FRAMES_PER_RUN


def test_goto_and_coverage_take_their_own_speed(scene_data):
    """``goto: [x, y]`` with ``speed`` is that drive's speed, not a second step (it was refused)."""
    scene_data["runs"]["study"]["path"] = [{"goto": [10.0, 6.0], "speed": 0.5}]
    fast = sim.simulate(sim.load_scene(scene_data))
    scene_data["runs"]["study"]["path"] = [{"goto": [10.0, 6.0]}]
    slow = sim.simulate(sim.load_scene(scene_data))
    assert fast.trajectory.duration == pytest.approx(4.0 / 0.5)
    assert slow.trajectory.duration == pytest.approx(4.0 / 0.25)
    scene_data["runs"]["study"]["path"] = [{"coverage": "side", "margin": 0.3, "speed": 0.5}]
    assert len(sim.simulate(sim.load_scene(scene_data))) > 10
