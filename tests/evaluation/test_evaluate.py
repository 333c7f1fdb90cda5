"""Evaluation: TUM files, timestamp association and RMSE against evo (a test dependency
only), per-region figures, wrong-room counts, kidnap recovery, bad files."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st

from kfcore.evaluation.evaluate import associate, evaluate, evaluate_files, read_frames_csv
from kfcore.io.tum import Trajectory, quaternion_to_yaw, read_tum, write_tum, yaw_to_quaternion


def _walk(n, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 3.0
    xy = np.cumsum(rng.normal(0, 0.1, (n, 2)), axis=0)
    h = np.cumsum(rng.normal(0, 0.2, n))
    return t, np.column_stack([xy, (h + np.pi) % (2 * np.pi) - np.pi])


def test_tum_round_trip(tmp_path):
    t, p = _walk(50)
    path = write_tum(tmp_path / "a.tum", t, p)
    tr = read_tum(path)
    np.testing.assert_allclose(tr.timestamps, t, atol=1e-6)
    np.testing.assert_allclose(tr.poses[:, :2], p[:, :2], atol=1e-6)
    np.testing.assert_allclose(np.cos(tr.poses[:, 2] - p[:, 2]), 1.0, atol=1e-9)
    assert not list(tmp_path.glob(".*tmp"))


def test_yaw_quaternion_round_trip():
    yaw = np.linspace(-3.1, 3.1, 41)
    np.testing.assert_allclose(quaternion_to_yaw(yaw_to_quaternion(yaw)), yaw, atol=1e-12)


def test_tum_readable_by_evo(tmp_path):
    from evo.tools import file_interface

    t, p = _walk(20)
    write_tum(tmp_path / "a.tum", t, p)
    traj = file_interface.read_tum_trajectory_file(str(tmp_path / "a.tum"))
    np.testing.assert_allclose(traj.positions_xyz[:, :2], p[:, :2], atol=1e-6)
    np.testing.assert_allclose(traj.timestamps, t, atol=1e-6)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(0, 50, allow_nan=False), min_size=1, max_size=40, unique=True),
       st.lists(st.floats(0, 50, allow_nan=False), min_size=1, max_size=40, unique=True),
       st.sampled_from([0.01, 0.2, 1.0]))
def test_association_equals_evo(ta, tb, max_diff):
    from evo.core.sync import matching_time_indices

    ta, tb = np.sort(ta), np.sort(tb)
    ia, ib = associate(ta, tb, max_diff=max_diff)
    # evo searches the shorter trajectory in the longer one
    if len(tb) > len(ta):
        ea, eb = matching_time_indices(ta, tb, max_diff)
    else:
        eb, ea = matching_time_indices(tb, ta, max_diff)
    assert ia.tolist() == list(ea) and ib.tolist() == list(eb)


def _noisy_estimate(t, p, seed=1, drop_every=7, sigma=0.05):
    rng = np.random.default_rng(seed)
    keep = np.arange(len(t)) % drop_every != 3
    est = p.copy()
    est[:, :2] += rng.normal(0, sigma, (len(t), 2))
    est[:, 2] += rng.normal(0, 0.05, len(t))
    return t[keep] + rng.uniform(-0.004, 0.004, keep.sum()), est[keep]


def test_rmse_agrees_with_evo_ape(tmp_path):
    from evo.core import metrics, sync
    from evo.tools import file_interface

    t, p = _walk(300, seed=3)
    te, pe = _noisy_estimate(t, p)
    write_tum(tmp_path / "gt.tum", t, p)
    write_tum(tmp_path / "est.tum", te, pe)
    ev = evaluate_files(tmp_path / "est.tum", tmp_path / "gt.tum")

    ref = file_interface.read_tum_trajectory_file(str(tmp_path / "gt.tum"))
    est = file_interface.read_tum_trajectory_file(str(tmp_path / "est.tum"))
    ref, est = sync.associate_trajectories(ref, est, max_diff=0.01)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    assert ev.overall.n_localized == est.num_poses
    assert ev.rmse == pytest.approx(ape.get_statistic(metrics.StatisticsType.rmse), rel=1e-9)
    assert ev.overall.max == pytest.approx(ape.get_statistic(metrics.StatisticsType.max), rel=1e-9)
    assert ev.share_localized == pytest.approx(len(te) / len(t))


def test_rmse_agrees_with_the_evo_ape_command(tmp_path):
    import json
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).with_name("evo_ape")
    if not exe.exists():
        exe = shutil.which("evo_ape")
    if not exe:
        pytest.skip("the evo_ape command is not installed (pip install evo)")
    t, p = _walk(120, seed=5)
    te, pe = _noisy_estimate(t, p, seed=6, sigma=0.08)
    write_tum(tmp_path / "gt.tum", t, p)
    write_tum(tmp_path / "est.tum", te, pe)
    out = tmp_path / "res.zip"
    subprocess.run([str(exe), "tum", str(tmp_path / "gt.tum"), str(tmp_path / "est.tum"),
                    "--save_results", str(out), "--no_warnings"], check=True,
                   capture_output=True, timeout=120)
    import zipfile

    with zipfile.ZipFile(out) as z:
        stats = json.loads(z.read("stats.json"))
    ev = evaluate_files(tmp_path / "est.tum", tmp_path / "gt.tum")
    assert ev.rmse == pytest.approx(stats["rmse"], rel=1e-6)


def test_regions_wrong_room_and_kidnaps():
    # a corridor along x in [0, 10), y in [0, 2); a room above it, y >= 2
    t = np.arange(40, dtype=float)
    gt_p = np.column_stack([np.linspace(0.5, 9.5, 40), np.where(t < 20, 1.0, 3.0), np.zeros(40)])
    region_true = np.where(t < 20, "corridor", "room")
    kid = np.zeros(40, int)
    kid[20] = 1           # landed in the room
    kid[30] = 1           # second landing
    frames = pd.DataFrame({"index": np.arange(40), "timestamp": t, "region": region_true,
                           "kidnapped": kid})
    est_p = gt_p.copy()
    est_p[:, 0] += 0.03
    est_p[5, 1] = 2.5     # localized in the room while in the corridor: wrong room
    est_p[30, 0] += 1.0   # kidnap 2 found 1 m off: not recovered
    keep = np.ones(40, bool)
    keep[[7, 8]] = False  # not localized
    est = Trajectory(timestamps=t[keep], poses=est_p[keep])
    gt = Trajectory(timestamps=t, poses=gt_p)

    def region_of(xy):
        xy = np.asarray(xy)
        return np.where(xy[:, 1] < 2.0, "corridor", "room").astype(object)

    ev = evaluate(est, gt, frames=frames, region_of=region_of)
    assert ev.n_wrong_room == 1
    by = {r.region: r for r in ev.regions}
    assert by["corridor"].n_frames == 20 and by["corridor"].n_localized == 18
    assert by["corridor"].n_wrong_room == 1 and by["room"].n_wrong_room == 0
    assert by["room"].share_localized == 1.0
    e_room = np.full(20, 0.03)
    e_room[10] = 1.03
    assert by["room"].rmse == pytest.approx(np.sqrt(np.mean(e_room ** 2)))
    assert [k["recovered"] for k in ev.kidnaps] == [True, False]
    assert ev.kidnaps_recovered == 1
    assert "kidnaps recovered" in ev.table()


def test_carried_frames_are_not_counted():
    t = np.arange(10, dtype=float)
    gt = Trajectory(timestamps=t, poses=np.zeros((10, 3)))
    frames = pd.DataFrame({"timestamp": t, "region": ["a"] * 10,
                           "kidnapped": [0, 0, 2, 2, 1, 0, 0, 0, 0, 0]})
    est = Trajectory(timestamps=t[[0, 1, 4, 5]], poses=np.zeros((4, 3)))
    ev = evaluate(est, gt, frames=frames)
    assert ev.n_gt == 8 and ev.overall.n_localized == 4
    assert ev.share_localized == pytest.approx(0.5)


@pytest.mark.bad_input
def test_bad_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        read_tum(tmp_path / "nope.tum")
    (tmp_path / "short.tum").write_text("# c\n0 1 2 3\n")
    with pytest.raises(ValueError, match=r"short.tum:2: .*8 numbers"):
        read_tum(tmp_path / "short.tum")
    (tmp_path / "nan.tum").write_text("0 1 2 0 0 0 0 1\n1 nan 2 0 0 0 0 1\n")
    with pytest.raises(ValueError, match=r"nan.tum:2: non-finite"):
        read_tum(tmp_path / "nan.tum")
    (tmp_path / "empty.tum").write_text("# nothing\n")
    with pytest.raises(ValueError, match="empty"):
        read_tum(tmp_path / "empty.tum")
    (tmp_path / "f.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="timestamp"):
        read_frames_csv(tmp_path / "f.csv")
    with pytest.raises(ValueError, match="finite"):
        write_tum(tmp_path / "x.tum", [0.0], [[np.nan, 0, 0]])


# -- the scene.yaml beside the ground truth is read safely (issue 12, item 3) -------------------
def _alias_bomb() -> str:
    lines = ["a0: &a0 [" + ", ".join(["lol"] * 9) + "]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 9)]
    return "\n".join(lines) + "\n"


def _kf_eval(*args):
    """``kf eval ARGS`` in a child process with its memory capped (a bomb that got through
    would fail there instead of filling the machine); the timeout is a guard, not an assert."""
    import resource
    import subprocess
    import sys

    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))

    return subprocess.run([sys.executable, "-m", "kfcore.cli", "eval", *map(str, args)],
                          capture_output=True, text=True, timeout=300, preexec_fn=cap)


@pytest.mark.bad_input
@pytest.mark.parametrize("given", [False, True], ids=["beside the ground truth", "--scene"])
def test_kf_eval_refuses_an_alias_bomb_scene(tmp_path, given):
    t, poses = _walk(6)
    write_tum(tmp_path / "groundtruth.tum", t, poses)
    write_tum(tmp_path / "traj.tum", t, poses)
    scene = tmp_path / ("scene.yaml" if not given else "other.yaml")
    scene.write_text(_alias_bomb())
    args = [tmp_path / "traj.tum", tmp_path / "groundtruth.tum"]
    r = _kf_eval(*args, *(["--scene", scene] if given else []))
    assert r.returncode == 2, r.stderr
    assert r.stderr.splitlines() == [f"kf eval: error: {scene}:1: YAML anchors and aliases are "
                                     "not allowed here (&name, *name)"], r.stderr
    assert r.stdout == ""


@pytest.mark.bad_input
def test_kf_eval_names_a_broken_scene_once(tmp_path, capsys):
    from kfcore.cli import main

    t, poses = _walk(6)
    write_tum(tmp_path / "groundtruth.tum", t, poses)
    write_tum(tmp_path / "traj.tum", t, poses)
    (tmp_path / "scene.yaml").write_text("name: x\nspaces: [1, 2\n")
    assert main(["eval", str(tmp_path / "traj.tum"), str(tmp_path / "groundtruth.tum")]) == 2
    err = capsys.readouterr().err
    assert err.count(str(tmp_path / "scene.yaml")) == 1 and len(err.splitlines()) == 1, err
    assert f"{tmp_path / 'scene.yaml'}:3: not valid YAML" in err, err
