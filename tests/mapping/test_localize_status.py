"""Localization status (localized / ambiguous / not localized), its evidence and the pose covariance.

Known answers: a map holding the same keyframe image at two places 5 m apart
(two identical rooms, in miniature) makes every frame that sees that keyframe
``ambiguous``; the covariance of the rigid fit agrees with a Monte-Carlo of
the fit.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from kfcore import Camera, KeyframeMap
from kfcore.camera import compose
from kfcore.io import read_tum
from kfcore.mapping import (AMBIGUOUS, LOCALIZED, NOT_LOCALIZED, Localizer, LocalizerParams,
                            different_place, localize_frames, relative_pose_covariance)
from kfcore.matching import fit_rigid

TWIN_OFFSET = np.array([5.0, 0.0, 0.0])


def _with_twin(kmap: KeyframeMap, j: int) -> KeyframeMap:
    """The map plus a copy of keyframe ``j``'s image placed 5 m away (its own segment)."""
    pose = kmap.poses[j] + TWIN_OFFSET
    return replace(
        kmap,
        images=np.concatenate([kmap.images, kmap.images[j:j + 1]]),
        frame_indices=np.append(kmap.frame_indices, kmap.frame_indices[-1] + 1),
        poses=np.vstack([kmap.poses, pose]),
        segments=np.append(kmap.segments, kmap.segments[-1] + 1).astype(kmap.segments.dtype),
        covariances=None if kmap.covariances is None else np.concatenate(
            [kmap.covariances, kmap.covariances[j:j + 1]]),
    )


@pytest.fixture(scope="module")
def twin(tiny_map):
    run, frames, gt, kmap = tiny_map
    j = 1
    twin_map = _with_twin(kmap, j)
    twin_map.validate()
    near = int(kmap.frame_indices[j])
    return run, frames, gt, kmap, twin_map, j, near


@pytest.mark.parametrize("shortlist", [None, 8])
def test_a_frame_seeing_two_identical_places_is_ambiguous(twin, shortlist):
    run, frames, gt, kmap, twin_map, j, near = twin
    loc = Localizer(twin_map, shortlist=shortlist)
    r = loc.localize(frames[near], frame_index=near)
    assert r.status == AMBIGUOUS and not r.localized and r.pose is None
    assert {r.keyframe, r.runner_up} == {j, len(kmap)}
    assert r.similarity_ratio > 0.95 and "ambiguous" in r.reason
    # both placements are where the two copies put the frame: the truth and 5 m beside it
    places = sorted([r.guess_pose, r.runner_up_pose], key=lambda p: p[0])
    assert np.hypot(*(places[0][:2] - gt[near][:2])) < 0.05
    assert np.hypot(*(places[1][:2] - (gt[near][:2] + TWIN_OFFSET[:2]))) < 0.05


def test_without_a_twin_the_same_frame_is_localized(twin):
    run, frames, gt, kmap, twin_map, j, near = twin
    r = Localizer(kmap, shortlist=None).localize(frames[near], frame_index=near)
    assert r.status == LOCALIZED and r.localized
    assert r.similarity_ratio < 0.5
    assert np.hypot(*(r.pose[:2] - gt[near][:2])) < 0.05


def test_the_check_can_be_turned_off(twin):
    run, frames, gt, kmap, twin_map, j, near = twin
    r = Localizer(twin_map, shortlist=None, ambiguity_ratio=None).localize(frames[near])
    assert r.status == LOCALIZED and r.pose is not None and r.runner_up is None


def test_not_localized_frames_have_that_status(twin):
    run, frames, gt, kmap, twin_map, j, near = twin
    r = Localizer(kmap).localize(np.full((kmap.camera.height, kmap.camera.width), 90, np.uint8))
    assert r.status == NOT_LOCALIZED and r.guess_pose is None and r.covariance is None


