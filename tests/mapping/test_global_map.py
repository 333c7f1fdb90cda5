"""Global map: SE(2) chaining, build_map against simulated ground truth, the mosaic's
geometry against a known ceiling canvas, coverage."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kfcore.camera import Camera, compose, relative
from kfcore.mapping.global_map import (Mosaic, build_map, chain_poses, frame_coverage,
                               keyframe_footprints, make_mosaic)
from kfcore.keyframe_map import KeyframeMap, MapLink
from kfcore.mapping.keyframes import Cancelled


def test_chain_poses_composes_with_the_global_heading():
    truth = np.array([[1.0, 2.0, 0.3], [2.0, 2.5, 1.2], [1.5, 3.5, 2.8], [0.5, 3.0, -2.0]])
    links = [MapLink(n, n + 1, relative(truth[n], truth[n + 1]), 20, 0.5, 100.0)
             for n in range(3)]
    poses = chain_poses(4, links, np.zeros(4, int), origin=truth[0])
    np.testing.assert_allclose(poses[:, :2], truth[:, :2], atol=1e-12)
    np.testing.assert_allclose(np.cos(poses[:, 2] - truth[:, 2]), 1.0, atol=1e-12)


def test_chain_poses_new_segment_takes_its_anchor_or_the_previous_pose():
    links = [MapLink(0, 1, np.array([1.0, 0, 0]), 10, 0.1, 5.0)]
    seg = np.array([0, 0, 1, 1])
    links.append(MapLink(2, 3, np.array([0.0, 1.0, 0]), 10, 0.1, 5.0))
    p = chain_poses(4, links, seg, origin=(0, 0, 0))
    np.testing.assert_allclose(p[2], p[1])                    # no anchor: previous pose
    np.testing.assert_allclose(p[3], compose(p[2], [0, 1, 0]))
    p = chain_poses(4, links, seg, origin=(0, 0, 0), anchors={2: np.array([5.0, 5.0, 0.0])})
    np.testing.assert_allclose(p[3], [5.0, 6.0, 0.0])


@pytest.fixture(scope="module")
def tiny_map():
    from kfcore import sim

    run = sim.simulate("tiny", run="study")
    frames = [run.render(i) for i in range(48)]
    gt = run.groundtruth[["x", "y", "heading"]].to_numpy(float)
    kmap = build_map(frames, run.camera, window=15, origin=gt[0], source_path="tiny/study",
                     command="test")
    return run, frames, gt, kmap


def test_build_map_poses_match_ground_truth(tiny_map):
    run, frames, gt, kmap = tiny_map
    assert isinstance(kmap, KeyframeMap) and len(kmap) >= 3
    kmap.validate()
    true = gt[kmap.frame_indices]
    err = np.hypot(*(kmap.poses[:, :2] - true[:, :2]).T)
    assert err.max() < 0.05, err
    dh = np.abs((kmap.poses[:, 2] - true[:, 2] + np.pi) % (2 * np.pi) - np.pi)
    assert np.degrees(dh).max() < 1.0
    # links: consecutive, with their quality, and consistent with the poses
    assert [(l.src, l.dst) for l in kmap.links] == [(n, n + 1) for n in range(len(kmap) - 1)]
    for l in kmap.links:
        assert l.n_points >= 6 and l.similarity > 0 and 0 <= l.residual_px < 3
        np.testing.assert_allclose(compose(kmap.poses[l.src], l.relative_pose)[:2],
                                   kmap.poses[l.dst][:2], atol=1e-9)
    assert kmap.params["keyframes"] == {"window": 15, "ratio": 0.5}
    assert kmap.params["match"]["feature_type"] == "orb"
    prov = kmap.provenance
    assert prov["command"] == "test" and prov["software"] == "kfmap" and prov["created"]
    assert prov["origin"] == pytest.approx(gt[0].tolist())


def test_frame_coverage(tiny_map):
    *_, kmap = tiny_map
    cov = frame_coverage(kmap, 48)
    assert cov.shape == (48,) and cov.all()
    kmap2 = KeyframeMap(camera=kmap.camera, images=kmap.images, frame_indices=kmap.frame_indices,
                        poses=kmap.poses, segments=kmap.segments, links=kmap.links, windows=[],
                        params=kmap.params, provenance=kmap.provenance)
    cov2 = frame_coverage(kmap2, 48)
    assert cov2.sum() == len(kmap)        # without windows only the keyframes themselves


def test_build_map_cancel(tiny_map):
    run, frames, *_ = tiny_map

    class Flag:
        def is_set(self):
            return True

    with pytest.raises(Cancelled):
        build_map(frames[:20], run.camera, window=5, cancel=Flag())


def test_build_map_rejects_frames_of_another_camera(tiny_map):
    run, frames, *_ = tiny_map
    small = Camera.from_fov(160, 120, ceiling_height=2.0)
    with pytest.raises(ValueError, match="320x240 but the camera is 160x120"):
        build_map(frames[:5], small, window=3)
    with pytest.raises(ValueError, match="origin"):
        build_map(frames[:5], run.camera, window=3, origin=(0, 0))


# ----------------------------------------------------------------------------- mosaic
def _canvas_map():
    """Keyframes rendered from a known ceiling canvas at known poses."""
    from kfcore.sim.synthetic import CeilingCanvas, render_ceiling_view

    cam = Camera.from_fov(160, 120, fov_deg=90, ceiling_height=2.0)
    canvas = CeilingCanvas.tiled("gravel", metres=14, pixels_per_metre=60)
    poses = np.array([[0.0, 0.0, 0.0], [0.8, 0.3, 0.5], [1.4, 1.0, 1.3], [0.6, 1.6, 2.5]])
    images = np.stack([render_ceiling_view(canvas, cam, p) for p in poses])
    kmap = KeyframeMap(camera=cam, images=images, frame_indices=np.arange(4) * 10, poses=poses,
                       segments=np.zeros(4, np.int32))
    return canvas, cam, kmap


def test_mosaic_places_the_ceiling_at_world_coordinates():
    from scipy.ndimage import map_coordinates

    canvas, cam, kmap = _canvas_map()
    mos = make_mosaic(kmap)
    assert isinstance(mos, Mosaic)
    sx, sy = cam.pixels_per_metre
    assert mos.metres_per_pixel == pytest.approx(2 / (sx + sy))
    # sample the canvas at the world point of every covered mosaic pixel
    rows, cols = np.nonzero(mos.coverage)
    xy = mos.pixel_to_world(np.column_stack([cols, rows]))
    k = canvas.pixels_per_metre
    mapx = (xy[:, 0] * k + canvas.origin_col).astype(np.float32)
    mapy = (xy[:, 1] * k + canvas.origin_row).astype(np.float32)
    truth = map_coordinates(canvas.image.astype(float), [mapy, mapx], order=1)
    got = mos.image[rows, cols].astype(float)
    inner = mos.coverage.sum() > 1000
    assert inner
    r = np.corrcoef(got, truth)[0, 1]
    assert r > 0.9, r
    assert np.abs(got - truth).mean() < 12


def test_mosaic_transform_round_trip_and_extent():
    _, _, kmap = _canvas_map()
    mos = make_mosaic(kmap, metres_per_pixel=0.02)
    xy = np.array([[0.1, 0.2], [1.3, -0.4], [mos.x_min, mos.y_max]])
    np.testing.assert_allclose(mos.pixel_to_world(mos.world_to_pixel(xy)), xy, atol=1e-12)
    np.testing.assert_allclose(mos.world_to_pixel(np.array([mos.x_min, mos.y_max])), [0, 0])
    M = mos.world_to_pixel_matrix
    np.testing.assert_allclose(M @ np.array([1.3, -0.4, 1.0]), mos.world_to_pixel(xy[1]))
    left, right, bottom, top = mos.extent
    h, w = mos.shape
    assert right - left == pytest.approx(w * 0.02) and top - bottom == pytest.approx(h * 0.02)
    # every keyframe footprint lies inside the mosaic
    fp = keyframe_footprints(kmap).reshape(-1, 2)
    assert (fp[:, 0] > left).all() and (fp[:, 0] < right).all()
    assert (fp[:, 1] > bottom).all() and (fp[:, 1] < top).all()
    # the owner of the pixel under each keyframe's centre is that keyframe or a later one
    # seeing it closer to its centre; the centre of keyframe 0 belongs to keyframe 0
    c, r = np.rint(mos.world_to_pixel(kmap.poses[0, :2])).astype(int)
    assert mos.owner[r, c] == 0


def test_mosaic_max_side_and_bad_scale():
    _, _, kmap = _canvas_map()
    mos = make_mosaic(kmap, max_side=100)
    assert max(mos.shape) <= 100
    with pytest.raises(ValueError, match="metres_per_pixel"):
        make_mosaic(kmap, metres_per_pixel=-1.0)
    with pytest.raises(ValueError, match="segments"):
        make_mosaic(kmap, segments=[3])


def test_loop_closures_undo_a_corrupted_link(tiny_map):
    """A link whose heading is 3 degrees off bends the chained map; the extra links
    between non-consecutive keyframes and the pose graph put it back."""
    from kfcore.mapping.global_map import refine_poses
    from kfcore.mapping.keyframes import extract_keyframes
    from kfcore.matching.params import MatchParams

    run, frames, gt, _ = tiny_map
    ex = extract_keyframes(frames, run.camera, window=8)
    from kfcore.mapping.global_map import links_from_extraction

    links = links_from_extraction(ex)
    assert len(links) >= 4
    bad = links[1]
    bad.relative_pose = bad.relative_pose + np.array([0.0, 0.0, np.radians(3.0)])
    chained = chain_poses(len(ex), links, ex.segments, origin=gt[0])
    true = gt[ex.frame_indices]
    err_chained = np.hypot(*(chained[:, :2] - true[:, :2]).T).max()
    assert err_chained > 0.08
    graph = refine_poses(ex.images, run.camera, MatchParams(), chained, links, ex.segments)
    assert graph.extra_links and all(l.dst > l.src + 1 for l in graph.extra_links)
    assert graph.cost_after < graph.cost_before
    err = np.hypot(*(graph.poses[:, :2] - true[:, :2]).T).max()
    assert err < 0.5 * err_chained and err < 0.05, (err_chained, err)
