"""MapState: open, save as, build (thread, progress, cancel); the open map is never lost."""

from __future__ import annotations

import numpy as np
import pytest
import zarr

from workbench.state import MapState


@pytest.fixture
def maps(session):
    m = MapState(session)
    assert m.kmap is not None and m.ok
    return m


def test_opens_the_sessions_map(maps, demo, demo_map):
    assert maps.path == str(demo.map_path)
    np.testing.assert_array_equal(maps.kmap.frame_indices, demo_map.frame_indices)
    mo = maps.mosaic()
    assert mo is maps.mosaic()                 # computed once per map
    assert mo.image.ndim == 2 and mo.coverage.any()


@pytest.mark.parametrize("bad", ["/nonexistent/map.zarr", "", "   "])
def test_bad_path_keeps_the_open_map(maps, bad):
    before, version = maps.kmap, maps.version
    assert not maps.open(bad)
    assert not maps.ok and maps.message
    assert maps.kmap is before and maps.version == version


def test_foreign_store_is_a_clear_message(maps, tmp_path):
    foreign = tmp_path / "other.zarr"
    g = zarr.open_group(str(foreign), mode="w")
    g.create_array("data", shape=(3,), dtype="f8")
    before = maps.kmap
    assert not maps.open(foreign)
    assert str(foreign) in maps.message
    assert "Traceback" not in maps.message and "\n" not in maps.message
    assert maps.kmap is before


def test_save_as_then_reopen(maps, tmp_path):
    out = tmp_path / "copy.zarr"
    assert maps.save_as(out), maps.message
    assert maps.path == str(out) and maps.session.map_path == str(out)
    other = MapState()
    assert other.open(out)
    np.testing.assert_array_equal(other.kmap.poses, maps.kmap.poses)
    assert not maps.save_as(out)               # exists, not overwritten silently
    assert maps.path == str(out)


def test_build_in_the_background(maps, demo, demo_map, tmp_path):
    out = tmp_path / "built.zarr"
    seen = []
    maps.param.watch(lambda e: seen.append(e.new), "progress")
    assert maps.build(demo.study, out, wait=True)
    assert maps.ok, maps.message
    assert not maps.building and maps.progress == 1.0
    assert seen and all(0 <= p <= 1 for p in seen)
    assert maps.path == str(out)
    np.testing.assert_array_equal(maps.kmap.frame_indices, demo_map.frame_indices)
    # first keyframe at the true start pose (ground truth beside the frames)
    np.testing.assert_allclose(maps.kmap.poses[0], demo_map.poses[0])


def test_build_cancelled_keeps_the_open_map(maps, demo, tmp_path):
    out = tmp_path / "cancelled.zarr"
    before = maps.kmap
    maps._cancel.set()                         # as if cancel was pressed at once
    orig = maps._cancel.clear
    maps._cancel.clear = lambda: None          # keep it set through build()
    try:
        assert maps.build(demo.study, out, wait=True)
    finally:
        maps._cancel.clear = orig
    assert not maps.ok and "cancelled" in maps.message
    assert maps.kmap is before and not out.exists()


def test_build_refuses_bad_inputs(maps, tmp_path, demo):
    before = maps.kmap
    assert not maps.build(tmp_path / "nothing", tmp_path / "m.zarr")
    assert "no such" in maps.message
    assert not maps.build(demo.study, demo.map_path)     # exists
    assert "exists" in maps.message
    assert not maps.build("", tmp_path / "m.zarr")
    assert maps.kmap is before


def test_build_failure_is_a_message(maps, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    before = maps.kmap
    assert maps.build(empty, tmp_path / "m.zarr", wait=True)
    assert not maps.ok and maps.message.startswith("cannot build")
    assert maps.kmap is before


def test_a_tilted_camera_is_built_on_rectified_frames(maps, tmp_path):
    """A study whose scene.yaml has a tilt and a lens: the workbench builds on the rectified
    frames, the same map as build_map on kfcore.io.rectified_frames."""
    from kfcore import build_map, open_frames, sim
    from kfcore.io import rectified_frames
    from kfcore.sim import load_scene

    raw = dict(load_scene("tiny").raw)
    raw["camera"] = dict(raw["camera"], tilt_deg=3.0, tilt_azimuth_deg=40.0, k1=-0.2, k2=0.03)
    run = sim.simulate(load_scene(raw), "study")
    sim.write_run(run, tmp_path / "study", progress=False)
    out = tmp_path / "tilted.zarr"
    assert maps.build(tmp_path / "study", out, wait=True)
    assert maps.ok, maps.message
    want = build_map(rectified_frames(open_frames(tmp_path / "study" / "frames"), run.camera),
                     run.camera, origin=tuple(maps.kmap.poses[0]))
    assert maps.kmap.camera == run.camera
    np.testing.assert_array_equal(maps.kmap.frame_indices, want.frame_indices)
    np.testing.assert_array_equal(maps.kmap.images, want.images)
