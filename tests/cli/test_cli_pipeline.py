"""The `kf` pipeline end to end on the `tiny` preset (simulate -> build -> localize -> eval,
mosaic, demo --quick), exit codes, and the bad inputs of issue 4."""

from __future__ import annotations

import json
import os
from pathlib import Path
import shlex
import shutil
import signal
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest
import yaml

from kfcore.cli import main


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("pipeline")
    assert main(["simulate", "tiny", "--out", str(d / "study"), "--quiet"]) == 0
    assert main(["simulate", "tiny", "--run", "localize", "--out", str(d / "loc"),
                 "--quiet"]) == 0
    assert main(["build", str(d / "study"), "--out", str(d / "map.zarr"), "--workers", "2",
                 "--no-progress"]) == 0
    return d


def test_build_writes_a_map_in_scene_metres(work):
    import pandas as pd

    from kfcore.io.store import load_map

    kmap = load_map(work / "map.zarr")
    gt = pd.read_csv(work / "study" / "frames.csv")[["x", "y"]].to_numpy()
    assert 3 <= len(kmap) <= 10
    err = np.hypot(*(kmap.poses[:, :2] - gt[kmap.frame_indices]).T)
    assert err.max() < 0.05
    assert kmap.provenance["source_sha256"] and "kf build" in kmap.provenance["command"]
    assert kmap.params["keyframes"] == {"window": 50, "ratio": 0.5}


def test_localize_then_eval(work, capsys):
    assert main(["localize", str(work / "map.zarr"), str(work / "loc"), "--out",
                 str(work / "traj.tum"), "--csv", str(work / "per-frame.csv"), "--workers", "2",
                 "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "frames localized" in out and "frames.csv" in out
    import pandas as pd

    df = pd.read_csv(work / "per-frame.csv")
    assert len(df) == 62 and {"similarity", "keyframe", "localized"} <= set(df.columns)
    assert main(["eval", str(work / "traj.tum"), str(work / "loc" / "groundtruth.tum"),
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["overall"]["share_localized"] >= 0.99
    assert res["overall"]["rmse_m"] < 0.05
    assert res["overall"]["wrong_room"] == 0
    assert {r["region"] for r in res["regions"]} == {"room", "corridor"}
    assert main(["eval", str(work / "traj.tum"), str(work / "loc" / "groundtruth.tum")]) == 0
    text = capsys.readouterr().out
    assert "RMSE m" in text and "corridor" in text


def test_mosaic_and_info(work, capsys):
    out = work / "mosaic.png"
    assert main(["mosaic", str(work / "map.zarr"), "--out", str(out), "--poses"]) == 0
    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] > 100
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["metres_per_pixel"] > 0 and len(meta["world_to_pixel"]) == 2
    assert "m/px" in capsys.readouterr().out
    assert main(["info", str(work / "map.zarr")]) == 0


def test_demo_quick(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--quick", "--out", str(out), "--no-progress", "--workers", "2",
                 "--every", "4"]) == 0
    text = capsys.readouterr().out
    assert "report:" in text and "(a) every" in text and "(b) ORB inliers" in text
    for name in ("report.html", "map.png", "regions.png", "summary.json", "traj.tum",
                 "traj_every_k.tum", "traj_feature_only.tum", "map.zarr"):
        assert (out / name).exists(), name
    summary = json.loads((out / "summary.json").read_text())
    method = summary["methods"]["method (content similarity)"]
    assert method["overall"]["rmse_m"] < 0.05 and method["overall"]["wrong_room"] == 0
    assert summary["summary"]["study_frames_covered"] == 1.0


# ----------------------------------------------------------------------------- bad input
def _fails(args, capsys, *needles):
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    for n in needles:
        assert n in err, err
    return err


def test_bad_inputs_to_build(work, tmp_path, capsys):
    cam = tmp_path / "cam.yaml"
    cam.write_text(yaml.safe_dump({"fx": 134.26, "fy": 134.26, "cx": 159.5, "cy": 119.5,
                                   "width": 320, "height": 240}))
    frames = work / "study" / "frames"
    out = tmp_path / "new.zarr"
    _fails(["build", str(tmp_path / "nope"), "--out", str(out)], capsys, "no such")
    (tmp_path / "empty").mkdir()
    _fails(["build", str(tmp_path / "empty"), "--out", str(out), "--camera", str(cam)], capsys,
           "no images")
    (tmp_path / "bad.mp4").write_bytes(b"this is not a video" * 100)
    _fails(["build", str(tmp_path / "bad.mp4"), "--out", str(out)], capsys, "bad.mp4")
    (tmp_path / "empty.mp4").write_bytes(b"")
    _fails(["build", str(tmp_path / "empty.mp4"), "--out", str(out)], capsys, "empty.mp4")
    _fails(["build", str(frames), "--out", str(out), "--camera", str(cam)], capsys,
           "ceiling_height")
    _fails(["build", str(frames), "--out", str(out), "--camera", str(tmp_path / "no.yaml")],
           capsys, "no.yaml")
    assert not out.exists()


def test_failed_build_leaves_the_good_map(work, tmp_path, capsys):
    import shutil

    from kfcore.io.store import load_map

    good = tmp_path / "good.zarr"
    shutil.copytree(work / "map.zarr", good)
    before = load_map(good)
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    for name in sorted((work / "study" / "frames").iterdir())[:12]:
        shutil.copy(name, mixed / name.name)
    small = cv2.resize(cv2.imread(str(mixed / "000005.png")), (160, 120))
    cv2.imwrite(str(mixed / "000005.png"), small)
    _fails(["build", str(mixed), "--out", str(good), "--camera",
            str(work / "study" / "scene.yaml"), "--no-progress"], capsys, "000005.png")
    after = load_map(good)
    np.testing.assert_array_equal(after.poses, before.poses)
    np.testing.assert_array_equal(after.images, before.images)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_localize_refuses_another_camera(work, tmp_path, capsys):
    scene = yaml.safe_load((work / "study" / "scene.yaml").read_text())
    cam = dict(scene["camera"])
    cam["fx"] = cam["fy"] = float(cam["fx"]) * 1.3
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump(cam))
    _fails(["localize", str(work / "map.zarr"), str(work / "loc"), "--out",
            str(tmp_path / "t.tum"), "--camera", str(other)], capsys, "not the camera", "fx")
    small = tmp_path / "small"
    small.mkdir()
    for name in sorted((work / "loc" / "frames").iterdir())[:3]:
        cv2.imwrite(str(small / name.name), cv2.resize(cv2.imread(str(name)), (160, 120)))
    _fails(["localize", str(work / "map.zarr"), str(small), "--out", str(tmp_path / "t.tum")],
           capsys, "160 x 120")
    assert not (tmp_path / "t.tum").exists()
    _fails(["localize", str(tmp_path / "nomap.zarr"), str(work / "loc"), "--out",
            str(tmp_path / "t.tum")], capsys, "nomap.zarr")


def test_eval_bad_files(work, tmp_path, capsys):
    bad = tmp_path / "bad.tum"
    bad.write_text("1 2 3\n")
    _fails(["eval", str(bad), str(work / "loc" / "groundtruth.tum")], capsys, "bad.tum:1")
    _fails(["eval", str(tmp_path / "none.tum"), str(work / "loc" / "groundtruth.tum")], capsys,
           "none.tum")


def test_ctrl_c_during_build_leaves_nothing(work, tmp_path):

    # the tiny study walked five times over (430 frames): its build takes several seconds, so
    # the Ctrl-C surely lands in the middle of it (the 86 frames alone can be done within the
    # second the test waits, and a SIGINT during interpreter shutdown is not kf's to handle)
    long = tmp_path.parent / f"{tmp_path.name}-long-study"
    (long / "frames").mkdir(parents=True)
    shutil.copy(work / "study" / "scene.yaml", long / "scene.yaml")
    originals = sorted((work / "study" / "frames").glob("*.png"))
    for i in range(5 * len(originals)):
        (long / "frames" / f"{i:06d}.png").symlink_to(originals[i % len(originals)])
    out = tmp_path / "interrupted.zarr"
    proc = subprocess.Popen([sys.executable, "-m", "kfcore.cli", "build", str(long),
                             "--out", str(out), "--workers", "2", "--no-progress"],
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            cwd=Path(__file__).resolve().parents[2])
    line = proc.stderr.readline()              # "kf build: ..." once the frames are open
    assert "kf build" in line, line
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name != "interrupted.zarr"]
    # the worker processes are gone with their parent
    children = [p for p in os.listdir("/proc") if p.isdigit()]
    for pid in children:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        assert ppid != proc.pid


