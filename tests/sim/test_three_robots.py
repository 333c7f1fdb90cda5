"""The `three-robots` preset (issue #11): three robots' runs that overlap only in the corridor.

Each robot sweeps its own room and drives its own stretch of the corridor; two
robots' paths come close only in the corridor, and the localize run visits
all three rooms. (The merge of their maps: tests/mapping/test_merge.py on a
small building, bench/bench_merge.py on this one.)
"""

from __future__ import annotations

import numpy as np
import pytest

from kfcore import sim

ROOMS = {"robot1": "roomA", "robot2": "roomB", "robot3": "roomC"}


@pytest.fixture(scope="module")
def runs():
    scene = sim.load_scene("three-robots")
    return scene, {name: sim.simulate(scene, name).groundtruth for name in scene.runs}


def test_the_runs_are_three_robots_and_a_localization(runs):
    scene, tables = runs
    assert set(scene.runs) == {"robot1", "robot2", "robot3", "localize"}
    for name, table in tables.items():
        assert 300 <= len(table) <= 600, (name, len(table))
        assert np.all(np.diff(table["timestamp"]) > 0)


def test_each_robot_covers_its_own_room_and_no_other(runs):
    _scene, tables = runs
    for robot, room in ROOMS.items():
        regions = set(tables[robot]["region"])
        assert regions == {room, "corridor"}, (robot, regions)
    assert set(tables["localize"]["region"]) == {"roomA", "roomB", "roomC", "corridor"}


def test_robots_meet_only_in_the_corridor(runs):
    _scene, tables = runs

    def close(a, b):
        pa = tables[a][["x", "y"]].to_numpy()
        pb = tables[b][["x", "y"]].to_numpy()
        d = np.hypot(*(pa[:, None, :] - pb[None, :, :]).transpose(2, 0, 1))
        i, _j = np.nonzero(d < 0.5)
        return set(tables[a]["region"].to_numpy()[i])

    assert close("robot1", "robot2") == {"corridor"}
    assert close("robot2", "robot3") == {"corridor"}
    # the corridor stretches two robots share are metres long, not a doorway
    for a, b in (("robot1", "robot2"), ("robot2", "robot3")):
        xa = tables[a].query("region == 'corridor'")["x"]
        xb = tables[b].query("region == 'corridor'")["x"]
        assert min(xa.max(), xb.max()) - max(xa.min(), xb.min()) >= 4.0
