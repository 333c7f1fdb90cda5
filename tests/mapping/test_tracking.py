"""Tracking mode of the localization (issue 13, part 3): ``track_frames`` and ``kf localize --track``.

Known answers on a small simulated building with ground truth: two identical
rooms on a corridor whose two ends differ (one frame in a room cannot tell
which room; the path out of it can), a kidnap along the corridor, and frames
of another building (the `tiny` preset, whose room looks like the twins).
The map holds the true poses of every 5th study frame, so that what is tested
is the localization, not the map building.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from kfcore import sim
from kfcore.cli import main
from kfcore.io import read_tum, save_map
from kfcore.keyframe_map import KeyframeMap
from kfcore.mapping.localize import Localizer
from kfcore.mapping.localize_run import localize_frames
from kfcore.mapping.params import TrackerParams
from kfcore.mapping.tracking import track_frames

TWIN_MINI = """\
name: twin-mini
description: Two identical 4 m x 3 m rooms on a 12 m corridor whose two ends differ.
ceiling_height: 2.6
camera: {height: 0.15, fov_deg: 100}
spaces:
  - name: roomA
    kind: room
    rect: [0.0, 2.0, 4.0, 5.0]
    ceiling: {texture: brick, tint: [1.0, 0.97, 0.92], tile: 2.0, anchor: corner}
    walls: {texture: coffee, tint: [0.92, 0.88, 0.82], tile: 1.6, anchor: corner}
    ceiling_objects:
      - {model: square_lamp, at: [1.2, 3.5]}
      - {model: square_lamp, at: [2.8, 3.5]}
      - {model: ac_outlet, at: [2.0, 4.4], angle_deg: 10}
  - name: roomB
    kind: room
    rect: [8.0, 2.0, 12.0, 5.0]
    ceiling: {texture: brick, tint: [1.0, 0.97, 0.92], tile: 2.0, anchor: corner}
    walls: {texture: coffee, tint: [0.92, 0.88, 0.82], tile: 1.6, anchor: corner}
    ceiling_objects:
      - {model: square_lamp, at: [9.2, 3.5]}
      - {model: square_lamp, at: [10.8, 3.5]}
      - {model: ac_outlet, at: [10.0, 4.4], angle_deg: 10}
  - name: corridor
    kind: corridor
    rect: [0.0, 0.0, 12.0, 2.0]
    ceiling: {texture: gravel, tint: [0.95, 0.95, 1.0], tile: 1.5}
    walls: {texture: page, tint: [0.9, 0.9, 0.85], tile: 1.2}
    ceiling_objects:
      - {model: lamp_panel, at: [1.0, 1.0], angle_deg: 90}
      - {model: smoke_detector, at: [6.0, 1.0]}
      - {model: lamp_panel, at: [11.0, 0.8], angle_deg: 30}
doorways:
  - {between: [roomA, corridor], at: [2.0, 2.0], width: 0.9, height: 2.05}
  - {between: [roomB, corridor], at: [10.0, 2.0], width: 0.9, height: 2.05}
runs:
  study:
    fps: 3
    speed: 0.3
    turn_rate_deg: 30
    start: [0.6, 1.0, 0]
    path:
      - goto: [2.0, 1.0]
      - goto: [2.0, 3.5]
      - goto: [3.3, 3.5]
      - goto: [0.7, 3.5]
      - goto: [2.0, 3.5]
      - goto: [2.0, 1.0]
      - goto: [10.0, 1.0]
      - goto: [10.0, 3.5]
      - goto: [11.3, 3.5]
      - goto: [8.7, 3.5]
      - goto: [10.0, 3.5]
      - goto: [10.0, 1.0]
      - goto: [11.4, 1.0]
  # starts in roomB (which twin? one frame cannot tell), then out to the corridor's east end
  localize:
    fps: 3
    speed: 0.3
    turn_rate_deg: 30
    start: [9.0, 3.4, 0]
    path:
      - goto: [10.8, 3.4]
      - goto: [10.0, 2.6]
      - goto: [10.0, 1.0]
      - goto: [11.2, 1.0]
  # along the corridor, lifted 4 m east
  kidnap:
    fps: 3
    speed: 0.3
    turn_rate_deg: 30
    start: [4.0, 1.0, 0]
    path:
      - goto: [6.0, 1.0]
      - kidnap: [10.2, 1.0, 0]
        carry: 1
      - goto: [11.3, 1.0]
