"""The mosaic's geometry against a known ceiling canvas; the coverage of the study frames."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from kfcore.camera import Camera
from kfcore.keyframe_map import KeyframeMap
from kfcore.mapping.mosaic import (MOSAIC_BYTES_PER_PIXEL, MOSAIC_MEMORY_BUDGET, Mosaic,
                                   frame_coverage, keyframe_footprints, make_mosaic)
from kfcore.sim.synthetic import CeilingCanvas, render_ceiling_view


def test_frame_coverage(tiny_map):
    *_, kmap = tiny_map
    cov = frame_coverage(kmap, 48)
    assert cov.shape == (48,) and cov.all()
    kmap2 = KeyframeMap(camera=kmap.camera, images=kmap.images, frame_indices=kmap.frame_indices,
                        poses=kmap.poses, segments=kmap.segments, links=kmap.links, windows=[],
                        params=kmap.params, provenance=kmap.provenance)
    cov2 = frame_coverage(kmap2, 48)
    assert cov2.sum() == len(kmap)        # without windows only the keyframes themselves


# ----------------------------------------------------------------------------- mosaic
def _canvas_map():
    """Keyframes rendered from a known ceiling canvas at known poses."""
    cam = Camera.from_fov(160, 120, fov_deg=90, ceiling_height=2.0)
    canvas = CeilingCanvas.tiled("gravel", metres=14, pixels_per_metre=60)
    poses = np.array([[0.0, 0.0, 0.0], [0.8, 0.3, 0.5], [1.4, 1.0, 1.3], [0.6, 1.6, 2.5]])
    images = np.stack([render_ceiling_view(canvas, cam, p) for p in poses])
    kmap = KeyframeMap(camera=cam, images=images, frame_indices=np.arange(4) * 10, poses=poses,
                       segments=np.zeros(4, np.int32))
    return canvas, cam, kmap


def test_mosaic_places_the_ceiling_at_world_coordinates():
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


def test_the_memory_budget_is_the_size_worked_out_before_drawing():
    _, _, kmap = _canvas_map()
    mos = make_mosaic(kmap, metres_per_pixel=0.02)
    h, w = mos.shape
    needed = h * w * MOSAIC_BYTES_PER_PIXEL
    again = make_mosaic(kmap, metres_per_pixel=0.02, memory_budget=needed)   # exactly enough
    np.testing.assert_array_equal(again.image, mos.image)
    with pytest.raises(ValueError, match=f"{w} x {h} pixels") as info:
        make_mosaic(kmap, metres_per_pixel=0.02, memory_budget=needed - 1)
    assert "--scale" in str(info.value) and "--max-side" in str(info.value)


@pytest.mark.bad_input
def test_a_mosaic_over_the_budget_is_refused_before_allocating():
    import tracemalloc

    _, _, kmap = _canvas_map()
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=r"GiB of memory, over the budget of 1\.0 GiB"):
            make_mosaic(kmap, metres_per_pixel=1e-5, max_side=100_000)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < MOSAIC_MEMORY_BUDGET / 100, peak    # nothing of the refused size was allocated
