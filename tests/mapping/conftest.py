"""Fixtures shared by the map tests."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def tiny_map_and_runs():
    """The `tiny` preset's study and localize runs, and the map built from the study run
    (anchored at its first true pose; serial and parallel builds are identical)."""
    from kfcore import sim
    from kfcore.mapping.global_map import build_map

    study = sim.simulate("tiny", run="study")
    other = sim.simulate("tiny", run="localize")
    gt0 = study.groundtruth[["x", "y", "heading"]].to_numpy(float)[0]
    kmap = build_map(study, study.camera, workers=2, origin=gt0)
    return kmap, study, other