"""


def _frames(run):
    return [(i, run.render(i)) for i in range(len(run.groundtruth))]


def _truth(run):
    return run.groundtruth[["x", "y", "heading"]].to_numpy(float)


def _errors(result, truth):
    return np.hypot(*(result.poses[:, :2] - truth[result.frame_index, :2]).T)


def twin_mini_map(folder):
    """The twin-mini scene file in ``folder``, its study run, and a map of every 5th study
    frame at its true pose."""
    scene = folder / "twin-mini.yaml"
    scene.write_text(TWIN_MINI)
    study = sim.simulate(scene, run="study")
    truth = _truth(study)
    every = np.arange(0, len(truth), 5)
    kmap = KeyframeMap(camera=study.camera, images=np.stack([study.render(int(i)) for i in every]),
                       frame_indices=every, poses=truth[every],
                       segments=np.zeros(len(every), np.int64))
    return scene, study, kmap


@pytest.fixture(scope="module")
def twin(tmp_path_factory):
    """The twin-mini scene file, its map with true keyframe poses, and its localizer."""
    scene, _, kmap = twin_mini_map(tmp_path_factory.mktemp("twin-mini"))
    return scene, kmap, Localizer(kmap)


@pytest.fixture(scope="module")
def twin_localize(twin):
    scene, kmap, loc = twin
    run = sim.simulate(scene, run="localize")
    return run, _frames(run)


def test_identical_rooms_are_told_apart_by_the_path(twin, twin_localize):
    _, _, loc = twin
    run, frames = twin_localize
    truth = _truth(run)
    in_room = run.groundtruth["region"].to_numpy() == "roomB"
    stamps = run.groundtruth["timestamp"].to_numpy()
    # the setup: alone, most frames in the room are ambiguous (it has a twin)
    single = localize_frames(loc, [f for f, r in zip(frames, in_room) if r][:30])
    assert (single.status == "ambiguous").mean() >= 0.5
    tracked = track_frames(loc, frames, timestamps=stamps)
    err = _errors(tracked, truth)
    assert tracked.localized.mean() >= 0.9
    assert not (err[tracked.localized] > 0.5).any(), err[tracked.localized].max()
    # the room's frames were decided by the path, in the right room
    decided = tracked.resolved_by_track & in_room
    assert decided.sum() >= 20
    assert (tracked.poses[decided, 0] > 6.0).all()
    assert tracked.hypotheses.max() >= 2 and tracked.hypotheses[-1] == 1
    assert tracked.tracker_settings == TrackerParams().to_dict()
    # the CSV of a tracked run has the tracking columns
    table = tracked.to_frame()
    assert {"hypotheses", "resolved_by_track", "global_search"} <= set(table.columns)
    assert table["resolved_by_track"].sum() == tracked.resolved_by_track.sum()


def test_a_kidnap_restarts_the_global_search_and_is_recovered_within_3_frames(twin):
    scene, _, loc = twin
    run = sim.simulate(scene, run="kidnap")
    truth = _truth(run)
    landing = int(np.flatnonzero(run.groundtruth["kidnapped"].to_numpy() == 1)[0])
    tracked = track_frames(loc, _frames(run), timestamps=run.groundtruth["timestamp"].to_numpy(),
                           settings=TrackerParams(global_every=None))
    searched = np.flatnonzero(tracked.global_search)
    assert searched[0] == 0                    # the start
    assert landing in searched                 # the frame no hypothesis explains
    assert not tracked.global_search[1:landing].any()
    err = _errors(tracked, truth)
    recovered = [j for j in range(landing, landing + 3) if tracked.localized[j] and err[j] <= 0.5]
    assert recovered, tracked.status[landing:landing + 3]
    assert not (err[tracked.localized] > 0.5).any()


def test_frames_of_another_building_end_not_localized(twin):
    _, _, loc = twin
    other = sim.simulate("tiny", run="localize")       # its room looks like the twins
    frames = _frames(other)
    single = localize_frames(loc, frames)
    tracked = track_frames(loc, frames)
    # alone, a share of those frames is placed (wrongly); tracked, at most 5 %
    assert single.localized.mean() > 0.05
    assert tracked.localized.mean() <= 0.05


def test_candidates_compare_only_the_given_keyframes(twin, twin_localize):
    _, kmap, loc = twin
    _, frames = twin_localize
    idx, img = frames[60]                               # in the corridor: one place
    full = loc.localize(img, frame_index=idx)
    near = loc.localize(img, frame_index=idx, candidates=[full.keyframe])
    assert list(near.compared) == [full.keyframe] and not near.fell_back
    assert near.similarity == pytest.approx(full.similarity)
    assert np.allclose(near.guess_pose, full.guess_pose)
    far = int(np.argmax(np.hypot(*(kmap.poses[:, :2] - full.guess_pose[:2]).T)))
    elsewhere = loc.localize(img, frame_index=idx, candidates=[far])
    assert set(elsewhere.compared) == {far}
    assert np.isnan(np.delete(elsewhere.similarities, far)).all()


def test_kf_localize_track_writes_the_tracked_trajectory(twin, tmp_path, capsys):
    scene, kmap, _ = twin
    save_map(kmap, tmp_path / "map.zarr")
    assert main(["simulate", str(scene), "--run", "localize", "--out", str(tmp_path / "loc"),
                 "--quiet"]) == 0
    out, csv = tmp_path / "traj.tum", tmp_path / "per-frame.csv"
    assert main(["localize", str(tmp_path / "map.zarr"), str(tmp_path / "loc"), "--out", str(out),
                 "--csv", str(csv), "--track", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "decided by the path" in printed
    table = pd.read_csv(csv)
    assert table["resolved_by_track"].sum() >= 20
    est = read_tum(out)
    truth = read_tum(tmp_path / "loc" / "groundtruth.tum")
    assert len(est) >= 0.9 * len(truth)
    at = np.searchsorted(truth.timestamps, est.timestamps)
    assert np.hypot(*(est.xy - truth.xy[at]).T).max() <= 0.5


# ----------------------------------------------------------------------------- bad input
@pytest.mark.bad_input
@pytest.mark.parametrize("field, value, words", [
    ("step_m", 0.0, "step_m"),
    ("step_deg", -5.0, "step_deg"),
    ("candidates", 0, "candidates"),
    ("candidates", 2.5, "candidates"),
    ("miss_cost", float("nan"), "miss_cost"),
    ("kidnap_rate", 0.0, "kidnap_rate"),
    ("max_hypotheses", 0, "max_hypotheses"),
    ("global_every", 0, "global_every"),
    ("backtrack", -1, "backtrack"),
])
def test_a_bad_tracker_setting_is_one_line(field, value, words):
    with pytest.raises(ValueError) as info:
        TrackerParams(**{field: value})
    message = str(info.value)
    assert words in message and "\n" not in message


@pytest.mark.bad_input
@pytest.mark.parametrize("candidates, words", [
    ([], "non-empty"),
    ([0.5], "keyframe indices"),
    ([True], "keyframe indices"),
    ([[0, 1]], "keyframe indices"),
    ([10_000], "0.."),
    ([-1], "0.."),
    ([0, 0], "repeat"),
    ("3", "keyframe indices"),
])
def test_bad_candidates_are_refused(twin, twin_localize, candidates, words):
    _, _, loc = twin
    _, frames = twin_localize
    with pytest.raises(ValueError, match=words) as info:
        loc.localize(frames[0][1], candidates=candidates)
    assert "\n" not in str(info.value)


@pytest.mark.bad_input
@pytest.mark.parametrize("case", ["not a localizer", "settings", "empty", "decreasing time",
                                  "timestamps short"])
def test_bad_tracking_calls_are_one_line(twin, twin_localize, case):
    _, _, loc = twin
    _, frames = twin_localize
    few = frames[:3]
    calls = {
        "not a localizer": lambda: track_frames(object(), few),
        "settings": lambda: track_frames(loc, few, settings={"step_m": 1.0}),
        "empty": lambda: track_frames(loc, []),
        "decreasing time": lambda: track_frames(loc, few, timestamps=lambda i: -float(i)),
        "timestamps short": lambda: track_frames(loc, few, timestamps=[0.0, 1.0]),
    }
    with pytest.raises(ValueError) as info:
        calls[case]()
    assert "\n" not in str(info.value)
