"""Texture anchors and offsets: exact periods, exact symmetry, identical twins."""

from __future__ import annotations

import numpy as np
import pytest

from kfcore import sim
from kfcore.sim import SceneError
from kfcore.sim.scene_model import Surface
from kfcore.sim.textures import exact_texture, surface_texture

PPM = 55.0


def test_the_mirrored_tiling_is_exactly_periodic_and_symmetric():
    s = Surface(texture="brick", tile=1.75, anchor="corner")
    # texture coordinates of pixel (0, 0) at x = -3.5 m, 0 and +3.5 m: the same image
    base = exact_texture(s, PPM, (60, 300), color=False, offset=(0.0, 0.0))
    for shift in (3.5, -3.5, 7.0):
        other = exact_texture(s, PPM, (60, 300), color=False, offset=(shift, 0.0))
        assert np.abs(other - base).max() < 1e-3
    # half a period on is the mirror image, not the same image
    half = exact_texture(s, PPM, (60, 300), color=False, offset=(1.75, 0.0))
    assert np.abs(half - base).mean() > 5
    # symmetric about every tile edge: x -> -x (a row sampled at -x.. equals the flipped row)
    n = 200
    left = exact_texture(s, PPM, (1, n), color=False, offset=(-(n - 1) / PPM, 0.0))
    right = exact_texture(s, PPM, (1, n), color=False, offset=(0.0, 0.0))
    assert np.abs(left[:, ::-1] - right).max() < 1e-3


def test_offset_shifts_the_texture():
    a = Surface(texture="gravel", tile=2.0, offset=(0.4, -0.2))
    b = Surface(texture="gravel", tile=2.0, anchor="corner")
    ta = exact_texture(a, PPM, (50, 70), color=True, offset=(1.0, 1.0))
    tb = exact_texture(b, PPM, (50, 70), color=True, offset=(0.6, 1.2))
    assert ta.shape == (50, 70, 3) and np.abs(ta - tb).max() < 1e-3
    # a surface with an offset goes the exact way even when anchored to the world
    assert np.array_equal(surface_texture(a, PPM, (50, 70), color=True, offset=(1.0, 1.0)), ta)


def test_contrast_and_tint_of_exact_textures():
    flat = exact_texture(Surface(texture="coins", contrast=0.0, tint=(0.5, 0.5, 0.5),
                                 anchor="corner"), PPM, (20, 20), color=False)
    assert np.ptp(flat) < 1e-3 and 20 < flat.mean() < 100
    full = exact_texture(Surface(texture="coins", anchor="corner"), PPM, (80, 80), color=False)
    faint = exact_texture(Surface(texture="coins", contrast=0.1, anchor="corner"), PPM, (80, 80),
                          color=False)
    assert faint.std() == pytest.approx(0.1 * full.std(), rel=1e-3)


def test_centre_anchor_makes_a_space_symmetric_under_a_half_turn(scene_data):
    """Atlas pixels of a ceiling anchored at its centre, turned 180 deg about it, are the same."""
    scene_data["spaces"][0]["ceiling"] = {"texture": "brick", "anchor": "centre"}
    scene_data["spaces"][0]["ceiling_objects"] = []
    scene = sim.load_scene(scene_data)
    r = sim.Renderer(scene, sim.make_camera(scene, (320, 240)))
    centre = r.atlas.ceiling_pixel((8.0, 6.0))  # the hall's centre: whole or half pixels

    def around(image, k=150):
        sl = []
        for v in centre[::-1]:
            lo = int(np.floor(v + 1e-9))
            assert abs(v - lo) < 1e-6 or abs(v - lo - 0.5) < 1e-6
            sl.append(slice(lo - k, lo + k + 1) if abs(v - lo) < 1e-6 else slice(lo - k + 1, lo + k + 1))
        return image[tuple(sl)].astype(int)

    patch = around(r.atlas.image)
    assert patch.std() > 10 and np.abs(patch - patch[::-1, ::-1]).max() <= 1
    # a world-anchored texture is symmetric only about its own tile corners (8 m, 6 m is one of
    # the 2 m tiles', not of 1.5 m tiles)
    scene_data["spaces"][0]["ceiling"] = {"texture": "brick", "tile": 1.5}
    wp = around(sim.Renderer(sim.load_scene(scene_data), r.camera).atlas.image)
    assert np.abs(wp - wp[::-1, ::-1]).mean() > 5


def test_corner_anchor_walls_start_their_texture_at_the_wall_start(scene_data):
    scene_data["spaces"][0]["walls"] = {"texture": "coffee", "anchor": "corner"}
    scene = sim.load_scene(scene_data)
    r = sim.Renderer(scene, sim.make_camera(scene, (320, 240)))
    strips = [st for key, st in r.atlas.strips.items() if key[:2] == ("wall", 0)]
    a, b = strips[0], strips[2]  # the south and north walls of the 16 m hall, both 16 m long
    h = int(2.6 * r.ppm)
    pa = r.atlas.image[a.row0:a.row0 + h, a.col0:a.col0 + 400].astype(int)
    pb = r.atlas.image[b.row0:b.row0 + h, b.col0:b.col0 + 400].astype(int)
    assert np.abs(pa - pb).max() <= 1


@pytest.mark.bad_input
@pytest.mark.parametrize("surface,expected", [
    ({"texture": "brick", "anchor": "middle"}, "spaces[0].ceiling.anchor: unknown texture anchor "
                                               "'middle'; known: world, corner, centre"),
    ({"texture": "brick", "offset": [1.0]}, "spaces[0].ceiling.offset: expected 2 numbers, got 1"),
    ({"texture": "brick", "offset": "left"}, "spaces[0].ceiling.offset: expected a list"),
])
def test_bad_anchors_and_offsets(scene_data, surface, expected):
    scene_data["spaces"][0]["ceiling"] = surface
    with pytest.raises(SceneError) as exc:
        sim.load_scene(scene_data)
    assert expected in str(exc.value) and "\n" not in str(exc.value)
