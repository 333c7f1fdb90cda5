"""Fixtures shared by the map tests."""

from __future__ import annotations

import pytest

from kfcore import sim
from kfcore.mapping.build import build_map


@pytest.fixture(scope="session")
def tiny_map_and_runs():
    """The `tiny` preset's study and localize runs, and the map built from the study run
    (anchored at its first true pose; serial and parallel builds are identical)."""
    study = sim.simulate("tiny", run="study")
    other = sim.simulate("tiny", run="localize")
    gt0 = study.groundtruth[["x", "y", "heading"]].to_numpy(float)[0]
    kmap = build_map(study, study.camera, workers=2, origin=gt0)
    return kmap, study, other


@pytest.fixture(scope="session")
def tiny_map():
    """The first 48 frames of the `tiny` study run, their true poses and their map
    (W = 15, anchored at the first true pose): ``(run, frames, gt, kmap)``."""
    run = sim.simulate("tiny", run="study")
    frames = [run.render(i) for i in range(48)]
    gt = run.groundtruth[["x", "y", "heading"]].to_numpy(float)
    kmap = build_map(frames, run.camera, window=15, origin=gt[0], source_path="tiny/study",
                     command="test")
    return run, frames, gt, kmap
