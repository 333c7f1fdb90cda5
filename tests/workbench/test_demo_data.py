"""The built-in demo: built once into the cache, reused, never half-made."""

from __future__ import annotations

import pandas as pd
import pytest

from kfcore import load_map
from workbench import demo_data
from workbench.demo_data import cache_root, demo_folder, ensure_demo


def test_demo_is_complete(demo):
    assert (demo.study / "frames").is_dir() and (demo.study / "scene.yaml").is_file()
    assert demo.localize is not None and (demo.localize / "frames.csv").is_file()
    kmap = load_map(demo.map_path)
    assert len(kmap) >= 2
    # the map's provenance names the frames where they are now (not a build folder)
    assert kmap.provenance["source_path"] == str((demo.study / "frames").resolve())
    # the first keyframe sits at the true start pose of the study run
    gt = pd.read_csv(demo.study / "frames.csv")
    assert kmap.poses[0, 0] == pytest.approx(gt["x"].iloc[0])
    assert kmap.poses[0, 1] == pytest.approx(gt["y"].iloc[0])


def test_second_call_reuses_the_cache(demo):
    cache = demo.root.parent
    stamp = (demo.root / "demo.json").stat().st_mtime_ns
    again = ensure_demo("tiny", cache=cache, progress=lambda *a: None)
    assert again.root == demo.root
    assert (again.root / "demo.json").stat().st_mtime_ns == stamp


def test_unknown_preset():
    with pytest.raises(ValueError, match="unknown demo preset"):
        ensure_demo("castle")


def test_cache_root_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("KFMAP_CACHE", str(tmp_path))
    assert cache_root() == tmp_path
    assert demo_folder("tiny").parent == tmp_path


def test_interrupted_build_leaves_nothing(monkeypatch, tmp_path):
    def boom(*a, **k):
        (a[0] / "study").mkdir()
        raise KeyboardInterrupt

    monkeypatch.setattr(demo_data, "_build", boom)
    with pytest.raises(KeyboardInterrupt):
        ensure_demo("tiny", cache=tmp_path)
    assert [p.name for p in tmp_path.iterdir() if not p.name.endswith(".lock")] == []
