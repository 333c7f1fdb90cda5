"""What `kf` prints for the bad files kfcore.io reads (issue 12, items 3, 5 and 7): one line
``kf CMD: error: file[:line]: problem`` on stderr, exit 2, nothing written -- and no library
chatter (PyYAML's seven lines, libpng, FFmpeg) around it.

The alias bombs run in a child process with its address space capped, so a regression fails
with an error instead of taking the machine's memory; its timeout is a guard, not an assert.
"""

from __future__ import annotations

from pathlib import Path
import resource
import subprocess
import sys

import cv2
import numpy as np
import pytest
import yaml

from kfcore.cli import main

REPO = Path(__file__).resolve().parents[2]
GOOD_CAMERA = {"fx": 134.26, "fy": 134.26, "cx": 159.5, "cy": 119.5, "width": 320,
               "height": 240, "ceiling_height": 2.5}
#: address-space cap of the child `kf` (a normal run of these needs about 1/3 of it)
MEMORY_CAP = 3 << 30


def alias_bomb(levels: int = 9, width: int = 9) -> str:
    lines = ["a0: &a0 [" + ", ".join(["lol"] * width) + "]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]"
              for i in range(1, levels)]
    return "\n".join(lines) + "\n"


def _cap_memory():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP, MEMORY_CAP))


