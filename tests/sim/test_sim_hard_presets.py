"""The hard buildings of issue 9: each preset parses, plans, and is hard in the way it claims.

Correlations are Pearson's of two clean (no-nuisance) 320x240 frames rendered
at given poses; the figures measured when the presets were made are in the
comments (``kfcore/sim/presets/*.yaml`` say what each building is).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from kfcore import sim

SIZE = (320, 240)


def _corr(a, b) -> float:
    return float(np.corrcoef(a.astype(float).ravel(), b.astype(float).ravel())[0, 1])


@pytest.fixture(scope="module")
def renderers():
    cache = {}

    def get(name):
        if name not in cache:
            scene = sim.load_scene(name)
            cache[name] = (scene, sim.Renderer(scene, sim.make_camera(scene, SIZE)))
        return cache[name]

    return get


def _put_downs(run):
    """(pose where it was lifted, pose where it was put down) of every kidnap of a run."""
    return [(np.array(s.start), np.array(s.end)) for s in run.trajectory.segments
            if s.kind == "carry"]


# -- repeated-lamps -----------------------------------------------------------
def test_repeated_lamps_repeat_every_three_and_a_half_metres(renderers):
    scene, r = renderers("repeated-lamps")
    corridor = scene.space("corridor")
    lamps = sorted(o.at[0] for o in corridor.ceiling_objects if o.model == "lamp_panel")
    assert np.allclose(np.diff(lamps), 3.5) and len(lamps) == 12
    assert len({o.model for o in corridor.ceiling_objects if o.model == "lamp_panel"}) == 1
    for x, y, h in [(10.0, 1.2, 0.0), (14.3, 0.9, 1.57), (20.1, 1.5, 2.5), (17.0, 1.2, 3.1)]:
        a = r.render((x, y, h))
        # one period on: the same frame (measured 0.988-0.991) ...
        assert _corr(a, r.render((x + 3.5, y, h))) > 0.9
        assert _corr(a, r.render((x - 7.0, y, h))) > 0.9
        # ... while half a period or 30 cm on is another frame (measured 0.31-0.45)
        assert _corr(a, r.render((x + 1.75, y, h))) < 0.6
        assert _corr(a, r.render((x + 0.3, y, h))) < 0.6


def test_repeated_lamps_kidnaps_are_whole_periods():
    run = sim.simulate("repeated-lamps", "localize")
    jumps = [math.hypot(*(end[:2] - start[:2])) for start, end in _put_downs(run)]
    assert jumps == pytest.approx([3.5, 7.0])
    assert all(abs(end[2] - start[2]) < 1e-9 for start, end in _put_downs(run))


# -- mirror-corridor ----------------------------------------------------------
def _turned(pose, centre=(10.0, 2.0)):
    x, y, h = pose
    return (2 * centre[0] - x, 2 * centre[1] - y, h + math.pi)


def test_mirror_corridor_is_symmetric_under_a_half_turn():
    """The oracle: every space, object, doorway, door and window has its twin at the turned place."""
    scene = sim.load_scene("mirror-corridor")

    def turn(p):
        return (round(20.0 - p[0], 6), round(4.0 - p[1], 6))

    polys = {frozenset(map(tuple, np.round(s.polygon, 6))) for s in scene.spaces}
    assert polys == {frozenset(turn(p) for p in poly) for poly in polys}
    objects = {(o.model, tuple(np.round(o.at, 6))) for s in scene.spaces for o in s.ceiling_objects}
    assert objects == {(m, turn(at)) for m, at in objects}
    features = {(f.kind, tuple(np.round(f.at, 6)), f.width, f.top) for s in scene.spaces
                for f in s.wall_features}
    assert features == {(k, turn(at), w, t) for k, at, w, t in features}
    doors = {tuple(np.round(d.at, 6)) for d in scene.doorways}
    assert doors == {turn(at) for at in doors}
    assert all(s.ceiling.anchor == "centre" for s in scene.spaces)


def test_mirror_corridor_frames_equal_their_turned_around_twins(renderers):
    scene, r = renderers("mirror-corridor")
    for pose in [(7.0, 1.6, 0.3), (9.0, 2.2, 1.0), (2.0, 1.5, 0.0), (3.5, 2.8, 2.2),
                 (5.5, 2.0, 3.0), (12.2, 1.8, -1.0)]:
        a = r.render(pose)
        # measured 0.980-0.992
        assert _corr(a, r.render(_turned(pose))) > 0.95
        # the turned place without the turn is another image (measured -0.17-0.26)
        x, y, _ = _turned(pose)
        assert _corr(a, r.render((x, y, pose[2]))) < 0.5


def test_mirror_corridor_runs_drive_the_corridor_both_ways():
    study = sim.simulate("mirror-corridor", "study").groundtruth
    corridor = study[study.region == "corridor"]
    headings = np.cos(corridor["heading"].to_numpy())
    assert (headings > 0.99).sum() > 60 and (headings < -0.99).sum() > 60


# -- twin-rooms ---------------------------------------------------------------
def test_twin_rooms_have_identical_ceilings():
    scene = sim.load_scene("twin-rooms")
    a, b = scene.space("roomA"), scene.space("roomB")
    shift = np.array([12.0, 0.0])
    assert np.allclose(b.polygon, a.polygon + shift)
    assert a.ceiling == b.ceiling and a.walls == b.walls and a.ceiling.anchor == "corner"
    assert [(o.model, o.angle_deg) for o in a.ceiling_objects] == \
        [(o.model, o.angle_deg) for o in b.ceiling_objects]
    assert np.allclose([o.at for o in b.ceiling_objects], np.add([o.at for o in a.ceiling_objects],
                                                                 shift))
    # the texture atlas itself: the two ceilings are the same pixels (12 m = whole pixels)
    r = sim.Renderer(scene, sim.make_camera(scene, SIZE))
    c0, r0 = np.round(r.atlas.ceiling_pixel((3.2, 2.2))).astype(int)
    c1, r1 = np.round(r.atlas.ceiling_pixel((8.8, 6.8))).astype(int)
    d = int(round(12.0 * r.ppm))
    pa = r.atlas.image[r0:r1, c0:c1].astype(int)
    pb = r.atlas.image[r0:r1, c0 + d:c1 + d].astype(int)
    assert pa.std() > 10 and np.abs(pa - pb).max() <= 1


def test_twin_rooms_frames_at_the_same_relative_pose_are_the_same(renderers):
    scene, r = renderers("twin-rooms")
    for x, y, h in [(6.0, 4.5, 0.3), (4.2, 3.4, 1.0), (7.6, 5.4, 0.27), (5.0, 6.3, 2.2),
                    (7.0, 3.0, -1.5)]:
        a = r.render((x, y, h))
        # measured 0.985-1.000 (0.88 in the door, where the corridor behind differs)
        assert _corr(a, r.render((x + 12.0, y, h))) > 0.95
        # the office between them is another room (measured -0.01-0.47)
        assert _corr(a, r.render((x + 6.0, y, h))) < 0.6


def test_twin_rooms_localize_visits_both_and_is_kidnapped_to_the_twin_spot():
    run = sim.simulate("twin-rooms", "localize")
    assert {"roomA", "roomB", "corridor"} <= set(run.groundtruth["region"])
    (start, end), = _put_downs(run)
    assert end[:2] - start[:2] == pytest.approx([12.0, 0.0])
    assert math.degrees(abs(math.remainder(end[2] - start[2], 2 * math.pi))) < 0.01


# -- faint-ceiling ------------------------------------------------------------
def test_faint_ceiling_texture_is_at_the_noise_level(renderers):
    scene, r = renderers("faint-ceiling")
    sigmas = {sim.Nuisances.from_dict(run.nuisances).noise_sigma for run in scene.runs.values()}
    assert sigmas == {2.0}
    ratios = {}
    # poses whose central crop (80 x 60 px, about 1.5 m x 1.1 m of ceiling) holds only texture
    for space, pose in [("west", (1.5, 1.2, 0.0)), ("west", (4.6, 3.8, 1.0)),
                        ("corridor", (10.0, 2.5, 0.0)), ("east", (17.5, 4.0, 0.5)),
                        ("east", (15.2, 1.0, 2.0))]:
        crop = r.render(pose)[90:150, 120:200].astype(float)
        ratios.setdefault(space, []).append(crop.std() / 2.0)
    # measured 1.2-1.7 x the noise
    for space, rs in ratios.items():
        assert all(1.0 <= v <= 2.0 for v in rs), (space, rs)
    assert set(ratios) == {s.name for s in scene.spaces}
    # and the noise of a run's frames is what the scene says
    run = sim.simulate(scene, "study")
    noisy = run.render(40)[60:180, 80:240].astype(float).ravel()
    clean = sim.simulate(scene, "study", nuisances=sim.Nuisances()).render(40)[60:180, 80:240]
    clean = clean.astype(float).ravel()
    gain = (noisy @ clean) / (clean @ clean)  # the exposure drift of that frame
    assert (noisy - gain * clean).std() == pytest.approx(2.0, rel=0.15)


# -- big-floor ----------------------------------------------------------------
def test_big_floor_has_eight_rooms_three_corridors_and_three_heights():
    scene = sim.load_scene("big-floor")
    rooms = [s for s in scene.spaces if s.kind == "room"]
    corridors = [s for s in scene.spaces if s.kind == "corridor"]
    assert len(rooms) == 8 and len(corridors) == 3
    assert sorted({scene.space_height(s) for s in rooms}) == [2.4, 2.8, 3.2]
    study = sim.simulate(scene, "study")
    assert 7500 <= len(study) <= 8500
    assert set(study.groundtruth["region"]) == {s.name for s in scene.spaces}
    # the camera model has the one default height (the limitation the preset is about)
    assert study.camera.ceiling_height == pytest.approx(2.8 - 0.15)
    localize = sim.simulate(scene, "localize")
    heights = {scene.space_height(scene.space(n)) for n in set(localize.groundtruth["region"])}
    assert heights == {2.4, 2.8, 3.2}


def test_big_floor_renders_each_ceiling_at_its_own_height(renderers):
    """A 0.6 m lamp's lit face (0.56 m) spans 0.56 * f / (H - camera height) pixels under a ceiling H."""
    scene, r = renderers("big-floor")
    cam = r.camera
    widths = {}
    for space in scene.spaces:
        if space.kind != "room":
            continue
        lamp = next(o for o in space.ceiling_objects if o.model == "square_lamp")
        img = r.render((lamp.at[0], lamp.at[1], 0.0))
        row = img[int(cam.cy) + 4].astype(int)  # off the louvre line through the middle
        lit = np.flatnonzero(row > 235)
        lit = lit[np.abs(lit - cam.cx) < 45]
        height = scene.space_height(space)
        widths.setdefault(height, []).append(lit.max() - lit.min() + 1)
        expected = 0.56 * cam.fx / (height - scene.camera.height)
        assert abs(widths[height][-1] - expected) <= 2.0, (space.name, widths[height][-1], expected)
    # measured 32 / 28 / 24 px under 2.4 / 2.8 / 3.2 m
    assert min(widths[2.4]) > max(widths[2.8]) > max(widths[3.2]) + 2
