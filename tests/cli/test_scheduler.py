"""``--scheduler ADDRESS``: kf build / kf localize / kf demo on a Dask cluster give the local run.

A ``LocalCluster`` of two worker processes on 127.0.0.1 (module-scoped, closed
after); the `tiny` preset built and localized locally and on the cluster:
the same map arrays, the same TUM bytes. Bad input: an address that is not
one, a scheduler nobody listens at (one line, exit 2, nothing written).
"""

from __future__ import annotations

from pathlib import Path
import shutil
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import zarr

from kfcore.cli import main

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("scheduler")
    assert main(["simulate", "tiny", "--out", str(d / "study"), "--quiet"]) == 0
    assert main(["simulate", "tiny", "--run", "localize", "--out", str(d / "loc"),
                 "--quiet"]) == 0
    assert main(["build", str(d / "study"), "--out", str(d / "local.zarr"), "--workers", "2",
                 "--no-progress"]) == 0
    return d


def _arrays(store) -> dict:
    """Every array of a zarr store, by path."""
    root = zarr.open_group(str(store), mode="r")
    out = {}

    def walk(group, prefix):
        for name, arr in group.arrays():
            out[f"{prefix}{name}"] = arr[...]
        for name, sub in group.groups():
            walk(sub, f"{prefix}{name}/")

    walk(root, "")
    return out


def test_build_on_the_cluster_gives_the_local_map(work, cluster):
    out = work / "cluster.zarr"
    assert main(["build", str(work / "study"), "--out", str(out), "--no-progress",
                 "--scheduler", cluster.scheduler_address]) == 0
    local, remote = _arrays(work / "local.zarr"), _arrays(out)
    assert sorted(local) == sorted(remote) and len(local) > 5
    for name in local:
        a, b = local[name], remote[name]
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert a.tobytes() == b.tobytes(), name


def test_localize_on_the_cluster_gives_the_local_trajectory(work, cluster):
    args = ["localize", str(work / "local.zarr"), str(work / "loc"), "--no-progress"]
    assert main(args + ["--out", str(work / "local.tum"), "--csv", str(work / "local.csv"),
                        "--workers", "2"]) == 0
    assert main(args + ["--out", str(work / "cluster.tum"), "--csv", str(work / "cluster.csv"),
                        "--scheduler", cluster.scheduler_address]) == 0
    local = (work / "local.tum").read_bytes()
    assert local and local == (work / "cluster.tum").read_bytes()
    assert (work / "local.csv").read_bytes() == (work / "cluster.csv").read_bytes()
    assert local.count(b"\n") > 20


@pytest.mark.slow
def test_demo_quick_on_the_cluster_gives_the_local_trajectories(tmp_path, cluster):
    common = ["demo", "--quick", "--no-progress", "--every", "2", "--check-shortlist", "3"]
    assert main(common + ["--out", str(tmp_path / "local")]) == 0
    assert main(common + ["--out", str(tmp_path / "cluster"),
                          "--scheduler", cluster.scheduler_address]) == 0
    for name in ("traj.tum", "traj_every_k.tum", "traj_feature_only.tum", "per-frame.csv"):
        assert (tmp_path / "local" / name).read_bytes() == \
            (tmp_path / "cluster" / name).read_bytes(), name
    local, remote = _arrays(tmp_path / "local" / "map.zarr"), _arrays(tmp_path / "cluster" /
                                                                       "map.zarr")
    assert all(np.array_equal(local[k], remote[k]) for k in local)


def test_a_video_cannot_go_to_the_cluster(work, cluster, tmp_path, capsys):
    import cv2

    video = tmp_path / "walk.avi"
    frames = sorted((work / "study" / "frames").glob("*.png"))[:12]
    first = cv2.imread(str(frames[0]))
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 3.0,
                             (first.shape[1], first.shape[0]))
    for f in frames:
        writer.write(cv2.imread(str(f)))
    writer.release()
    out = tmp_path / "map.zarr"
    code = main(["build", str(video), "--out", str(out), "--no-progress", "--camera",
                 str(work / "study" / "scene.yaml"), "--scheduler", cluster.scheduler_address])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 2 and "image folder" in err[-1], err   # the banner, the error
    assert not out.exists()


def test_ctrl_c_during_a_cluster_build_leaves_nothing_and_cancels_the_tasks(work, cluster,
                                                                           tmp_path):
    long = tmp_path / "long-study"                 # the tiny study walked five times over
    (long / "frames").mkdir(parents=True)
    shutil.copy(work / "study" / "scene.yaml", long / "scene.yaml")
    originals = sorted((work / "study" / "frames").glob("*.png"))
    for i in range(5 * len(originals)):
        (long / "frames" / f"{i:06d}.png").symlink_to(originals[i % len(originals)])
    out = tmp_path / "interrupted.zarr"
    proc = subprocess.Popen([sys.executable, "-m", "kfcore.cli", "build", str(long),
                             "--out", str(out), "--no-progress",
                             "--scheduler", cluster.scheduler_address],
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            cwd=Path(__file__).resolve().parents[2])
    line = proc.stderr.readline()
    assert "kf build" in line, line
    with distributed.Client(cluster.scheduler_address, timeout=10) as client:
        deadline = time.time() + 90               # Ctrl-C once the cluster works for the build
        while not any(client.processing().values()) and time.time() < deadline:
            time.sleep(0.05)
        assert any(client.processing().values()) and proc.poll() is None
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 130, err
        assert "interrupted" in err and "Traceback" not in err
        assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["long-study"]
        deadline = time.time() + 20
        while any(client.processing().values()) and time.time() < deadline:
            time.sleep(0.2)
        assert not any(client.processing().values())      # nothing runs on for nobody


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.bad_input
@pytest.mark.parametrize("command", ["build", "localize", "demo"])
def test_an_unreachable_scheduler_is_one_line_and_writes_nothing(command, work, tmp_path,
                                                                 capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    address = f"tcp://127.0.0.1:{_free_port()}"      # nobody listens there
    argv = {"build": ["build", str(work / "study"), "--out", "map.zarr"],
            "localize": ["localize", str(work / "local.zarr"), str(work / "loc"),
                         "--out", "traj.tum", "--csv", "per-frame.csv"],
            "demo": ["demo", "--quick", "--out", "demo"]}[command]
    assert main(argv + ["--no-progress", "--scheduler", address]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f"kf {command}: error: --scheduler: cannot reach the Dask "
                              f"scheduler at {address}"), err
    assert len(err) <= 2 and "Traceback" not in "".join(err)     # (kf build's banner first)
    assert not list(tmp_path.iterdir())


@pytest.mark.bad_input
@pytest.mark.parametrize("address, words", [
    ("localhost", "[tcp://]HOST:PORT"), ("tcp://host:0", "port from 1 to 65535"),
    ("http://host:8786", "schemes"), ("tcp://:8786", "[tcp://]HOST:PORT"),
])
def test_a_scheduler_that_is_no_address_is_refused_by_the_parser(address, words, work,
                                                                 tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["localize", str(work / "local.zarr"), str(work / "loc"), "--out", "t.tum",
                 "--scheduler", address]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--scheduler must" in err[0] and words in err[0], err
    assert not list(tmp_path.iterdir())
