"""Maps that are right, or say that they are not (issue #9): end to end on the hard presets.

Each test builds a map from the first frames of a hard preset's study run and
checks it against the simulator's ground truth: the continuity check leaves
out the fits a repeated pattern or a symmetric ceiling produces, no keyframe
is far off, the covariances cover the errors, and the health report says
what was rejected.
"""

from __future__ import annotations

import numpy as np
import pytest

from kfcore import sim
from kfcore.camera import relative, wrap_angle
from kfcore.mapping import build_map, map_health, position_sigma


def _build(preset: str, n_frames: int):
    run = sim.simulate(preset, "study")
    n = min(n_frames, len(run))
    frames = ((i, run.render(i)) for i in range(n))
    kmap = build_map(frames, run.camera, origin=run.pose(0), command="test")
    truth = np.array([run.pose(int(i)) for i in kmap.frame_indices])
    return kmap, truth


@pytest.fixture(scope="module")
def mirror_map():
    return _build("mirror-corridor", 700)


@pytest.fixture(scope="module")
def lamps_map():
    return _build("repeated-lamps", 700)


def _errors(kmap, truth):
    return np.hypot(*(kmap.poses[:, :2] - truth[:, :2]).T)


@pytest.mark.parametrize("which", ["mirror_map", "lamps_map"])
def test_every_used_link_is_the_true_motion(which, request):
    """No used link is one period or half a turn off: the continuity check left those fits out."""
    kmap, truth = request.getfixturevalue(which)
    for link in kmap.used_links:
        true_rel = relative(truth[link.src], truth[link.dst])
        d = np.hypot(*(link.relative_pose[:2] - true_rel[:2]))
        a = abs(np.degrees(wrap_angle(link.relative_pose[2] - true_rel[2])))
        assert d < 0.5 and a < 10, (link.kind, link.src, link.dst, d, a)


@pytest.mark.parametrize("which", ["mirror_map", "lamps_map"])
def test_keyframes_stay_near_the_truth_and_within_their_uncertainty(which, request):
    kmap, truth = request.getfixturevalue(which)
    err = _errors(kmap, truth)
    assert err.max() < 0.5, err.max()
    sigma = position_sigma(kmap.covariances)
    # the errors lie within 4 sigma of the stated uncertainty (plus a 5 cm floor)
    assert (err <= 4 * sigma + 0.05).all(), (err - 4 * sigma).max()


def test_the_health_report_says_what_the_check_left_out(mirror_map, lamps_map):
    for kmap, _truth in (mirror_map, lamps_map):
        health = map_health(kmap)
        assert health.max_sigma_m is not None and health.max_sigma_m > 0
        assert any(line.startswith("links:") for line in health.lines())
        assert kmap.provenance["health"]["one_piece"] == health.one_piece
        for w in kmap.windows:
            assert w.continuous is not None
            assert w.check is not None or w.reason == "end of video"
    # the repeated lamps make fits one period off: some windows must have left fits out
    left_out = sum(1 for w in lamps_map[0].windows if "left out" in (w.check or ""))
    assert left_out > 0
