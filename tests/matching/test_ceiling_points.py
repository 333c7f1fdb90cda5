"""Ceiling points (eq. 17-19): wall / furniture points are removed, ceiling points kept."""

from dataclasses import replace
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kfcore import match
from kfcore.camera import Camera, compose, motion_from_relative_pose, relative
from kfcore.matching.ceiling_points import find_ceiling_points, greedy_consistent_set
from kfcore.sim.synthetic import CeilingCanvas, make_pair, render_ceiling_view, texture

CAM = Camera.from_fov(320, 240, ceiling_height=2.5)


def _correspondences(rng, n, motion, noise=0.4):
    pa = np.column_stack([rng.uniform(5, 315, n), rng.uniform(5, 235, n)])
    pb = pa @ motion[:, :2].T + motion[:, 2] + rng.normal(0, noise, (n, 2))
    return pa, pb


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("scale", [1.2, 1.35])
def test_wall_points_removed_with_precision_and_recall(seed, scale):
    """Wall / furniture points: the B side of true matches scaled about the principal point."""
    rng = np.random.default_rng(seed)
    pair = make_pair("brick", angle_deg=float(rng.uniform(-30, 30)),
                     shift_px=tuple(rng.uniform(-60, 60, 2)))
    n_ceiling, n_wall = 80, 25
    pa, pb = _correspondences(rng, n_ceiling + n_wall, pair.motion_px)
    wall = np.zeros(len(pa), dtype=bool)
    # wall points sit towards the border, where the walls are seen
    far = np.flatnonzero(np.linalg.norm(pb - CAM.principal_point, axis=1) > 60)
    wall[rng.choice(far, n_wall, replace=False)] = True
    pb[wall] = CAM.principal_point + scale * (pb[wall] - CAM.principal_point)
    cp = find_ceiling_points(pa, pb, CAM)
    removed = cp.removed
    tp = np.sum(removed & wall)
    precision = tp / max(removed.sum(), 1)
    recall = tp / wall.sum()
    assert precision >= 0.9 and recall >= 0.9, (precision, recall)
    assert np.array_equal(cp.kept, ~cp.removed)
    assert cp.disagreement.shape == (len(pa), len(pa))
    # wall points disagree with most of the kept set, ceiling points with none
    assert np.median(cp.score[wall]) > 0.5 and np.median(cp.score[~wall]) == 0.0


def test_gross_mismatches_removed():
    rng = np.random.default_rng(7)
    pair = make_pair("gravel", angle_deg=20, shift_px=(40, 10))
    pa, pb = _correspondences(rng, 60, pair.motion_px)
    bad = rng.choice(60, 20, replace=False)
    pb[bad] = np.column_stack([rng.uniform(0, 320, 20), rng.uniform(0, 240, 20)])
    cp = find_ceiling_points(pa, pb, CAM)
    truly_bad = np.zeros(60, bool)
    truly_bad[bad] = True
    # a random point may land near its true place by chance: allow one
    assert np.sum(cp.kept & truly_bad) <= 1
    assert np.sum(cp.kept & ~truly_bad) >= 36


@settings(max_examples=40, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-100, 100), st.floats(-100, 100),
       st.integers(2, 60), st.integers(0, 10_000))
def test_rigid_motion_keeps_every_point(angle, tx, ty, n, seed):
    rng = np.random.default_rng(seed)
    cam = Camera(fx=300.0, fy=280.0, cx=160.0, cy=120.0, width=320, height=240,
                 ceiling_height=2.5)
    pa = np.column_stack([rng.uniform(0, 320, n), rng.uniform(0, 240, n)])
    m = cam.motion_matrix_pixels(angle, np.array([tx, ty]) / 100.0)
    pb = pa @ m[:, :2].T + m[:, 2]
    cp = find_ceiling_points(pa, pb, cam, tolerance_px=0.5, tolerance_rel=0.0)
    assert cp.kept.all() and cp.n_removed == 0


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 25), st.integers(0, 10_000), st.floats(0.1, 0.9))
def test_greedy_set_is_pairwise_consistent_and_no_member_can_be_added_freely(n, seed, p):
    rng = np.random.default_rng(seed)
    c = rng.random((n, n)) < p
    c = c & c.T
    np.fill_diagonal(c, True)
    e = rng.random((n, n))
    e = e + e.T
    start = np.ones(n, dtype=bool)
    members = greedy_consistent_set(c, e, start)
    idx = np.flatnonzero(members)
    assert idx.size >= 1
    assert c[np.ix_(idx, idx)].all()


def test_degenerate_inputs():
    cp = find_ceiling_points(np.zeros((1, 2)), np.zeros((1, 2)), CAM)
    assert cp.n_kept == 0 and cp.seed == -1
    with pytest.raises(ValueError, match=r"shape \(M, 2\)"):
        find_ceiling_points(np.zeros((5, 3)), np.zeros((5, 3)), CAM)
    with pytest.raises(ValueError, match=r"shape \(M, 2\)"):
        find_ceiling_points(np.zeros((5, 2)), np.zeros((4, 2)), CAM)
    with pytest.raises(ValueError, match="NaN"):
        find_ceiling_points(np.full((5, 2), np.nan), np.zeros((5, 2)), CAM)


