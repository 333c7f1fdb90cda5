"""Presets render, runs are deterministic, the Python API keeps its promises."""

from __future__ import annotations

import gc
import math
import tracemalloc
import weakref

import numpy as np
import pytest

from kfcore import sim
from kfcore.camera import Camera

EXPECTED = {
    "tiny": {"study": (50, 100), "localize": (30, 100)},
    "paper-site": {"study": (1650, 1770), "localize": (300, 900)},
    "kidnap-site": {"study": (500, 1500), "localize": (100, 600)},
    # the hard buildings of issue 9 (their hardness: tests/sim/test_sim_hard_presets.py;
    # big-floor, 8,000 frames, is checked there without rendering a frame per run here)
    "repeated-lamps": {"study": (950, 1050), "localize": (300, 400)},
    "mirror-corridor": {"study": (1300, 1500), "localize": (200, 300)},
    "twin-rooms": {"study": (2600, 2900), "localize": (330, 420)},
    "faint-ceiling": {"study": (1700, 1900), "localize": (200, 280)},
    # the dark and low-contrast cameras of issue 10 (tests/matching/test_contrast.py)
    "dim-corridor": {"study": (50, 100), "localize": (30, 100)},
    "low-contrast": {"study": (50, 100), "localize": (30, 100)},
}


def test_list_presets():
    assert sim.list_presets() == ["big-floor", "dim-corridor", "faint-ceiling", "kidnap-site",
                                  "low-contrast", "mirror-corridor", "paper-site", "paper-site-tilted", "repeated-lamps", "three-robots", "tiny", "twin-rooms"]
    for name in sim.list_presets():  # `kf simulate --list` shows one line about each
        assert sim.load_scene(name).description


@pytest.mark.parametrize("name", ["tiny", "paper-site", "kidnap-site", "repeated-lamps",
                                  "mirror-corridor", "twin-rooms", "faint-ceiling",
                                  "dim-corridor", "low-contrast"])
def test_every_preset_renders(name):
    """Every run of every preset: ground truth sane, a handful of frames render."""
    scene = sim.load_scene(name)
    assert set(scene.runs) == {"study", "localize"}
    regions = set()
    for run_name, (lo, hi) in EXPECTED[name].items():
        run = sim.simulate(scene, run_name)
        g = run.groundtruth
        assert list(g.columns) == ["index", "timestamp", "x", "y", "heading", "region", "kidnapped"]
        assert lo <= len(run) <= hi
        assert np.array_equal(g["index"], np.arange(len(run)))
        assert np.all(np.diff(g["timestamp"]) > 0)
        assert set(g["region"]) <= {s.name for s in scene.spaces}
        regions |= set(g["region"])
        assert isinstance(run.camera, Camera)
        assert run.camera.ceiling_height == pytest.approx(scene.ceiling_height - scene.camera.height)
        # robot speed: consecutive normal frames are at most ~0.1 m and 10 deg apart
        normal = g["kidnapped"].to_numpy()[1:] == 0
        step = np.hypot(np.diff(g["x"]), np.diff(g["y"]))[normal]
        turn = np.abs(np.angle(np.exp(1j * np.diff(g["heading"]))))[normal]
        assert step.max() <= 0.11 and math.degrees(turn.max()) <= 10.5
        for i in np.linspace(0, len(run) - 1, 4).astype(int):
            img = run.render(int(i))
            assert img.shape == (240, 320) and img.dtype == np.uint8
            # textured, not blank (the dim cameras of issue 10: a tenth of the contrast)
            assert img.std() > (2 if name in ("dim-corridor", "low-contrast") else 10)
    assert regions == {s.name for s in scene.spaces}  # the runs visit every space


def test_paper_site_matches_the_paper():
    scene = sim.load_scene("paper-site")
    rooms = [s for s in scene.spaces if s.kind == "room"]
    corridors = [s for s in scene.spaces if s.kind == "corridor"]
    assert len(rooms) == 2 and len(corridors) == 2
    assert all(19 <= r.area <= 21 for r in rooms)
    lengths = [max(np.ptp(c.polygon[:, 0]), np.ptp(c.polygon[:, 1])) for c in corridors]
    assert lengths == [pytest.approx(11.0)] * 2
    # the same ceiling object models, in the same numbers, in both rooms
    models = [sorted(o.model for o in r.ceiling_objects) for r in rooms]
    assert models[0] == models[1] and "square_lamp" in models[0] and "ac_outlet" in models[0]
    # ...but different walls and furniture
    assert rooms[0].walls.texture != rooms[1].walls.texture
    assert {f.surface.texture for f in rooms[0].furniture}.isdisjoint(
        {f.surface.texture for f in rooms[1].furniture})
    run = sim.simulate(scene, "study")
    assert abs(len(run) - 1710) <= 30 and run.fps == 3
    assert (run.groundtruth["kidnapped"] == 0).all()
    assert (sim.simulate(scene, "localize").groundtruth["kidnapped"] == 0).all()
    c0 = rooms[0].polygon.mean(0)
    c1 = rooms[1].polygon.mean(0)
    gap = rooms[1].polygon[:, 0].min() - rooms[0].polygon[:, 0].max()
    assert 11.5 <= gap <= 13.5 and np.hypot(*(c1 - c0)) > 12


