"""LocalizationState: similarity to every keyframe, and a localized run against ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.frames import FrameStore, open_source
from workbench.state import LocalizationState, MapState


def test_a_keyframes_own_frame_picks_that_keyframe(session, demo_map):
    maps = MapState(session)
    loc = LocalizationState(session, maps)
    k = 2
    loc.frame = int(demo_map.frame_indices[k])
    s = loc.similarities
    assert s.shape == (len(demo_map),)
    assert loc.best_keyframe == k and int(np.argmax(s)) == k
    assert loc.nearest_keyframe == k
    np.testing.assert_allclose(loc.pose[:2], demo_map.poses[k, :2], atol=0.02)


def test_without_a_map_nothing_is_shown(session):
    loc = LocalizationState(session, MapState())
    assert loc.similarities is None and loc.best_keyframe is None
    assert loc.run() is None and "open a map" in loc.message


def test_run_on_the_localize_run_against_ground_truth(session, demo):
    maps = MapState(session)
    info = open_source(demo.localize)
    few = FrameStore(info.frames.read, 12, label="first 12 frames of the localize run")
    loc = LocalizationState(session, maps, frames=few, groundtruth=info.groundtruth)
    loc.run(wait=True)
    t = loc.trajectory
    assert len(t) == 12 and not loc.running and loc.progress == 1.0
    assert {"true_x", "true_y", "error_m", "region"} <= set(t.columns)
    assert t["localized"].mean() >= 0.9
    err = t.loc[t["localized"], "error_m"]
    assert float(np.sqrt(np.mean(err ** 2))) < 0.10, t
    assert "RMSE" in loc.message
    # not localized frames have no pose, never a guess
    assert t.loc[~t["localized"], ["x", "y"]].isna().all().all()


def test_new_map_clears_the_trajectory(session, demo, tmp_path):
    maps = MapState(session)
    info = open_source(demo.localize)
    few = FrameStore(info.frames.read, 3)
    loc = LocalizationState(session, maps, frames=few, groundtruth=info.groundtruth)
    loc.run(wait=True)
    assert loc.trajectory is not None
    assert maps.save_as(tmp_path / "again.zarr")
    assert loc.trajectory is None and loc.similarities is not None


def test_track_toggle_runs_the_tracker_on_the_frames_in_order(session, demo, monkeypatch):
    from workbench.state import localization as module

    calls = []
    real = module.track_frames

    def spy(localizer, source, **kw):
        calls.append(kw)
        return real(localizer, source, **kw)

    monkeypatch.setattr(module, "track_frames", spy)
    maps = MapState(session)
    info = open_source(demo.localize)
    few = FrameStore(info.frames.read, 10)
    loc = LocalizationState(session, maps, frames=few, groundtruth=info.groundtruth)
    loc.track = True
    loc.run(wait=True)
    assert len(calls) == 1 and loc.message.startswith("tracked: "), loc.message
    stamps = calls[0]["timestamps"]                   # the frames table's seconds
    gt = info.groundtruth.set_index("index")["timestamp"]
    assert stamps[3] == pytest.approx(float(gt.loc[3]))
    t = loc.trajectory
    assert len(t) == 10 and set(t["status"]) <= {"localized", "ambiguous", "not_localized"}
    err = t.loc[t["localized"], "error_m"]
    assert len(err) >= 8 and float(err.max()) < 0.10, t
    loc.track = False                                 # back to each frame alone
    loc.run(wait=True)
    assert len(calls) == 1 and not loc.message.startswith("tracked")
