"""kfcore.io.inputs.open_input: video, image folder, simulator output; camera and companion files.

Every case is a known answer or a one-line error naming the path and the problem."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml

from kfcore import sim
from kfcore.camera import Camera
from kfcore.io.frame_source import FolderFrames, VideoFrames
from kfcore.io.inputs import (Input, find_companion_files, frame_timestamps, open_input,
                              read_frames_table)

W, H = 64, 48
CAMERA = Camera.from_fov(W, H, fov_deg=90.0, ceiling_height=2.5)


def frame(i: int) -> np.ndarray:
    img = np.full((H, W), (30 + 10 * i) % 230, np.uint8)
    img[8:20, 4 + 3 * i: 14 + 3 * i] = 255
    return img


def write_folder(folder, n=4, size=(W, H)):
    folder.mkdir(parents=True)
    for i in range(n):
        cv2.imwrite(str(folder / f"{i:03d}.png"), cv2.resize(frame(i), size))
    return folder


def write_camera(path, camera=CAMERA, **changes):
    path.write_text(yaml.safe_dump({**camera.to_dict(), **changes}))
    return path


def one_line(exc_info, *needles) -> str:
    message = str(exc_info.value)
    assert "\n" not in message, message
    for needle in needles:
        assert str(needle) in message, message
    return message


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """A real `kf simulate` output folder (the tiny preset at 64 x 48)."""
    out = tmp_path_factory.mktemp("sim") / "study"
    run = sim.simulate("tiny", run="study", size=f"{W}x{H}")
    sim.write_run(run, out, progress=False)
    return out, run


# -- the three kinds of input --------------------------------------------------------------
def test_video_with_a_camera_beside(tmp_path):
    clip = tmp_path / "clip"
    clip.mkdir()
    video = clip / "run.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (W, H))
    assert writer.isOpened()
    for i in range(5):
        writer.write(cv2.cvtColor(frame(i), cv2.COLOR_GRAY2BGR))
    writer.release()
    cam_file = write_camera(clip / "camera.yaml")
    inp = open_input(video)
    assert isinstance(inp, Input) and isinstance(inp.frames, VideoFrames)
    assert inp.frames_path == video and inp.path == video
    assert inp.frame_size == (W, H) and inp.frames.n_frames == 5
    assert inp.camera == CAMERA and inp.camera_source == str(cam_file)
    assert inp.groundtruth_path is None and inp.frames_table is None and inp.scene_path is None
    assert inp.timestamps() is None


def test_image_folder_without_companions(tmp_path):
    folder = write_folder(tmp_path / "run" / "imgs", n=3)
    inp = open_input(folder)
    assert isinstance(inp.frames, FolderFrames) and len(inp.frames) == 3
    assert inp.frames_path == folder
    assert inp.camera is None and inp.camera_source is None
    np.testing.assert_array_equal(inp.frames.read(2), frame(2))


def test_simulator_output_folder(simulated):
    out, run = simulated
    inp = open_input(out)
    assert inp.frames_path == out / "frames" and len(inp.frames) == len(run)
    assert inp.camera == run.camera and inp.camera_source == str(out / "scene.yaml")
    assert inp.scene_path == out / "scene.yaml"
    assert inp.groundtruth_path == out / "groundtruth.tum"
    assert inp.frames_table_path == out / "frames.csv"
    np.testing.assert_allclose(inp.frames_table[["x", "y", "heading"]].to_numpy(),
                               run.groundtruth[["x", "y", "heading"]].to_numpy(), atol=1e-6)
    stamps = inp.timestamps()
    assert len(stamps) == len(run) and stamps[0] == 0.0
    assert stamps[3] == pytest.approx(3 / run.fps, abs=1e-6)
    # the frames folder itself finds the same companions one folder up
    inner = open_input(out / "frames")
    assert inner.frames_path == out / "frames" and inner.camera == run.camera
    assert inner.groundtruth_path == out / "groundtruth.tum"


# -- the camera ------------------------------------------------------------------------------
def test_camera_beside_the_frames_inside_or_one_folder_up(tmp_path):
    folder = write_folder(tmp_path / "run" / "imgs")
    up = write_camera(tmp_path / "run" / "camera.yaml")
    assert open_input(folder).camera_source == str(up)
    inside = write_camera(folder / "camera.yaml", fx=60.0)
    inp = open_input(folder)
    assert inp.camera_source == str(inside) and inp.camera.fx == 60.0


def test_camera_yaml_before_scene_yaml_and_given_before_both(simulated, tmp_path):
    import shutil

    out = tmp_path / "sim"
    shutil.copytree(simulated[0], out)
    cam_file = write_camera(out / "camera.yaml", fx=50.0, fy=50.0)
    inp = open_input(out)
    assert inp.camera_source == str(cam_file) and inp.camera.fx == 50.0
    other = write_camera(tmp_path / "other.yaml", fx=40.0, fy=40.0)
    inp = open_input(out, camera=other)
    assert inp.camera_source == str(other) and inp.camera.fx == 40.0
    inp = open_input(out, camera=CAMERA)
    assert inp.camera is CAMERA and inp.camera_source == "given"


@pytest.mark.bad_input
def test_missing_camera(tmp_path):
    folder = write_folder(tmp_path / "imgs")
    assert open_input(folder).camera is None
    with pytest.raises(FileNotFoundError) as info:
        open_input(folder, camera=tmp_path / "nope.yaml")
    one_line(info, tmp_path / "nope.yaml", "no such camera file")


@pytest.mark.bad_input
def test_bad_camera_file_beside_is_an_error(tmp_path):
    folder = write_folder(tmp_path / "imgs")
    (folder / "camera.yaml").write_text("fx: 1\n")
    with pytest.raises(ValueError) as info:
        open_input(folder)
    one_line(info, folder / "camera.yaml", "missing fy")


@pytest.mark.bad_input
def test_bad_camera_argument(tmp_path):
    folder = write_folder(tmp_path / "imgs")
    with pytest.raises(ValueError) as info:
        open_input(folder, camera=3.5)
    one_line(info, "camera must be a kfcore.Camera or a camera file, got float")


@pytest.mark.parametrize("where", ["given Camera", "given file", "beside"])
@pytest.mark.bad_input
def test_conflicting_sizes(tmp_path, where):
    folder = write_folder(tmp_path / "imgs")
    big = Camera.from_fov(2 * W, 2 * H, ceiling_height=2.5)
    if where == "given Camera":
        kwargs, source = {"camera": big}, "given"
    elif where == "given file":
        path = write_camera(tmp_path / "big.yaml", camera=big)
        kwargs, source = {"camera": path}, path
    else:
        path = write_camera(folder / "camera.yaml", camera=big)
        kwargs, source = {}, path
    with pytest.raises(ValueError) as info:
        open_input(folder, **kwargs)
    one_line(info, f"frame 0 of {folder} is {W} x {H} pixels", f"{2 * W} x {2 * H}",
             f"camera from {source}")


# -- paths and companion files -----------------------------------------------------------------
@pytest.mark.bad_input
def test_missing_path(tmp_path):
    with pytest.raises(FileNotFoundError) as info:
        open_input(tmp_path / "nothing")
    one_line(info, tmp_path / "nothing", "no such file or folder")


@pytest.mark.bad_input
def test_unreadable_frames_are_one_line_errors(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError) as info:
        open_input(tmp_path / "empty")
    one_line(info, tmp_path / "empty", "no images")
    (tmp_path / "bad.mp4").write_bytes(b"not a video" * 50)
    with pytest.raises(ValueError) as info:
        open_input(tmp_path / "bad.mp4")
    one_line(info, tmp_path / "bad.mp4")


@pytest.mark.bad_input
def test_broken_frames_table_is_one_line_error(tmp_path):
    folder = write_folder(tmp_path / "run" / "imgs")
    (tmp_path / "run" / "frames.csv").write_text('a,b\n1,2\n"3,4\n')
    with pytest.raises(ValueError) as info:
        open_input(folder)
    one_line(info, tmp_path / "run" / "frames.csv", "not a readable CSV table")


def test_frames_table_and_timestamps(tmp_path):
    path = tmp_path / "frames.csv"
    path.write_text("index,timestamp,x\n4,0.5,1\n7,1.25,2\n")
    table = read_frames_table(path)
    assert frame_timestamps(table) == {4: 0.5, 7: 1.25}
    path.write_text("timestamp\n0.5\n1.0\n")
    assert frame_timestamps(read_frames_table(path)) == {0: 0.5, 1: 1.0}
    path.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError) as info:
        read_frames_table(path, required=("timestamp", "region"))
    one_line(info, path, "lacks the column(s) timestamp, region")
    with pytest.raises(FileNotFoundError) as info:
        read_frames_table(tmp_path / "none.csv")
    one_line(info, tmp_path / "none.csv", "not found")


@pytest.mark.bad_input
def test_timestamps_need_the_column(tmp_path):
    folder = write_folder(tmp_path / "run" / "imgs")
    (tmp_path / "run" / "frames.csv").write_text("index,x\n0,1\n")
    inp = open_input(folder)
    assert list(inp.frames_table.columns) == ["index", "x"]
    with pytest.raises(ValueError, match="no 'timestamp' column"):
        inp.timestamps()


def test_find_companion_files_takes_the_first_folder_holding_each(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    (a / "frames.csv").write_text("timestamp\n0\n")
    (b / "frames.csv").write_text("timestamp\n0\n")
    (b / "groundtruth.tum").write_text("")
    found = find_companion_files(a, b)
    assert found.frames_csv == a / "frames.csv" and found.groundtruth_tum == b / "groundtruth.tum"
    assert found.camera_yaml is None and found.scene_yaml is None


# -- YAML beside the frames is read safely (issue 12, items 3 and 5) -----------------------
def _alias_bomb() -> str:
    lines = ["a0: &a0 [" + ", ".join(["x"] * 9) + "]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 9)]
    return "\n".join(lines) + "\n"


@pytest.mark.bad_input
@pytest.mark.parametrize("name", ["camera.yaml", "scene.yaml"])
def test_alias_bomb_beside_the_frames_is_refused(tmp_path, name):
    folder = write_folder(tmp_path / "imgs")
    (folder / name).write_text(_alias_bomb())
    with pytest.raises(ValueError) as info:
        open_input(folder)
    one_line(info, f"{folder / name}:1: ", "aliases are not allowed here")


@pytest.mark.bad_input
def test_impossible_camera_beside_the_frames_is_refused_before_reading_them(tmp_path, monkeypatch):
    folder = write_folder(tmp_path / "imgs")
    write_camera(folder / "camera.yaml", fx=1e300)
    decoded = []
    monkeypatch.setattr(FolderFrames, "_decode", lambda self, *a, **k: decoded.append(a))
    with pytest.raises(ValueError) as info:
        open_input(folder)
    one_line(info, folder / "camera.yaml", "fx / ceiling_height", "more than the image width")
    assert decoded == []
