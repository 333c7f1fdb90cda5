"""`kf calibrate` and the cameras with lens distortion and tilt on the command line (issue 10):
the tilt estimated from a simulated study run, a build on levelled frames, and the bad inputs
(a lens or a tilt that folds the image, too little motion, a map's optics not the frames')."""

from __future__ import annotations

import dataclasses
import shutil

import pytest

from kfcore import Camera
from kfcore.cli import main
from kfcore.io import load_map
from kfcore.sim import preset_path


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("calibrate")
    text = preset_path("tiny").read_text(encoding="utf-8")
    camera = "camera:\n  height: 0.15             # camera above the floor: T_z = 2.45 m\n  fov_deg: 100\n"
    assert camera in text
    (d / "tilted.yaml").write_text(text.replace(
        camera, camera + "  tilt_deg: 4\n  tilt_azimuth_deg: 30\n  k1: -0.2\n  k2: 0.03\n"))
    assert main(["simulate", str(d / "tilted.yaml"), "--out", str(d / "study"), "--quiet"]) == 0
    real = Camera.from_yaml(d / "study" / "scene.yaml")
    assert real.tilt_deg == 4.0 and real.k1 == -0.2
    # what a user knows before calibrating: the lens, not the tilt
    dataclasses.replace(real, tilt_deg=0.0, tilt_azimuth_deg=0.0).write_yaml(d / "lens.yaml")
    return d


def _one_line_error(argv, capsys, *, command: str) -> str:
    assert main(argv) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith(f"kf {command}: error: "), err
    return err[0]


def test_calibrate_then_build_on_levelled_frames(work, capsys):
    out = work / "camera-tilted.yaml"
    assert main(["calibrate", str(work / "study"), "--camera", str(work / "lens.yaml"),
                 "--out", str(out)]) == 0
    assert "tilt" in capsys.readouterr().out
    found = Camera.from_yaml(out)
    assert abs(found.tilt_deg - 4.0) < 0.5 and abs(found.tilt_azimuth_deg - 30.0) < 10.0
    assert found.k1 == -0.2 and found.fx == Camera.from_yaml(work / "lens.yaml").fx
    assert main(["build", str(work / "study"), "--camera", str(out), "--out",
                 str(work / "map.zarr"), "--no-progress"]) == 0
    stored = load_map(work / "map.zarr").camera
    assert stored == found                                   # the map records the optics


@pytest.mark.bad_input
@pytest.mark.parametrize("edit, words", [
    ({"k1": -0.2, "k2": 0.0}, ["k1", "folds the image over"]),
    ({"tilt_deg": 12}, ["tilt_deg is 12 deg"]),
    ({"p1": "x"}, ["p1 must be a number"]),
])
def test_a_camera_file_that_cannot_be_a_real_camera(work, tmp_path, capsys, edit, words):
    data = Camera.from_yaml(work / "lens.yaml").to_dict()
    data.update(edit)
    (tmp_path / "camera.yaml").write_text("".join(f"{k}: {v}\n" for k, v in data.items()))
    line = _one_line_error(["build", str(work / "study"), "--camera", str(tmp_path / "camera.yaml"),
                            "--out", str(tmp_path / "m.zarr"), "--no-progress"], capsys,
                           command="build")
    assert all(w in line for w in words) and "camera.yaml:" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["camera.yaml"]


@pytest.mark.bad_input
def test_calibrating_a_still_video_is_too_little_motion(work, tmp_path, capsys):
    frames = tmp_path / "still"
    frames.mkdir()
    for i in range(15):
        shutil.copy(work / "study" / "frames" / "000000.png", frames / f"{i:06d}.png")
    line = _one_line_error(["calibrate", str(frames), "--camera", str(work / "lens.yaml"),
                            "--out", str(tmp_path / "out.yaml")], capsys, command="calibrate")
    assert "too little motion" in line and "0 frame pairs" in line, line
    assert not (tmp_path / "out.yaml").exists()


@pytest.fixture(scope="module")
def tilted_map(work):
    """A map built with the run's own camera (scene.yaml: the true tilt and lens)."""
    path = work / "tilted-map.zarr"
    assert main(["build", str(work / "study"), "--out", str(path), "--no-progress"]) == 0
    assert load_map(path).camera.tilt_deg == 4.0
    return path


@pytest.mark.bad_input
def test_frames_of_another_tilt_than_the_map_are_refused(work, tilted_map, tmp_path, capsys):
    line = _one_line_error(["localize", str(tilted_map), str(work / "study"), "--camera",
                            str(work / "lens.yaml"), "--out", str(tmp_path / "t.tum"),
                            "--no-progress"], capsys, command="localize")
    assert "tilt_deg 0 (frames)" in line, line
    assert not list(tmp_path.iterdir())


@pytest.mark.bad_input
def test_a_focal_length_the_video_does_not_show_is_refused(work, tmp_path, capsys):
    line = _one_line_error(["calibrate", str(work / "study"), "--camera", str(work / "lens.yaml"),
                            "--out", str(tmp_path / "out.yaml"), "--refine-focal"], capsys,
                           command="calibrate")
    assert "focal length is not observable" in line, line
    assert not (tmp_path / "out.yaml").exists()


def test_kf_info_names_the_optics_of_the_map_camera(tilted_map, capsys):
    assert main(["info", str(tilted_map)]) == 0
    out = capsys.readouterr().out
    optics = [line for line in out.splitlines() if line.strip().startswith("optics")]
    assert len(optics) == 1 and "tilt_deg 4" in optics[0] and "k1 -0.2" in optics[0], optics


def test_fov_replaces_the_intrinsics_and_keeps_the_lens_of_the_camera_file(work, tmp_path):
    out = tmp_path / "fov.zarr"
    assert main(["build", str(work / "study"), "--camera", str(work / "lens.yaml"), "--fov", "100",
                 "--out", str(out), "--no-progress"]) == 0
    cam = load_map(out).camera
    lens = Camera.from_yaml(work / "lens.yaml")
    assert (cam.k1, cam.k2) == (lens.k1, lens.k2) and cam.k1 != 0
    assert cam.fx == pytest.approx(Camera.from_fov(cam.width, cam.height, fov_deg=100).fx)
