"""Trajectories, coverage sweeps, kidnap flags and the plane-geometry kernels."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kfcore import sim
from kfcore.sim.geometry import clip_convex, is_convex, make_ccw, points_in_convex, polygon_area
from kfcore.sim.trajectory import coverage_waypoints, plan_run


def _brute_inside(poly, p):
    """Even-odd ray crossing test (the textbook reference)."""
    inside = False
    n = len(poly)
    for i in range(n):
        (x1, y1), (x2, y2) = poly[i], poly[(i + 1) % n]
        if (y1 > p[1]) != (y2 > p[1]):
            x = x1 + (p[1] - y1) * (x2 - x1) / (y2 - y1)
            if x > p[0]:
                inside = not inside
    return inside


def _regular(n, r, cx, cy, rot):
    a = rot + 2 * np.pi * np.arange(n) / n
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


convex = st.builds(_regular, st.integers(3, 9), st.floats(0.5, 5), st.floats(-5, 5),
                   st.floats(-5, 5), st.floats(0, 6.3))


@settings(max_examples=60, deadline=None)
@given(poly=convex, pts=st.lists(st.tuples(st.floats(-11, 11), st.floats(-11, 11)), min_size=1,
                                 max_size=30))
def test_points_in_convex_matches_brute_force(poly, pts):
    pts = np.array(pts)
    got = points_in_convex(poly, pts)
    # skip points within 1e-7 of an edge (both answers are right there)
    from kfcore.sim.geometry import segment_point_distance

    for p, g in zip(pts, got):
        d = min(segment_point_distance(a, b, p) for a, b in zip(poly, np.roll(poly, -1, 0)))
        if d > 1e-7:
            assert g == _brute_inside(poly, p)


@settings(max_examples=60, deadline=None)
@given(a=convex, b=convex)
def test_clip_convex_area_matches_monte_carlo(a, b):
    inter = clip_convex(a, b)
    area = abs(polygon_area(inter)) if len(inter) >= 3 else 0.0
    rng = np.random.default_rng(0)
    lo = np.minimum(a.min(0), b.min(0))
    hi = np.maximum(a.max(0), b.max(0))
    pts = rng.uniform(lo, hi, (20000, 2))
    frac = np.mean(points_in_convex(a, pts) & points_in_convex(b, pts))
    mc = frac * np.prod(hi - lo)
    assert abs(area - mc) < 0.05 * np.prod(hi - lo) + 1e-9


def test_convexity_and_orientation():
    sq = np.array([[0, 0], [0, 1], [1, 1], [1, 0]], float)  # clockwise
    assert polygon_area(sq) < 0 and polygon_area(make_ccw(sq)) == pytest.approx(1.0)
    assert is_convex(make_ccw(sq))
    dart = make_ccw(np.array([[0, 0], [2, 1], [0, 2], [0.5, 1]], float))
    assert not is_convex(dart)


def test_coverage_sweeps_the_room_away_from_walls_and_furniture():
    scene = sim.load_scene("paper-site")
    room = scene.space("room1")
    wps = np.array(coverage_waypoints(room, spacing=0.5, margin=0.5, start=(-0.6, 1.0)))
    assert np.all(room.contains(wps))
    x0, y0 = room.polygon.min(0)
    x1, y1 = room.polygon.max(0)
    assert wps[:, 0].min() >= x0 + 0.5 - 1e-9 and wps[:, 0].max() <= x1 - 0.5 + 1e-9
    lanes = np.unique(np.round(wps[:, 1], 6))
    assert np.allclose(np.diff(lanes), 0.5) and lanes.min() >= y0 + 0.5 - 1e-9
    # lanes alternate direction (boustrophedon), start at the corner nearest the start
    ends = [(x0 + 0.5, lanes[0]), (x1 - 0.5, lanes[0]), (x0 + 0.5, lanes[-1]), (x1 - 0.5, lanes[-1])]
    nearest = min(math.hypot(e[0] + 0.6, e[1] - 1.0) for e in ends)
    assert math.hypot(wps[0][0] + 0.6, wps[0][1] - 1.0) == pytest.approx(nearest)
    dirs = np.sign(wps[1::2, 0] - wps[0::2, 0])
    assert np.all(dirs[1:] == -dirs[:-1])
    for f in room.furniture:
        fp = f.footprint()
        seg = np.linspace(0, 1, 50)[:, None]
        for p, q in zip(wps[0::2], wps[1::2]):
            line = p + seg * (q - p)
            assert not np.any(points_in_convex(fp, line, tol=0.49))


def test_segments_turn_in_place_then_drive_at_the_run_speed():
    scene = sim.load_scene("tiny")
    spec = scene.runs["study"]
    segs = plan_run(scene, spec)
    kinds = [s.kind for s in segs]
    assert set(kinds) <= {"turn", "drive", "pause"}
    for s in segs:
        if s.kind == "drive":
            d = math.hypot(s.end[0] - s.start[0], s.end[1] - s.start[1])
            assert d / (s.t1 - s.t0) == pytest.approx(spec.speed)
            assert s.start[2] == s.end[2]
            course = math.atan2(s.end[1] - s.start[1], s.end[0] - s.start[0])
            assert abs(math.remainder(course - s.start[2], 2 * math.pi)) < 1e-9  # drives forward
        if s.kind == "turn":
            assert s.start[:2] == s.end[:2]
            assert abs(s.end[2] - s.start[2]) / (s.t1 - s.t0) == pytest.approx(math.radians(30))
    assert all(abs(a.t1 - b.t0) < 1e-12 for a, b in zip(segs, segs[1:]))


def test_regions_follow_the_floor_plan():
    run = sim.simulate("tiny")
    g = run.groundtruth
    inside = g["x"] > 4.0
    assert set(g.loc[inside, "region"]) == {"corridor"} and set(g.loc[~inside, "region"]) == {"room"}


def test_sudden_turns_and_pauses(scene_data):
    scene_data["runs"]["study"]["path"] = [
        {"goto": [8.0, 6.0]}, {"turn": 90, "rate": 180}, {"pause": 2}, {"speed": 0.5},
        {"goto": [8.0, 8.0]}]
    run = sim.simulate(scene_data)
    g = run.groundtruth
    h = np.unwrap(g["heading"].to_numpy())
    assert h[-1] == pytest.approx(math.pi / 2)
    assert np.max(np.abs(np.diff(h))) == pytest.approx(math.radians(60), abs=1e-6)  # 180 deg/s at 3 fps
    steps = np.hypot(np.diff(g["x"]), np.diff(g["y"]))
    assert (steps < 1e-12).sum() >= 5  # the pause (and the turn) stand still
    assert steps.max() == pytest.approx(0.5 / 3, rel=1e-6)


def test_kidnap_flags_and_carried_frames_over_a_wall(scene_data):
    run_spec = {"fps": 3, "start": [15.0, 1.0, 0], "keep_carried": True,
                "path": [{"goto": [15.5, 1.0]}, {"kidnap": [18.0, 6.0, 90], "carry": 3},
                         {"goto": [18.0, 6.5]}]}
    scene_data["runs"] = {"k": run_spec}
    run = sim.simulate(scene_data, "k")
    g = run.groundtruth
    flags = g["kidnapped"].to_numpy()
    carried = np.flatnonzero(flags == 2)
    assert len(carried) == 9  # 3 s at 3 fps
    assert np.array_equal(np.flatnonzero(flags == 1), [carried[-1] + 1])
    assert g["region"].iloc[carried[-1] + 1] == "side"
    assert "outside" in set(g["region"].iloc[carried])
    for i in carried[[0, 4, -1]]:
        assert run.render(int(i)).std() > 1  # rendered from the nearest floor, blurred
    scene_data["runs"]["k"]["keep_carried"] = False
    g2 = sim.simulate(scene_data, "k").groundtruth
    assert len(g2) == len(g) - 9 and (g2["kidnapped"] == 1).sum() == 1
    put = int(np.flatnonzero(g2["kidnapped"].to_numpy() == 1)[0])
    assert g2["timestamp"].iloc[put] - g2["timestamp"].iloc[put - 1] == pytest.approx(10 / 3)
