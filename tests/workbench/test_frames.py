"""workbench.frames: cached random access to frames, and opening sources."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.frames import FrameStore, open_source


def test_read_caches_and_converts():
    calls = []

    def reader(i):
        calls.append(i)
        return np.full((4, 5, 3), i * 10, np.uint8)  # colour frames

    fs = FrameStore(reader, 6, label="test", cache_size=2)
    a = fs.read(2)
    assert a.shape == (4, 5) and a.dtype == np.uint8 and int(a[0, 0]) == 20
    assert fs.read(2) is a and calls == [2]          # cached
    fs.read(3), fs.read(4)                            # evicts 2 (LRU of size 2)
    fs.read(2)
    assert calls == [2, 3, 4, 2]
    assert not a.flags.writeable                      # views cannot corrupt the cache


@pytest.mark.parametrize("index", [-1, 6, 100])
def test_read_out_of_range_names_the_range(index):
    fs = FrameStore(lambda i: np.zeros((2, 2), np.uint8), 6)
    with pytest.raises(IndexError, match=r"outside 0\.\.5"):
        fs.read(index)


def test_empty_source_is_refused():
    with pytest.raises(ValueError, match="no frames"):
        FrameStore(lambda i: None, 0, label="empty folder")


def test_open_simulator_folder_gives_camera_and_ground_truth(demo):
    info = open_source(demo.study)
    assert info.camera is not None and info.camera.width == 320
    assert info.groundtruth is not None and {"x", "y", "heading", "region"} <= set(
        info.groundtruth.columns)
    assert len(info.frames) == len(info.groundtruth)
    assert info.frames.read(0).shape == (240, 320)


def test_open_missing_path():
    with pytest.raises(FileNotFoundError, match="no such file"):
        open_source("/nonexistent/frames")


def test_open_folder_without_images(tmp_path):
    (tmp_path / "readme.txt").write_text("no images here")
    with pytest.raises(ValueError):
        open_source(tmp_path)