def test_kidnap_site_has_eight_kidnaps_of_two_to_three_metres():
    scene = sim.load_scene("kidnap-site")
    areas = sorted(round(s.area) for s in scene.spaces if s.kind == "room")
    assert areas == [10, 20]
    run = sim.simulate(scene, "localize")
    g = run.groundtruth
    put_down = np.flatnonzero(g["kidnapped"].to_numpy() == 1)
    assert len(put_down) == 8 and (g["kidnapped"] != 2).all()  # carried frames skipped
    jumps = []
    for i in put_down:
        before, after = g.iloc[i - 1], g.iloc[i]
        jumps.append(math.hypot(after.x - before.x, after.y - before.y))
        assert after.timestamp - before.timestamp > 1.0  # time passes while carried
    assert all(2.0 <= j <= 3.1 for j in jumps), jumps
    kinds = {scene.space(r).kind for r in g["region"].iloc[put_down]}
    crossings = sum(g.iloc[i - 1].region != g.iloc[i].region for i in put_down)
    assert kinds == {"room", "corridor"} and crossings >= 3
    # keeping the carried frames flags them 2
    spec = scene.runs["localize"]
    import dataclasses

    kept = dataclasses.replace(spec, keep_carried=True)
    scene2 = dataclasses.replace(scene, runs={**scene.runs, "localize": kept})
    run2 = sim.simulate(scene2, "localize")
    g2 = run2.groundtruth
    assert (g2["kidnapped"] == 2).sum() >= 8 * 8 and (g2["kidnapped"] == 1).sum() == 8
    carried = np.flatnonzero(g2["kidnapped"].to_numpy() == 2)
    outside = [i for i in carried if g2["region"].iloc[i] == "outside"]
    for i in [carried[0]] + outside[:1]:
        img = run2.render(int(i))  # blurred view, even above a wall
        assert img.shape == (240, 320)


def test_frames_are_byte_identical_for_the_same_seed():
    nz = sim.Nuisances(noise_sigma=3.0, exposure_drift=0.1, motion_blur_s=0.05, occluder=True,
                       occluder_period_s=6.0)
    a = sim.simulate("tiny", seed=5, nuisances=nz)
    b = sim.simulate("tiny", seed=5, nuisances=nz)
    c = sim.simulate("tiny", seed=6, nuisances=nz)
    for i in (0, 7, 30, 61):
        assert a.render(i).tobytes() == b.render(i).tobytes()
        assert a.render(i).tobytes() == a.render(i).tobytes()  # random access, same bytes
    assert any(a.render(i).tobytes() != c.render(i).tobytes() for i in (0, 7, 30))
    # iterating gives the same frames as random access
    for f in a.frames(0, 12, 4):
        assert f.image.tobytes() == b.render(f.index).tobytes()


def test_frame_fields_and_color_and_sizes():
    run = sim.simulate("tiny", size="640x480", color=True)
    f = next(run.frames(3))
    assert f.index == 3 and f.image.shape == (480, 640, 3) and f.image.dtype == np.uint8
    assert f.region in {"room", "corridor"} and f.kidnapped == 0
    assert np.allclose(f.pose, run.groundtruth.loc[3, ["x", "y", "heading"]].to_numpy(float))
    assert f.timestamp == pytest.approx(1.0)
    gray = sim.simulate("tiny", size=(640, 480)).render(3)
    assert gray.shape == (480, 640)
    # colour really is colour, and its luminance is close to the gray render
    lum = f.image.astype(float) @ [0.299, 0.587, 0.114]
    assert np.mean(np.abs(f.image[..., 0].astype(float) - f.image[..., 2])) > 3
    assert np.mean(np.abs(lum - gray)) < 12
    assert run.camera.width == 640 and run.camera.fx == pytest.approx(2 * sim.simulate("tiny").camera.fx)


def _peak_bytes(fn):
    gc.collect()
    tracemalloc.start()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak


def test_frames_iterator_does_not_hold_the_video():
    """Each frame is freed once the caller drops it, and memory does not grow with the run."""
    run = sim.simulate("tiny", nuisances=sim.Nuisances())
    run.render(0)  # build the atlas first
    refs = []
    for frame in run.frames(0, 60, 6):
        refs.append(weakref.ref(frame.image))
        del frame
        assert refs[-1]() is None  # nothing inside the run or the iterator keeps the image
    assert len(refs) == 10

    frame_bytes = 320 * 240

    def iterate():
        for frame in run.frames(0, 40):
            assert frame.image.shape == (240, 320)

    p_iter = _peak_bytes(iterate)
    held = []
    p_held = _peak_bytes(lambda: held.extend(f.image for f in run.frames(0, 40)))
    # the control: holding the 40 frames does show in the measurement, iterating does not
    assert p_held > p_iter + 25 * frame_bytes, (p_iter, p_held)


def test_bad_api_input_is_named():
    with pytest.raises(ValueError, match="no run 'fly'"):
        sim.simulate("tiny", run="fly")
    with pytest.raises(ValueError, match="size must look like"):
        sim.simulate("tiny", size="big")
    with pytest.raises(ValueError, match="between 16 and 4096"):
        sim.simulate("tiny", size=(8, 8))
    with pytest.raises(ValueError, match="seed"):
        sim.simulate("tiny", seed=-1)
    with pytest.raises(ValueError, match="unknown nuisance 'rain'"):
        sim.simulate("tiny", nuisances={"rain": 1})
    with pytest.raises(ValueError, match="out of range"):
        sim.simulate("tiny").render(10_000)
    with pytest.raises(ValueError, match="unknown preset 'castle'"):
        sim.load_scene("castle")
    with pytest.raises(FileNotFoundError):
        sim.load_scene("/nonexistent/scene.yaml")