def test_run_outputs_leave_ambiguous_frames_out_unless_asked(twin, tmp_path):
    run, frames, gt, kmap, twin_map, j, near = twin
    picks = list(range(0, 48, 3))
    result = localize_frames(Localizer(twin_map, shortlist=None),
                             [(i, frames[i]) for i in picks])
    status = result.status
    assert set(status) <= {LOCALIZED, AMBIGUOUS, NOT_LOCALIZED}
    n_amb = int((status == AMBIGUOUS).sum())
    assert n_amb >= 1 and result.share_ambiguous == pytest.approx(n_amb / len(picks))
    table = result.to_frame()
    assert list(table["status"]) == list(status)
    assert table.loc[table["status"] == AMBIGUOUS, "x"].isna().all()
    result.write_tum(tmp_path / "plain.tum")
    result.write_tum(tmp_path / "all.tum", emit_ambiguous=True)
    assert len(read_tum(tmp_path / "plain.tum")) == int(result.localized.sum())
    assert len(read_tum(tmp_path / "all.tum")) == int(result.localized.sum()) + n_amb
    flagged = result.to_frame(emit_ambiguous=True)
    assert flagged.loc[flagged["status"] == AMBIGUOUS, "x"].notna().all()
    # every localized frame is right (no twin frame slipped through as localized)
    for i, st, pose in zip(picks, status, result.poses):
        if st == LOCALIZED:
            assert np.hypot(*(pose[:2] - gt[i][:2])) < 0.05


def test_localized_frames_carry_a_small_positive_definite_covariance(twin):
    run, frames, gt, kmap, twin_map, j, near = twin
    r = Localizer(kmap, shortlist=None).localize(frames[near + 2])
    assert r.covariance is not None and r.covariance.shape == (3, 3)
    assert np.all(np.linalg.eigvalsh(r.covariance) > 0)
    assert np.sqrt(r.covariance[0, 0]) < 0.02 and np.degrees(np.sqrt(r.covariance[2, 2])) < 1.0


def test_different_place():
    kw = dict(separation_m=0.5, separation_deg=30.0)
    assert not different_place([0, 0, 0], [0.3, 0.3, 0.2], **kw)
    assert different_place([0, 0, 0], [0.6, 0, 0], **kw)
    assert different_place([0, 0, 0], [0, 0, np.pi], **kw)          # turned around
    assert not different_place([0, 0, np.pi - 0.1], [0, 0, -np.pi + 0.1], **kw)   # wraps


def test_covariance_matches_a_monte_carlo_of_the_fit():
    """The first-order covariance of the relative pose is the spread of refits under noise."""
    cam = Camera(fx=200.0, fy=200.0, cx=160.0, cy=120.0, width=320, height=240,
                 ceiling_height=2.5)
    rng = np.random.default_rng(3)
    pa = rng.uniform([20, 20], [300, 220], size=(25, 2))
    alpha, tau = np.radians(7.0), np.array([0.12, -0.05])
    qa = cam.pixels_to_metres(pa)
    c, s = np.cos(alpha), np.sin(alpha)
    qb = qa @ np.array([[c, -s], [s, c]]).T + tau
    pb_true = cam.metres_to_pixels(qb)
    sigma_px = 0.8
    poses = []
    for _ in range(400):
        fit = fit_rigid(pa, pb_true + rng.normal(0, sigma_px, pb_true.shape), cam)
        poses.append(fit.relative_pose)
    empirical = np.cov(np.array(poses).T)
    fit = fit_rigid(pa, pb_true + rng.normal(0, sigma_px, pb_true.shape), cam)
    fake = SimpleNamespace(fit=replace(fit, residual_px=sigma_px * np.sqrt(2)),
                           ceiling=SimpleNamespace(kept=np.ones(len(pa), bool)),
                           points_a=pa, working_camera=cam, relative_pose=fit.relative_pose)
    predicted = relative_pose_covariance(fake)
    # the residual of a 2-D point is sqrt(2) sigma per axis: the predicted spread uses the RMS
    # residual as the per-axis noise, so it is conservative by up to sqrt(2)
    ratio = np.sqrt(np.diag(predicted) / np.diag(empirical))
    assert np.all(ratio > 0.8) and np.all(ratio < 2.0), ratio


def test_localizer_params_of_the_check_are_validated():
    with pytest.raises(ValueError, match="ambiguity_ratio"):
        LocalizerParams(ambiguity_ratio=0.0)
    with pytest.raises(ValueError, match="place_separation_m"):
        LocalizerParams(place_separation_m=0)
    assert LocalizerParams(ambiguity_ratio=None).ambiguity_ratio is None