def kf(*args, cwd=None) -> subprocess.CompletedProcess:
    """``kf ARGS`` in a child process (memory capped), its stderr and stdout captured."""
    return subprocess.run([sys.executable, "-m", "kfcore.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=300, cwd=cwd or REPO,
                          preexec_fn=_cap_memory)


def one_error_line(stderr: str, command: str, *needles) -> str:
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith(f"kf {command}: error: "), stderr
    for needle in needles:
        assert needle in lines[0], stderr
    return lines[0]


def frame(i: int) -> np.ndarray:
    rng = np.random.default_rng(i)
    img = cv2.GaussianBlur((rng.random((240, 320)) * 255).astype(np.uint8), (5, 5), 0)
    return img


@pytest.fixture
def frames(tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    for i in range(3):
        assert cv2.imwrite(str(d / f"{i:06d}.png"), frame(i))
    return d


def write_camera(path, **changes) -> Path:
    lines = [f"{k}: {changes.get(k, v)}" for k, v in GOOD_CAMERA.items()]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def damaged_png(path: Path) -> None:
    data = bytearray(path.read_bytes())
    start = data.find(b"IDAT") + 8
    data[start:start + 40] = bytes(b ^ 0x5A for b in data[start:start + 40])
    path.write_bytes(bytes(data))


# ----------------------------------------------------------------------------- YAML bombs
@pytest.mark.bad_input
def test_alias_bomb_as_the_camera_of_kf_build(frames, tmp_path):
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(alias_bomb() + yaml.safe_dump(GOOD_CAMERA))
    out = tmp_path / "map.zarr"
    r = kf("build", frames, "--camera", bomb, "--out", out, "--no-progress")
    assert r.returncode == 2, r.stderr
    one_error_line(r.stderr, "build", f"{bomb}:1: ", "aliases are not allowed here")
    assert not out.exists()


@pytest.mark.bad_input
def test_alias_bomb_as_the_scene_of_kf_simulate(tmp_path):
    bomb = tmp_path / "scene.yaml"
    bomb.write_text(alias_bomb())
    out = tmp_path / "sim"
    r = kf("simulate", bomb, "--out", out, "--quiet")
    assert r.returncode == 2, r.stderr
    one_error_line(r.stderr, "simulate", f"{bomb}:1: ", "aliases are not allowed here")
    assert not out.exists()


@pytest.mark.bad_input
def test_alias_bomb_as_a_scene_file_beside_the_frames_of_kf_build(frames, tmp_path):
    (frames / "scene.yaml").write_text(alias_bomb())     # the camera is looked for there
    out = tmp_path / "map.zarr"
    r = kf("build", frames, "--out", out, "--no-progress")
    assert r.returncode == 2, r.stderr
    one_error_line(r.stderr, "build", f"{frames / 'scene.yaml'}:1: ", "aliases")
    assert not out.exists()


@pytest.mark.bad_input
def test_a_10_mb_camera_file_is_refused(frames, tmp_path, capfd):
    big = write_camera(tmp_path / "big.yaml")
    with open(big, "a", encoding="utf-8") as fh:
        fh.write("# padding\n" * (10 * 2**20 // 10))
    out = tmp_path / "map.zarr"
    assert main(["build", str(frames), "--camera", str(big), "--out", str(out),
                 "--no-progress"]) == 2
    one_error_line(capfd.readouterr().err, "build", str(big), "10 MiB", "at most 1 MiB")
    assert not out.exists()


# ----------------------------------------------------------------------------- one line
@pytest.mark.bad_input
def test_a_yaml_syntax_error_in_the_camera_is_one_line_with_its_line(frames, tmp_path):
    cam = tmp_path / "cam.yaml"
    cam.write_text("fx: 134.26\nfy: [134.26\ncx: 159.5\n")
    out = tmp_path / "map.zarr"
    r = kf("build", frames, "--camera", cam, "--out", out, "--no-progress")
    assert r.returncode == 2, r.stderr
    one_error_line(r.stderr, "build", f"{cam}:3: not valid YAML: ")
    assert not out.exists()


@pytest.mark.bad_input
def test_a_damaged_first_png_is_one_line_without_libpng(frames, tmp_path):
    damaged_png(frames / "000000.png")
    cam = write_camera(tmp_path / "cam.yaml")
    out = tmp_path / "map.zarr"
    r = kf("build", frames, "--camera", cam, "--out", out, "--no-progress")
    assert r.returncode == 2, r.stderr
    one_error_line(r.stderr, "build", f"{frames / '000000.png'}: not a readable image "
                                      "(libpng error: ")
    assert not out.exists()


@pytest.mark.bad_input
def test_a_damaged_png_later_in_the_folder_is_one_error_line_without_libpng(frames, tmp_path):
    damaged_png(frames / "000002.png")
    cam = write_camera(tmp_path / "cam.yaml")
    out = tmp_path / "map.zarr"
    r = kf("build", frames, "--camera", cam, "--out", out, "--no-progress")
    assert r.returncode == 2, r.stderr
    info, error = r.stderr.splitlines()        # kf build's own "kf build: FRAMES (3 frames)..."
    assert info.startswith(f"kf build: {frames} (3 frames)"), r.stderr
    one_error_line(error, "build", f"{frames / '000002.png'}: not a readable image")
    assert not out.exists()


@pytest.mark.bad_input
def test_a_truncated_video_is_one_line_without_ffmpeg(tmp_path):
    video = tmp_path / "walk.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (320, 240))
    assert writer.isOpened()
    for i in range(10):
        writer.write(cv2.cvtColor(frame(i), cv2.COLOR_GRAY2BGR))
    writer.release()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(video.read_bytes()[: video.stat().st_size // 2])     # no moov atom
    cam = write_camera(tmp_path / "cam.yaml")
    out = tmp_path / "map.zarr"
    r = kf("build", cut, "--camera", cam, "--out", out, "--no-progress")
    assert r.returncode == 2, r.stderr
    one_error_line(r.stderr, "build", f"{cut}: ", "video")
    assert not out.exists()


# ----------------------------------------------------------------------------- impossible cameras
@pytest.mark.bad_input
@pytest.mark.parametrize("field, value, words", [
    ("fx", "1e300", "more than the image width"),
    ("fx", "0", "fx must be a positive finite number"),
    ("fx", "-1", "fx must be a positive finite number"),
    ("fx", "nan", "fx must be a positive finite number"),
    ("cx", "-5000", "cx is -5000, outside the image"),
    ("width", "320.5", "width must be a whole number of pixels"),
    ("height", "0", "height must be a positive integer"),
    ("ceiling_height", "0", "ceiling_height must be a positive finite number"),
    ("ceiling_height", "1e9", "higher than any ceiling"),
])
def test_kf_build_refuses_an_impossible_camera_before_any_work(frames, tmp_path, capfd, field,
                                                                value, words):
    cam = write_camera(tmp_path / "cam.yaml", **{field: value})
    out = tmp_path / "fresh" / "map.zarr"
    assert main(["build", str(frames), "--camera", str(cam), "--out", str(out),
                 "--no-progress"]) == 2
    line = list(GOOD_CAMERA).index(field) + 1
    one_error_line(capfd.readouterr().err, "build", f"{cam}:{line}: {field}", words)
    assert not out.exists() and not out.parent.exists()
