"""Session and PairState: trigger parameters, assert on the state."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import kfcore
from kfcore import load_map
from workbench import state
from workbench.frames import FrameStore
from workbench.state import PairState, Session


def test_session_from_simulator_folder(session, demo):
    assert session.n_frames == len(session.frames) > 50
    assert session.camera.ceiling_height > 0
    assert session.map_path == str(demo.map_path)
    assert session.param.frame_b.bounds == (0, session.n_frames - 1)


def test_features_are_computed_once_per_feature_parameters(session):
    f1 = session.features(3)
    assert session.features(3) is f1
    # a parameter that does not change features keeps the cache ...
    assert session.set_match_param("block_shape", (12, 12))
    assert session.features(3) is f1
    # ... one that does, does not
    assert session.set_match_param("n_features", 200)
    f2 = session.features(3)
    assert f2 is not f1 and len(f2) <= 200


def test_invalid_parameter_is_a_message_and_changes_nothing(session):
    before = session.match_params
    assert not session.set_match_param("n_features", -5)
    assert "n_features" in session.message
    assert session.match_params is before
    assert not session.set_match_param("no_such_parameter", 1)
    assert "no_such_parameter" in session.message


def test_session_needs_a_camera(demo):
    fs = FrameStore(lambda i: np.zeros((240, 320), np.uint8), 3)
    with pytest.raises(ValueError, match="Camera"):
        Session(fs, None)


def test_pair_state_follows_frames_and_parameters(session):
    pair = PairState(session)
    assert pair.result is not None and pair.runs == 1
    near = pair.result.similarity
    assert near > 0 and pair.result.reason is None
    session.frame_b = 25                      # farther apart: less overlap
    assert pair.runs == 2
    far = pair.result.similarity
    assert 0 <= far < near
    session.frame_b = session.frame_a         # identical frames: the most similar
    assert pair.result.similarity > near
    assert abs(pair.summary()["dH_deg"]) < 0.5 and pair.summary()["dt_px"] < 1.0
    session.frame_b = 1
    session.set_match_param("block_shape", (8, 8))
    assert pair.runs == 5
    assert pair.result.blocks.block_shape == (8, 8)
    assert pair.result.params.block_shape == (8, 8)
    assert pair.elapsed_ms > 0


def test_pair_state_nothing_in_common_gives_zero_and_a_reason(session):
    pair = PairState(session)
    flat = np.full((240, 320), 128, np.uint8)
    s2 = Session(FrameStore(lambda i: flat if i == 0 else session.frame(0), 2), session.camera)
    p2 = PairState(s2)
    assert p2.result.similarity == 0.0 and p2.result.reason
    assert p2.message == ""
    assert p2.summary()["S"] == 0.0 and p2.summary()["reason"]
    del pair


def test_session_from_map_uses_the_maps_source_and_parameters(demo):
    s = Session.from_map(demo.map_path)
    assert s.map_path == str(demo.map_path)
    assert s.n_frames > 50           # the study frames, found from the map's provenance
    kmap = load_map(demo.map_path)
    assert s.match_params.to_dict() == kmap.params["match"]


def test_state_modules_do_not_import_panel():
    code = ("import sys, kfcore.cli, kfcore.cli.serve, workbench, "
            "workbench.state, workbench.state.match_params_mirror, "
            "workbench.frames, workbench.demo_data; "
            "assert 'panel' not in sys.modules, 'panel imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_one_cancelled():
    """The workbench's background work raises kfcore's Cancelled (one definition)."""
    from pathlib import Path

    from workbench.state import localization, maps

    assert maps.Cancelled is kfcore.Cancelled and localization.Cancelled is kfcore.Cancelled
    workbench_dir = Path(__file__).resolve().parents[2] / "workbench"
    assert not [p for p in workbench_dir.rglob("*.py") if "class Cancelled" in p.read_text()]