# ----------------------------------------------------------------------------- pipes, Ctrl-C
def _through_a_pipe(kf_args, reader, cwd):
    """``kf ARGS | READER`` in bash (no pipefail): kf's exit status and the pipeline's stderr."""
    kf = " ".join(shlex.quote(a) for a in [sys.executable, "-m", "kfcore.cli", *kf_args])
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}      # every print a write: the pipe breaks mid-way
    done = subprocess.run(["bash", "-c", f"{kf} | {reader}; exit ${{PIPESTATUS[0]}}"],
                          capture_output=True, text=True, cwd=cwd, env=env, timeout=120)
    return done.returncode, done.stdout, done.stderr


@pytest.mark.parametrize("command", ["info", "match"])
def test_a_closed_pipe_ends_quietly(work, command):
    repo = Path(__file__).resolve().parents[2]
    frames = work / "study" / "frames"
    args, n = ((["info", str(work / "map.zarr")], 2) if command == "info" else
               (["match", str(frames / "000000.png"), str(frames / "000003.png")], 3))
    code, out, err = _through_a_pipe(args, f"head -{n}", repo)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert code in (0, 141), err              # 0 when kf wrote everything before head left
    assert len(out.splitlines()) == n
    # a reader gone before the first write (true reads nothing): the status says so, as git's
    code, out, err = _through_a_pipe(args, "true", repo)
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
    assert code == 141, err


def test_ctrl_c_gives_130_also_when_the_command_stops_on_it(monkeypatch, capsys):
    # kf serve stops its server on Ctrl-C and returns: the status is still the 130 of every command
    import kfcore.cli.eval as eval_command

    def stops_on_ctrl_c(args):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(10)
        except KeyboardInterrupt:
            return 0
        return 0

    monkeypatch.setattr(eval_command, "run", stops_on_ctrl_c)
    before = signal.getsignal(signal.SIGINT)
    assert main(["eval", "a.tum", "b.tum"]) == 130
    assert capsys.readouterr().err.strip() == "kf eval: interrupted"
    assert signal.getsignal(signal.SIGINT) is before     # the caller's handler is back


def test_a_failed_demo_leaves_no_new_folder(tmp_path, monkeypatch, capsys):
    import kfcore.cli.demo as demo_command

    def fails(*args, **kwargs):
        raise ValueError("the build failed")

    monkeypatch.setattr(demo_command, "build_map", fails)   # after the runs were simulated
    out = tmp_path / "demo"
    assert main(["demo", "--quick", "--out", str(out), "--no-progress"]) == 2
    assert "the build failed" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())
