"""The real-data helpers: where ``../shared`` is looked for, and its camera."""

from __future__ import annotations

from pathlib import Path

from kfcore.io import CEILING_FRAMES, ceiling_pairs_camera, default_ceiling_pairs_dir

REPO = Path(__file__).resolve().parents[2]


def test_default_folder_is_beside_the_project():
    # the project folder's sibling shared/, whatever subpackage the helper lives in
    assert default_ceiling_pairs_dir() == REPO.parent / "shared" / "data" / "real" / "ceiling_pairs"


def test_default_folder_holds_the_real_frames(real_pairs_dir):
    assert default_ceiling_pairs_dir().resolve() == real_pairs_dir.resolve()
    for name in CEILING_FRAMES:
        assert (default_ceiling_pairs_dir() / f"{name}.png").is_file()


def test_camera_of_the_real_frames():
    cam = ceiling_pairs_camera()
    assert (cam.width, cam.height) == (1288, 964)
    assert cam.ceiling_height == 2.8
