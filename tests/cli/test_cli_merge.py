"""``kf merge``, ``kf build --append``, ``kf build-many --merge`` end to end, and their bad inputs.

A small version of the three-robot figure (``bench/bench_merge.py`` measures the
three-robot building itself): the `tiny` building's study map, anchored at
its true first pose, and its localize run's map built at ``--origin 0,0,0``;
the merged map must put the second run's keyframes within 0.10 m of the
ground truth. Bad inputs (maps of different cameras or schema versions, the
same map twice, an unreachable scheduler) are one line on stderr, exit 2, and
nothing is written.
"""

from __future__ import annotations

import json
from pathlib import Path
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from kfcore import Camera
from kfcore.cli import main
from kfcore.io import load_map, save_map
from kfcore.keyframe_map import synthetic_keyframe_map


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The tiny study and localize runs, the study map (true origin), the localize map (0,0,0)."""
    d = tmp_path_factory.mktemp("merge")
    assert main(["simulate", "tiny", "--out", str(d / "study"), "--quiet"]) == 0
    assert main(["simulate", "tiny", "--run", "localize", "--out", str(d / "loc"),
                 "--quiet"]) == 0
    assert main(["build", str(d / "study"), "--out", str(d / "study.zarr"),
                 "--no-progress"]) == 0
    assert main(["build", str(d / "loc"), "--out", str(d / "loc.zarr"), "--origin", "0,0,0",
                 "--no-progress"]) == 0
    return d


def _truth(folder: Path) -> np.ndarray:
    return pd.read_csv(folder / "frames.csv")[["x", "y", "heading"]].to_numpy(float)


def _session_errors(kmap, session: int, truth) -> np.ndarray:
    mine = kmap.session_of_keyframe == session
    return np.hypot(*(kmap.poses[mine, :2] - truth[kmap.frame_indices[mine], :2]).T)


def _listing(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*")}


def test_kf_merge_places_the_second_map_on_the_ground_truth(runs, tmp_path, capsys):
    out = tmp_path / "m.zarr"
    assert main(["merge", str(runs / "study.zarr"), str(runs / "loc.zarr"), "--out",
                 str(out)]) == 0
    text = capsys.readouterr().out
    assert "map 1" in text and "placed on map(s) 0" in text, text
    kmap = load_map(out)
    assert kmap.n_sessions == 2
    assert _session_errors(kmap, 1, _truth(runs / "loc")).max() < 0.10
    assert _session_errors(kmap, 0, _truth(runs / "study")).max() < 0.10
    loc = load_map(runs / "loc.zarr")
    np.testing.assert_array_equal(kmap.frame_indices[kmap.session_of_keyframe == 1],
                                  loc.frame_indices)
    assert [r["session"] for r in kmap.session_info] == [0, 1]
    assert kmap.session_info[1]["provenance"]["source_path"] == loc.provenance["source_path"]
    assert kmap.provenance["command"].startswith("kf merge")


def test_kf_build_append_adds_a_session(runs, tmp_path, capsys):
    target = tmp_path / "m.zarr"
    shutil.copytree(runs / "study.zarr", target)
    assert main(["build", str(runs / "loc"), "--append", str(target), "--no-progress"]) == 0
    kmap = load_map(target)
    assert kmap.n_sessions == 2
    assert _session_errors(kmap, 1, _truth(runs / "loc")).max() < 0.10
    assert "placed on map(s) 0" in capsys.readouterr().out


def test_kf_build_many_builds_and_merges(runs, tmp_path):
    # in a process of its own, as from a shell: its worker processes are forks of it, and a
    # fork of this test process (zarr's and tqdm's threads running) is not what a user runs
    out = tmp_path / "many"
    done = subprocess.run([sys.executable, "-m", "kfcore.cli", "build-many", str(runs / "study"),
                           str(runs / "loc"), "--out", str(out), "--merge", "--workers", "2"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "placed on map(s) 0" in done.stdout
    assert sorted(p.name for p in out.iterdir()) == ["loc.zarr", "merged.zarr", "study.zarr"]
    kmap = load_map(out / "merged.zarr")
    assert kmap.n_sessions == 2
    assert _session_errors(kmap, 1, _truth(runs / "loc")).max() < 0.10
    # the same maps as kf build makes one at a time
    alone = load_map(runs / "study.zarr")
    np.testing.assert_array_equal(load_map(out / "study.zarr").poses, alone.poses)


# ----------------------------------------------------------------------------- bad inputs
def _refused(argv, tmp_path, capsys, watched) -> str:
    before = {str(w): _listing(w) for w in watched}
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert not (tmp_path / "out.zarr").exists()
    assert {str(w): _listing(w) for w in watched} == before
    return lines[0]


@pytest.mark.bad_input
def test_maps_of_different_cameras_are_refused(runs, tmp_path, capsys):
    other = synthetic_keyframe_map(8, camera=Camera.from_fov(320, 240, fov_deg=80,
                                                             ceiling_height=2.45))
    save_map(other, tmp_path / "other.zarr")
    line = _refused(["merge", str(runs / "study.zarr"), str(tmp_path / "other.zarr"), "--out",
                     str(tmp_path / "out.zarr")], tmp_path, capsys, [runs])
    assert line.startswith("kf merge: error: ") and "different cameras" in line


@pytest.mark.bad_input
def test_maps_of_different_schema_versions_are_refused(runs, tmp_path, capsys):
    old = tmp_path / "old.zarr"
    shutil.copytree(runs / "loc.zarr", old)
    shutil.rmtree(old / "keyframes" / "session")
    meta = json.loads((old / "zarr.json").read_text())
    meta["attributes"]["kfmap"]["schema_version"] = 2
    (old / "zarr.json").write_text(json.dumps(meta))
    assert load_map(old).n_sessions == 1          # an old map still reads
    line = _refused(["merge", str(runs / "study.zarr"), str(old), "--out",
                     str(tmp_path / "out.zarr")], tmp_path, capsys, [runs])
    assert "different schema versions" in line and ": 2" in line and ": 3" in line
    line = _refused(["build", str(runs / "loc"), "--append", str(old), "--out",
                     str(tmp_path / "out.zarr"), "--no-progress"], tmp_path, capsys, [runs])
    assert "different schema versions" in line


@pytest.mark.bad_input
@pytest.mark.parametrize("how", ["same path", "a copy"])
def test_the_same_map_twice_is_refused(runs, tmp_path, capsys, how):
    second = runs / "study.zarr"
    if how == "a copy":
        second = tmp_path / "copy.zarr"
        shutil.copytree(runs / "study.zarr", second)
    line = _refused(["merge", str(runs / "study.zarr"), str(second), "--out",
                     str(tmp_path / "out.zarr")], tmp_path, capsys, [runs])
    assert ("given twice" if how == "same path" else "the same map") in line


@pytest.mark.bad_input
def test_an_unreachable_scheduler_is_refused(runs, tmp_path, capsys):
    line = _refused(["merge", str(runs / "study.zarr"), str(runs / "loc.zarr"), "--out",
                     str(tmp_path / "out.zarr"), "--scheduler", "tcp://127.0.0.1:9"],
                    tmp_path, capsys, [runs])
    assert line.startswith("kf merge: error: --scheduler") and "127.0.0.1:9" in line


@pytest.mark.bad_input
def test_append_to_a_map_of_another_camera_is_refused(runs, tmp_path, capsys):
    other = synthetic_keyframe_map(8, camera=Camera.from_fov(320, 240, fov_deg=80,
                                                             ceiling_height=2.45))
    save_map(other, tmp_path / "other.zarr")
    line = _refused(["build", str(runs / "loc"), "--append", str(tmp_path / "other.zarr"),
                     "--no-progress"], tmp_path, capsys, [runs, tmp_path / "other.zarr"])
    assert "--append" in line and "camera" in line


@pytest.mark.bad_input
def test_build_without_out_or_append_is_refused(runs, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    line = _refused(["build", str(runs / "loc"), "--no-progress"], tmp_path, capsys, [runs])
    assert "--out" in line and "--append" in line
