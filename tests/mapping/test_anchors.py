"""Segments only when honest (issue #9, part 4): anchors are verified or the segment stays on its own."""

from __future__ import annotations

import numpy as np
import pytest

from kfcore import sim
from kfcore.mapping import build_map, map_health


@pytest.fixture(scope="module")
def tiny_run():
    run = sim.simulate("tiny", run="study")
    gt = run.groundtruth[["x", "y", "heading"]].to_numpy(float)
    return run, gt


def _with_break(run, first, second, *, second_run=None):
    """Frames ``first`` of ``run``, 3 flat frames (the camera covered: a break), then frames
    ``second`` of ``second_run`` (default: ``run``), with increasing indices."""
    flat = np.full((run.camera.height, run.camera.width), 128, np.uint8)
    out, idx = [], 0
    for i in first:
        out.append((idx, run.render(i)))
        idx += 1
    for _ in range(3):
        out.append((idx, flat))
        idx += 1
    other = run if second_run is None else second_run
    for i in second:
        out.append((idx, other.render(i)))
        idx += 1
    return out


def test_a_revisit_after_a_break_is_anchored_where_it_truly_is(tiny_run):
    run, gt = tiny_run
    first, second = range(0, 60), range(20, 60)
    frames = _with_break(run, first, second)
    kmap = build_map(frames, run.camera, window=15, origin=gt[0], command="test")
    assert kmap.n_segments == 2
    health = map_health(kmap)
    assert health.one_piece and health.warning is None
    seg1 = health.segments[1]
    assert seg1["anchored"] and seg1["similarity"] >= 10
    anchors = [l for l in kmap.links if l.kind == "anchor"]
    assert len(anchors) == 1 and anchors[0].verified
    # the anchored segment's keyframes sit at their true poses
    source = [i for i in first] + [-1] * 3 + [i for i in second]
    truth = gt[[source[int(f)] for f in kmap.frame_indices]]
    in_seg1 = kmap.segments == 1
    err = np.hypot(*(kmap.poses[in_seg1, :2] - truth[in_seg1, :2]).T)
    assert err.max() < 0.1, err


def test_a_segment_of_another_building_stays_unanchored_and_the_map_says_so(tiny_run):
    run, gt = tiny_run
    other = sim.simulate("kidnap-site", run="study")
    frames = _with_break(run, range(0, 40), range(0, 40), second_run=other)
    assert other.camera == run.camera        # the same simulated camera: one video
    kmap = build_map(frames, run.camera, window=15, origin=gt[0], command="test")
    health = map_health(kmap)
    assert kmap.n_segments == 2
    assert not health.one_piece
    assert "not one verified piece" in health.warning
    assert not health.segments[1]["anchored"]
    assert all(not l.verified for l in kmap.links if l.kind == "anchor")
    assert kmap.provenance["health"]["warning"] == health.warning
