"""Output folders: frames, TUM ground truth (read by evo), frames.csv, scene.yaml, video."""

from __future__ import annotations


import cv2
import numpy as np
import pandas as pd
import pytest
import yaml

from kfcore import sim
from kfcore.camera import Camera
from kfcore.cli import main as kf_main


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "tiny"
    run = sim.simulate("tiny", run="localize", seed=2)
    sim.write_run(run, out, video=True, progress=False)
    return run, out


def test_layout_and_frames(written):
    run, out = written
    assert sorted(p.name for p in out.iterdir()) == ["frames", "frames.csv", "groundtruth.tum",
                                                      "odometry.tum", "scene.yaml", "video.mp4"]
    files = sorted((out / "frames").iterdir())
    assert [f.name for f in files] == [f"{i:06d}.png" for i in range(len(run))]
    for i in (0, len(run) // 2, len(run) - 1):
        img = cv2.imread(str(files[i]), cv2.IMREAD_UNCHANGED)
        assert np.array_equal(img, run.render(i))  # lossless, byte-identical to the API
    cap = cv2.VideoCapture(str(out / "video.mp4"))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    ok, first = cap.read()
    cap.release()
    assert ok and abs(n - len(run)) <= 1 and first.shape == (240, 320, 3)
    assert np.mean(np.abs(first[..., 0].astype(float) - run.render(0))) < 8


def test_tum_file_loads_in_evo(written):
    from evo.tools import file_interface

    run, out = written
    traj = file_interface.read_tum_trajectory_file(str(out / "groundtruth.tum"))
    g = run.groundtruth
    assert traj.num_poses == len(run)
    assert np.allclose(traj.timestamps, g["timestamp"], atol=1e-6)
    assert np.allclose(traj.positions_xyz[:, :2], g[["x", "y"]], atol=1e-6)
    assert np.allclose(traj.positions_xyz[:, 2], 0)
    # evo's quaternions are w, x, y, z: a pure yaw equal to the heading
    q = traj.orientations_quat_wxyz
    yaw = 2 * np.arctan2(q[:, 3], q[:, 0])
    assert np.allclose(np.angle(np.exp(1j * (yaw - g["heading"]))), 0, atol=1e-6)
    assert np.allclose(q[:, 1:3], 0)


def test_odometry_file_is_the_runs_odometry_at_the_frames_timestamps(written):
    from kfcore.io.tum import read_tum

    run, out = written
    odo = read_tum(out / "odometry.tum")
    truth = read_tum(out / "groundtruth.tum")
    assert np.array_equal(odo.timestamps, truth.timestamps)
    assert np.allclose(odo.poses[:, :2], run.odometry.poses[:, :2], atol=2e-6)
    assert np.allclose(np.angle(np.exp(1j * (odo.poses[:, 2] - run.odometry.poses[:, 2]))), 0,
                       atol=1e-6)
    # noisy by default: it starts on the ground truth and then drifts away from it
    assert np.allclose(odo.poses[0], truth.poses[0], atol=1e-6)
    assert 1e-4 < np.hypot(*(odo.poses[-1, :2] - truth.poses[-1, :2])) < 0.5
    # scene.yaml records the odometry errors with the seed used
    doc = yaml.safe_load((out / "scene.yaml").read_text())
    assert doc["simulation"]["odometry"] == run.odometry_params.replace(seed=2).to_dict()


def test_frames_csv_and_scene_yaml(written):
    run, out = written
    table = pd.read_csv(out / "frames.csv")
    assert list(table.columns) == ["index", "timestamp", "x", "y", "heading", "region", "kidnapped"]
    pd.testing.assert_frame_equal(table, run.groundtruth, check_exact=False, atol=1e-6)
    doc = yaml.safe_load((out / "scene.yaml").read_text())
    cam = Camera.from_dict(doc["camera"])
    assert cam == run.camera
    assert doc["simulation"]["run"] == "localize" and doc["simulation"]["seed"] == 2
    # the written scene reloads as the same scene and gives the same run
    again = sim.simulate(out / "scene.yaml", run="localize", seed=2)
    pd.testing.assert_frame_equal(again.groundtruth, run.groundtruth)
    assert again.render(5).tobytes() == run.render(5).tobytes()


def test_existing_output_is_not_clobbered(written, tmp_path):
    run, out = written
    with pytest.raises(ValueError, match="not empty"):
        sim.write_run(run, out, progress=False)
    (tmp_path / "f").write_text("x")
    with pytest.raises(ValueError, match="not a folder"):
        sim.write_run(run, tmp_path / "f", progress=False)


def test_interrupted_write_leaves_nothing(tmp_path, monkeypatch):
    run = sim.simulate("tiny")
    calls = {"n": 0}
    real = run.render

    def render_then_interrupt(i):
        calls["n"] += 1
        if calls["n"] == 10:
            raise KeyboardInterrupt
        return real(i)

    monkeypatch.setattr(run, "render", render_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        sim.write_run(run, tmp_path / "out", progress=False)
    assert list(tmp_path.iterdir()) == []


def test_overwrite_replaces_the_folder(tmp_path):
    run = sim.simulate("tiny", run="localize")
    out = tmp_path / "o"
    out.mkdir()
    (out / "stale.txt").write_text("old")
    sim.write_run(run, out, progress=False, overwrite=True)
    assert not (out / "stale.txt").exists() and (out / "frames.csv").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def test_cli_writes_a_run(tmp_path, capsys):
    rc = kf_main(["simulate", "tiny", "--out", str(tmp_path / "c"), "--run", "localize",
                  "--size", "160x120", "--seed", "3", "--color", "--quiet"])
    assert rc == 0
    assert "wrote" in capsys.readouterr().out
    img = cv2.imread(str(tmp_path / "c" / "frames" / "000000.png"), cv2.IMREAD_UNCHANGED)
    assert img.shape == (120, 160, 3)
    ref = sim.simulate("tiny", run="localize", size=(160, 120), seed=3, color=True).render(0)
    assert np.array_equal(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), ref)
    assert kf_main(["simulate", "tiny", "--out", str(tmp_path / "d"), "--size", "huge"]) == 2
    assert kf_main(["simulate", "tiny"]) == 2
    assert "--out DIR is required" in capsys.readouterr().err
