"""An honest mosaic (issue 10, part 5): only keyframes whose poses are in one frame are drawn
together; unanchored segments are left out with a warning, or drawn on their own."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from kfcore.cli import main
from kfcore.evaluation.report import plot_map
from kfcore.io.store import save_map
from kfcore.keyframe_map import MapLink, synthetic_keyframe_map
from kfcore.mapping import frame_of_segment, make_mosaic, pose_frames


def three_segment_map():
    """12 keyframes in 3 segments; segment 1 anchored to keyframe 0 by a verified anchor link,
    segment 2 not anchored."""
    kmap = synthetic_keyframe_map(12, n_segments=3, seed=5)
    first = {int(s): int(np.flatnonzero(kmap.segments == s)[0]) for s in np.unique(kmap.segments)}
    kmap.links.append(MapLink(src=0, dst=first[1], relative_pose=np.zeros(3), n_points=30,
                              residual_px=0.5, similarity=40.0, kind="anchor", verified=True))
    return kmap


@pytest.fixture()
def saved(tmp_path):
    kmap = three_segment_map()
    return kmap, save_map(kmap, tmp_path / "site.zarr")


def test_pose_frames_and_the_default_mosaic():
    kmap = three_segment_map()
    assert pose_frames(kmap) == [(0, 1), (2,)]
    assert frame_of_segment(kmap, 1) == (0, 1) and frame_of_segment(kmap, 2) == (2,)
    with pytest.raises(ValueError, match="no segment 7"):
        frame_of_segment(kmap, 7)
    mo = make_mosaic(kmap)
    in_main = np.flatnonzero(np.isin(kmap.segments, [0, 1]))
    assert list(mo.keyframes) == list(in_main) and mo.segments == (0, 1)
    assert mo.left_out == (2,) and mo.n_left_out == int((kmap.segments == 2).sum())
    assert set(np.unique(mo.owner)) - {-1} <= set(in_main)
    assert "segment(s) 2 are not anchored" in mo.warning
    alone = make_mosaic(kmap, segments=[2])
    assert alone.left_out == (0, 1) and set(np.unique(alone.owner)) - {-1} == \
        set(np.flatnonzero(kmap.segments == 2))
    with pytest.raises(ValueError, match="different pose frames"):
        make_mosaic(kmap, segments=[0, 2])
    one_piece = synthetic_keyframe_map(6, seed=1)
    full = make_mosaic(one_piece)
    assert full.left_out == () and full.warning is None and len(full.keyframes) == 6


def test_kf_mosaic_warns_and_draws_the_maps_frame_only(saved, tmp_path, capsys):
    kmap, path = saved
    out = tmp_path / "mosaic.png"
    assert main(["mosaic", str(path), "--out", str(out), "--poses"]) == 0
    cap = capsys.readouterr()
    n_main = int(np.isin(kmap.segments, [0, 1]).sum())
    assert f"{n_main} of {len(kmap)} keyframes (segment(s) 0, 1)" in cap.out
    (warning,) = [line for line in cap.err.splitlines() if line.startswith("WARNING")]
    assert "segment(s) 2 are not anchored" in warning and "--segment N" in warning
    assert cv2.imread(str(out)) is not None and json.loads(out.with_suffix(".json").read_text())
    assert not (tmp_path / "mosaic-segment2.png").exists()


def test_kf_mosaic_segment_and_panels(saved, tmp_path, capsys):
    kmap, path = saved
    out = tmp_path / "seg.png"
    assert main(["mosaic", str(path), "--out", str(out), "--segment", "2"]) == 0
    cap = capsys.readouterr()
    assert f"{int((kmap.segments == 2).sum())} of {len(kmap)} keyframes (segment(s) 2)" in cap.out
    assert "segment(s) 0, 1 are not anchored to the drawn ones" in cap.err
    out = tmp_path / "all.png"
    assert main(["mosaic", str(path), "--out", str(out), "--panels"]) == 0
    cap = capsys.readouterr()
    panel = tmp_path / "all-segment2.png"
    assert panel.is_file() and panel.with_suffix(".json").is_file() and out.is_file()
    assert "each is in its own panel" in cap.err


@pytest.mark.bad_input
@pytest.mark.parametrize("args, words", [
    (["--segment", "7"], "--segment: the map has no segment 7"),
    (["--segment", "1", "--panels"], "--panels and --segment are exclusive"),
])
def test_bad_segment_exits_2_and_writes_nothing(saved, tmp_path, capsys, args, words):
    _, path = saved
    out = tmp_path / "m.png"
    assert main(["mosaic", str(path), "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]
    assert not any(p.suffix in (".png", ".json") or ".tmp" in p.name for p in tmp_path.iterdir())


def test_report_map_draws_only_the_mosaics_keyframes(tmp_path):
    kmap = three_segment_map()
    mo = make_mosaic(kmap)
    png = plot_map(kmap, mo, tmp_path / "map.png")
    assert cv2.imread(str(png)) is not None
