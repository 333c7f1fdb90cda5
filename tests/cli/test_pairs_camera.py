"""`kf pairs` / `kf match` take the camera from a `camera.yaml` beside the images and say so
(issue 10, part 6); the real photographs are recognised by their bytes, never by a name."""

from __future__ import annotations

import json
import shutil

import cv2
import pytest
import yaml

from kfcore import Camera
from kfcore.cli import main
from kfcore.io.realdata import ceiling_pairs_camera, is_ceiling_pairs_photograph
from kfcore.sim.synthetic import make_pair


@pytest.fixture()
def pair_folder(tmp_path):
    pair = make_pair("gravel", angle_deg=12.0, shift_px=(30.0, -15.0))
    cv2.imwrite(str(tmp_path / "a.png"), pair.frame_a)
    cv2.imwrite(str(tmp_path / "b.png"), pair.frame_b)
    return tmp_path, pair


def _pairs_json(folder, capsys, *extra):
    assert main(["pairs", str(folder), "--quiet", "--json", *extra]) == 0
    return json.loads(capsys.readouterr().out)


def test_camera_yaml_beside_the_images_is_used_and_named(pair_folder, capsys):
    folder, pair = pair_folder
    (folder / "camera.yaml").write_text(yaml.safe_dump(pair.camera.to_dict()))
    data = _pairs_json(folder, capsys)
    assert data["camera"] == f"{folder / 'camera.yaml'} (beside the images)"
    (row,) = data["pairs"]
    assert row["similarity"] > 0 and abs(row["dH_deg"] - 12.0) < 0.5
    # its ceiling height sets the metres: twice the height, twice the translation
    far = pair.camera.to_dict() | {"ceiling_height": 2 * pair.camera.ceiling_height}
    (folder / "camera.yaml").write_text(yaml.safe_dump(far))
    (far_row,) = _pairs_json(folder, capsys)["pairs"]
    assert far_row["dt_m"] == pytest.approx([2 * v for v in row["dt_m"]], rel=1e-6)


def test_without_a_camera_file_the_assumed_camera_is_named(pair_folder, capsys):
    folder, _ = pair_folder
    data = _pairs_json(folder, capsys)
    assert data["camera"].startswith("assumed: 100 deg horizontal field of view")
    assert "camera.yaml" in data["camera"]


def test_a_folder_called_ceiling_pairs_is_not_recognised_by_its_name(pair_folder, tmp_path,
                                                                     capsys):
    folder, _ = pair_folder
    named = tmp_path / "ceiling_pairs"
    named.mkdir()
    for i, src in enumerate(("a.png", "b.png")):
        shutil.copy(folder / src, named / f"pg{i + 1}.png")
    assert _pairs_json(named, capsys)["camera"].startswith("assumed:")


def test_the_real_photographs_are_recognised_by_their_bytes(real_pairs_dir, tmp_path, capsys):
    copies = tmp_path / "anything"
    copies.mkdir()
    shutil.copy(real_pairs_dir / "pg1.png", copies / "first.png")
    shutil.copy(real_pairs_dir / "pg2.png", copies / "second.png")
    assert is_ceiling_pairs_photograph(copies / "first.png")
    data = _pairs_json(copies, capsys)
    assert data["camera"].startswith("built-in camera of the real ceiling_pairs photographs")
    (row,) = data["pairs"]
    assert row["similarity"] == pytest.approx(968.93, abs=0.01)      # README / today's figure
    # a camera.yaml beside them replaces the built-in one
    (copies / "camera.yaml").write_text(yaml.safe_dump(ceiling_pairs_camera().to_dict()))
    data = _pairs_json(copies, capsys)
    assert data["camera"].endswith("(beside the images)")
    assert data["pairs"][0]["similarity"] == pytest.approx(968.93, abs=0.01)
    # one image that is not a photograph: nothing is recognised
    cv2.imwrite(str(copies / "other.png"), cv2.imread(str(copies / "first.png"), 0)[::-1])
    (copies / "camera.yaml").unlink()
    assert _pairs_json(copies, capsys)["camera"].startswith("assumed:")


@pytest.mark.bad_input
def test_a_bad_camera_yaml_beside_the_images_is_one_line_and_exit_2(pair_folder, capsys):
    folder, pair = pair_folder
    (folder / "camera.yaml").write_text("fx: 1\n")
    assert main(["pairs", str(folder), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing" in err[0]
    wrong = Camera.from_fov(100, 80).to_dict()
    (folder / "camera.yaml").write_text(yaml.safe_dump(wrong))
    assert main(["match", str(folder / "a.png"), str(folder / "b.png")]) == 2
    assert "camera" in capsys.readouterr().err
