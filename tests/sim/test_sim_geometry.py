"""The renderer's geometry against the paper's equations (4) and (7), to 0.5 px.

Eq. (4): a ceiling point ``(X, Y)`` seen from heading ``H`` and camera
translation ``(T_x, T_y)`` (``camera frame = R(H) world + T``, the paper's
``R(H) = [[cos H, sin H], [-sin H, cos H]]``) at height ``T_z`` above the camera
images at ``x = f / (dx T_z) (X cos H + Y sin H + T_x)``,
``y = f / (dy T_z) (-X sin H + Y cos H + T_y)`` (offsets from the principal point).

Eq. (7): a wall point does not follow that motion: its denominator is its own
height above the camera, not ``T_z``. For the front wall (the wall plane
perpendicular to the heading, at forward distance ``D``) the paper's eq. (7)
reads, in this project's axes (pixel ``u`` = forward, ``v`` = left,
kfcore/camera.py): ``x = f/dx * D / (Z - z_cam)`` and
``y = f/dy * (lateral offset) / (Z - z_cam)`` -- the forward coordinate is
fixed by the wall and the height varies along the wall's image, which is why
vertical edges become radial lines through the principal point.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kfcore.sim import Renderer, load_scene, make_camera
from kfcore.sim.render import HIT_CEILING, HIT_FURNITURE, HIT_WALL
from sim_scenes import hall_data


def eq4(X, Y, H, position, tz, camera):
    """The paper's eq. (4) with T = -R(H) @ position, returned as pixels (u, v)."""
    x0, y0 = position
    tx = -(x0 * math.cos(H) + y0 * math.sin(H))
    ty = -(-x0 * math.sin(H) + y0 * math.cos(H))
    x = camera.fx / tz * (X * math.cos(H) + Y * math.sin(H) + tx)
    y = camera.fy / tz * (-X * math.sin(H) + Y * math.cos(H) + ty)
    return camera.cx + x, camera.cy + y


def eq7_front_wall(distance, lateral, height_above_camera, camera):
    """Eq. (7) for the front wall, in this project's axes (module docstring)."""
    return (camera.cx + camera.fx * distance / height_above_camera,
            camera.cy + camera.fy * lateral / height_above_camera)


def _flat_scene(scene_data, *, lamp_at=(8.0, 6.0)):
    d = scene_data
    d["spaces"][0]["ceiling"] = {"texture": "gravel", "contrast": 0.0, "tint": 1.0}
    d["spaces"][0]["walls"] = {"texture": "gravel", "contrast": 0.0, "tint": 0.3}
    d["spaces"][0]["ceiling_objects"] = [{"model": "square_lamp", "at": list(lamp_at), "angle_deg": 30}]
    return load_scene(d)


_CACHE = {}


@pytest.fixture(autouse=True, scope="module")
def _hall():
    """A hall with a flat bright ceiling, dark flat walls and one lamp, rendered at 4x atlas
    resolution so the nearest-label lookup at the wall line is exact to 0.15 px."""
    scene = _flat_scene(hall_data())
    _CACHE["hall"] = Renderer(scene, make_camera(scene), pixels_per_metre=220)
    yield
    _CACHE.clear()


poses = st.tuples(st.floats(4.0, 12.0), st.floats(4.0, 8.0), st.floats(-math.pi, math.pi))


@settings(max_examples=40, deadline=None)
@given(pose=poses, u=st.floats(5, 314), v=st.floats(5, 234))
def test_ceiling_rays_land_where_eq4_says(pose, u, v):
    """Cast a ray from any pixel: its ceiling hit, put through eq. (4), gives the pixel back."""
    r = _CACHE["hall"]
    res = r.cast(pose, [[u, v]])
    assert res.kind[0] == HIT_CEILING
    X, Y, Z = res.points[0]
    assert Z == pytest.approx(2.6)
    pu, pv = eq4(X, Y, pose[2], pose[:2], 2.45, r.camera)
    assert abs(pu - u) < 0.5 and abs(pv - v) < 0.5
    assert abs(pu - u) < 1e-6 and abs(pv - v) < 1e-6  # exact, in fact