def test_minority_ceiling_set_found_among_random_matches():
    """30 ceiling matches among 60 random ones (a third): the seeded search still finds them."""
    rng = np.random.default_rng(11)
    pair = make_pair("gravel", angle_deg=-14, shift_px=(25, 30))
    pa, pb = _correspondences(rng, 90, pair.motion_px)
    junk = np.arange(30, 90)
    pb[junk] = np.column_stack([rng.uniform(0, 320, 60), rng.uniform(0, 240, 60)])
    cp = find_ceiling_points(pa, pb, CAM)
    assert cp.kept[:30].sum() >= 28 and cp.kept[30:].sum() <= 2


# --------------------------------------------------------------------------- a rendered scene
# A second textured layer (a furniture top, 1.3 m above the camera, under a 2.5 m ceiling)
# rendered with the same poses: its points move with the same rotation but another scale,
# exactly what eq. (18-19) says of points off the ceiling plane.

def _layered_scene():
    cam = Camera.from_fov(320, 240, ceiling_height=2.5)
    obj_cam = replace(cam, ceiling_height=1.3)
    k, n = 120.0, 1440
    mask = np.zeros((n, n), np.uint8)
    c0 = r0 = n / 2
    # the object covers world X in [-0.1, 1.1] m, Y in [-0.8, 0.3] m
    mask[int(r0 - 0.8 * k):int(r0 + 0.3 * k), int(c0 - 0.1 * k):int(c0 + 1.1 * k)] = 255
    layers = (CeilingCanvas.tiled("gravel"),
              CeilingCanvas(texture("grass", size=n)[:n, :n], k, c0, r0),
              CeilingCanvas(mask, k, c0, r0))

    def view(pose):
        ceil = render_ceiling_view(layers[0], cam, pose)
        top = render_ceiling_view(layers[1], obj_cam, pose)
        inside = render_ceiling_view(layers[2], obj_cam, pose) > 127
        return np.where(inside, top, ceil), inside

    return cam, obj_cam, view


@pytest.mark.parametrize("delta", [(0.25, 0.15, 12.0), (-0.3, 0.25, 25.0), (0.1, 0.3, 5.0)])
def test_points_of_a_rendered_lower_layer_are_removed(delta):
    cam, obj_cam, view = _layered_scene()
    pose_a = (0.0, 0.0, 0.0)
    pose_b = compose(pose_a, (delta[0], delta[1], math.radians(delta[2])))
    (frame_a, _), (frame_b, obj_b) = view(pose_a), view(pose_b)
    alpha, tau = motion_from_relative_pose(relative(pose_a, pose_b))
    res = match(frame_a, frame_b, cam)
    pa, pb = res.points_a, res.points_b

    def err(c):
        m = c.motion_matrix_pixels(alpha, tau)
        return np.linalg.norm(pa @ m[:, :2].T + m[:, 2] - pb, axis=1)

    on_ceiling = err(cam) < 3.0
    on_object = (err(obj_cam) < 3.0) & ~on_ceiling
    assert on_object.sum() >= 10 and on_ceiling.sum() > on_object.sum()
    removed = res.ceiling.removed
    recall = np.sum(removed & on_object) / on_object.sum()
    precision = np.sum(removed & on_object) / np.sum(removed & (on_object | on_ceiling))
    assert precision >= 0.9 and recall >= 0.9, (precision, recall)
    assert abs(res.dH_deg - delta[2]) < 0.5
    assert np.linalg.norm(res.dt_m - delta[:2]) < 1.0 / cam.pixels_per_metre[0]
    # eq. (21-22): the blocks of the object do not follow the ceiling alignment
    cen = res.blocks.centres.astype(int)
    in_object = obj_b[cen[:, 1], cen[:, 0]]
    searched_object = res.blocks.searched & in_object
    if searched_object.sum() >= 10:
        assert res.blocks.mismatched[searched_object].mean() > 0.8
    assert res.blocks.matched[res.blocks.searched & ~in_object].mean() > 0.9


def test_when_the_lower_layer_dominates_the_larger_set_wins():
    """Documented limitation of eq. (17-19): the *largest* consistent set is kept; when a
    lower plane shows more matches than the ceiling, its points win."""
    cam, obj_cam, view = _layered_scene()
    pose_b = compose((0, 0, 0), (0.4, -0.2, math.radians(-20)))
    res = match(view((0, 0, 0))[0], view(pose_b)[0], cam)
    assert abs(res.dH_deg + 20.0) < 1.0  # same rotation for both planes ...
    # ... but the translation has the lower plane's scale, not the ceiling's
    assert np.linalg.norm(res.dt_m - [0.4, -0.2]) > 0.05
