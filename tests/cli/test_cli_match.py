"""`kf match` and `kf pairs` end to end (in-process, through kfcore.cli.main)."""

import json
import re

import cv2
import numpy as np
import pytest
import yaml

from kfcore.cli import main
from kfcore.sim.synthetic import make_pair


@pytest.fixture(scope="module")
def pair_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("frames")
    pair = make_pair("gravel", angle_deg=12.0, shift_px=(30.0, -15.0))
    cv2.imwrite(str(folder / "a.png"), pair.frame_a)
    cv2.imwrite(str(folder / "b.png"), pair.frame_b)
    other = make_pair("coffee", angle_deg=0.0, shift_px=(0.0, 0.0))
    cv2.imwrite(str(folder / "c.png"), other.frame_a)
    (folder / "camera.yaml").write_text(yaml.safe_dump(pair.camera.to_dict()))
    return folder, pair


def test_match_prints_every_figure(pair_files, capsys):
    folder, pair = pair_files
    assert main(["match", str(folder / "a.png"), str(folder / "b.png")]) == 0
    out = capsys.readouterr().out
    for key in ("S    =", "N_k  =", "r    =", "dH   =", "dt   = (", " m ", "reason: -"):
        assert key in out, key
    dh = float(re.search(r"dH   = (-?[\d.]+) deg", out).group(1))
    du, dv = (float(v) for v in re.search(r"dt   = \((-?[\d.]+), (-?[\d.]+)\) px", out).groups())
    assert abs(dh - 12.0) < 0.5 and abs(du - 30.0) < 1.0 and abs(dv + 15.0) < 1.0
    assert str(folder / "camera.yaml") in out


def test_match_json_and_report(pair_files, capsys, tmp_path, artifacts_dir):
    folder, pair = pair_files
    report = artifacts_dir / "kf_match_report.png"
    assert main(["match", str(folder / "a.png"), str(folder / "b.png"), "--json",
                 "--report", str(report)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert abs(data["dH_deg"] - 12.0) < 0.5 and data["similarity"] > 0
    img = cv2.imread(str(report))
    assert img is not None and img.shape[0] > 400 and img.std() > 10
    assert not list(artifacts_dir.glob(".kf_match_report.png.tmp-*"))


def test_pairs_table_ranks_the_true_pair_first(pair_files, capsys):
    folder, _ = pair_files
    assert main(["pairs", str(folder), "--quiet"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].split()[:3] == ["A", "B", "S"]
    assert lines[2].split()[:2] == ["a.png", "b.png"]
    assert len(lines) == 2 + 3


def test_pairs_on_the_real_folder(real_pairs_dir, capsys):
    assert main(["pairs", str(real_pairs_dir), "--quiet", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["camera"].startswith("built-in camera of the real ceiling_pairs photographs")
    assert len(data["pairs"]) == 15
    best = max(data["pairs"], key=lambda p: p["similarity"])
    assert {best["a"], best["b"]} == {"pg1.png", "pg2.png"}


@pytest.mark.parametrize("argv, words", [
    (["match", "missing_a.png", "missing_b.png"], "image not found"),
    (["pairs", "no_such_folder"], "folder not found"),
    (["match", "A", "B", "--radius", "x"], "--radius must be an integer"),
])
def test_bad_input_exits_2_with_a_message(argv, words, capsys, tmp_path):
    assert main(argv) == 2
    assert words in capsys.readouterr().err


def test_bad_camera_and_sizes(pair_files, tmp_path, capsys):
    folder, _ = pair_files
    bad_cam = tmp_path / "cam.yaml"
    bad_cam.write_text("fx: 1\n")
    assert main(["match", str(folder / "a.png"), str(folder / "b.png"), "--camera",
                 str(bad_cam)]) == 2
    assert "missing" in capsys.readouterr().err
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.zeros((50, 60), np.uint8))
    assert main(["match", str(folder / "a.png"), str(small)]) == 2
    assert "frame B is 60 x 50 pixels" in capsys.readouterr().err
    junk = tmp_path / "junk.png"
    junk.write_text("nope")
    assert main(["match", str(junk), str(folder / "b.png")]) == 2
    assert "cannot read" in capsys.readouterr().err
    one = tmp_path / "one"
    one.mkdir()
    cv2.imwrite(str(one / "x.png"), np.zeros((50, 60), np.uint8))
    assert main(["pairs", str(one)]) == 2
    assert "need at least 2" in capsys.readouterr().err