def test_rendered_lamp_centre_is_at_eq4_pixel():
    """A lamp's centroid in the rendered image is eq. (4)'s pixel of its centre."""
    r = _CACHE["hall"]
    for pose in [(7.3, 5.6, 0.4), (8.6, 6.3, -2.0), (7.9, 6.2, 1.3)]:
        img = r.render(pose).astype(float)
        mask = img > 200  # the flat ceiling is ~ the gravel mean, the lamp panel ~250
        vv, uu = np.nonzero(mask)
        assert len(uu) > 100
        frame = img < 100  # dark frame of the lamp: include its pixels too, symmetric
        vv2, uu2 = np.nonzero(mask | frame)
        cu, cv = uu2.mean(), vv2.mean()
        pu, pv = eq4(8.0, 6.0, pose[2], pose[:2], 2.45, r.camera)
        assert abs(cu - pu) < 0.5 and abs(cv - pv) < 0.5, (cu, cv, pu, pv)


def _front_wall_pose(distance):
    # the hall's east wall is x = 16 (the side corridor's doorway is at y in [5.5, 6.5]);
    # stand at y = 3 facing east so the image centre row looks at plain wall.
    return (16.0 - distance, 3.0, 0.0)


@pytest.mark.parametrize("distance", [1.0, 1.6, 2.2])
def test_front_wall_rays_land_where_eq7_says(distance):
    """Eq. (7) pixels of front-wall points cast back onto exactly those points."""
    r = _CACHE["hall"]
    pose = _front_wall_pose(distance)
    pts, pix = [], []
    for lateral in (-0.8, -0.2, 0.0, 0.5, 1.0):
        for z in (0.6, 1.2, 2.0, 2.5):
            h_above = z - 0.15
            u, v = eq7_front_wall(distance, lateral, h_above, r.camera)
            if 0 <= u < 320 and 0 <= v < 240:
                pts.append((16.0, pose[1] + lateral, z))
                pix.append((u, v))
    assert len(pix) >= 5
    res = r.cast(pose, pix)
    assert np.all(res.kind == HIT_WALL)
    assert np.allclose(res.points, pts, atol=1e-6)
    # and the camera's own projection of those wall points gives the eq. (7) pixels
    assert np.allclose(r.project(np.array(pts), pose), pix, atol=1e-6)


@pytest.mark.parametrize("distance", [1.0, 1.6, 2.2])
def test_rendered_wall_ceiling_edge_is_at_eq7_pixel(distance):
    """Along the centre row the flat bright ceiling turns into the dark front wall at
    eq. (7)'s pixel of the wall's top edge (Z = ceiling height), within 0.5 px."""
    r = _CACHE["hall"]
    pose = _front_wall_pose(distance)
    img = r.render(pose).astype(float)
    pu, pv = eq7_front_wall(distance, 0.0, 2.6 - 0.15, r.camera)
    for row in (int(round(r.camera.cy)) - 40, int(round(r.camera.cy)), int(round(r.camera.cy)) + 40):
        line = img[row]
        level = (line[int(pu) - 8] + line[min(319, int(pu) + 8)]) / 2
        wall = np.flatnonzero(line < level)
        first_wall = wall[wall > pu - 10][0]
        # the step lies between the last ceiling pixel centre and the first wall pixel centre
        assert first_wall - 1 <= pu + 0.5 and first_wall >= pu - 0.5, (first_wall, pu)


def test_vertical_edges_are_radial_lines_through_the_principal_point():
    """A wall corner (vertical edge) images on a line through (cx, cy) (eq. 7's structure)."""
    r = _CACHE["hall"]
    pose = (14.5, 1.4, 0.3)
    zs = np.linspace(0.5, 2.5, 6)
    pix = r.project(np.column_stack([np.full(6, 16.0), np.zeros(6), zs]), pose)
    ok = np.isfinite(pix[:, 0])
    d = pix[ok] - r.camera.principal_point
    ang = np.arctan2(d[:, 1], d[:, 0])
    assert np.ptp(ang) < 1e-9
    res = r.cast(pose, pix[ok])
    assert np.allclose(res.points[:, 2], zs[ok], atol=1e-6)


def test_furniture_hides_the_ceiling_behind_it(scene_data):
    """A tall cupboard between the camera and a ceiling point is what the ray hits."""
    scene_data["spaces"][0]["furniture"] = [
        {"kind": "cupboard", "box": [9.0, 5.0, 9.5, 7.0], "height": 2.0, "surface": "camera"}]
    scene_data["runs"]["study"]["path"] = [{"goto": [6.0, 8.0]}]
    scene = load_scene(scene_data)
    r = Renderer(scene, make_camera(scene))
    pose = (8.0, 6.0, 0.0)
    # pixel looking forward at 1.3 m horizontal per 1.45 m height: hits the face x = 9 at z < 2
    u = r.camera.cx + r.camera.fx * (1.0 / 1.0)
    res = r.cast(pose, [[u, r.camera.cy]])
    assert res.kind[0] == HIT_FURNITURE
    assert res.points[0][0] == pytest.approx(9.0)
    assert res.points[0][2] == pytest.approx(0.15 + 1.0)
    img = r.render(pose)
    clear = Renderer(load_scene({**scene_data, "spaces": [
        {**scene_data["spaces"][0], "furniture": []}, scene_data["spaces"][1]]}), make_camera(scene))
    assert not np.array_equal(img, clear.render(pose))


def test_tilted_camera_casts_and_projects_consistently(scene_data):
    """With a small tilt the ceiling map is no longer eq. (4)'s affine one, but cast and
    project stay exact inverses, and the render follows the tilted rays."""
    scene_data["camera"].update(tilt_deg=4.0, tilt_azimuth_deg=30.0)
    scene = load_scene(scene_data)
    r = Renderer(scene, make_camera(scene))
    pose = (8.0, 6.0, 0.7)
    grid = np.stack(np.meshgrid(np.linspace(0, 319, 9), np.linspace(0, 239, 7)), -1).reshape(-1, 2)
    res = r.cast(pose, grid)
    assert np.all(res.kind == HIT_CEILING)
    assert np.allclose(r.project(res.points, pose), grid, atol=1e-6)
    # the principal point no longer looks straight up: it sees the ceiling ~ T_z tan(4 deg) away
    centre = r.cast(pose, [[r.camera.cx, r.camera.cy]]).points[0]
    assert math.hypot(centre[0] - 8.0, centre[1] - 6.0) == pytest.approx(2.45 * math.tan(math.radians(4)))
    flat = Renderer(load_scene({**scene_data, "camera": {"height": 0.15, "fov_deg": 100}}),
                    make_camera(scene))
    assert np.mean(np.abs(r.render(pose).astype(float) - flat.render(pose))) > 5


def test_a_space_with_its_own_ceiling_height(scene_data):
    """Through the doorway the camera sees the side corridor's ceiling at its own height."""
    scene_data["spaces"][1]["ceiling_height"] = 3.2
    scene = load_scene(scene_data)
    r = Renderer(scene, make_camera(scene))
    pose = (15.2, 6.0, 0.0)  # 0.8 m in front of the 1 m wide, 2 m high doorway
    # a ray forward-up at 1 m forward per 1 m height passes the doorway at z = 0.95 < 2 m
    res = r.cast(pose, [[r.camera.cx + r.camera.fx * 1.0, r.camera.cy]])
    assert res.kind[0] == HIT_CEILING and res.space[0] == 1
    assert res.points[0][2] == pytest.approx(3.2)
    assert res.points[0][0] == pytest.approx(15.2 + 3.05)
    # the camera model keeps the site's default T_z (the documented limitation)
    assert make_camera(scene).ceiling_height == pytest.approx(2.45)
    img = r.render(pose)
    assert img.std() > 10
