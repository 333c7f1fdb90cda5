"""The sign conventions of kfcore.camera, proven on exact geometry."""

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kfcore.camera import (Camera, compose, motion_from_relative_pose, relative,
                           relative_pose_from_motion, rotation, wrap_angle)
from kfcore.sim.synthetic import make_pair

poses = st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(-math.pi, math.pi))


@given(poses, poses)
def test_compose_inverts_relative(a, b):
    back = compose(a, relative(a, b))
    assert np.allclose(back[:2], b[:2], atol=1e-9)
    assert abs(float(wrap_angle(back[2] - b[2]))) < 1e-9


@given(poses, poses)
def test_ceiling_points_follow_the_documented_motion(a, b):
    """q_B = R(alpha) q_A + tau for any ceiling point, with alpha, tau from the poses."""
    cam = Camera.from_fov(320, 240, ceiling_height=2.5)
    rng = np.random.default_rng(0)
    world = np.column_stack([rng.uniform(-30, 30, 20), rng.uniform(-30, 30, 20), np.full(20, 2.5)])
    qa = cam.pixels_to_metres(cam.project_world(world, a))
    qb = cam.pixels_to_metres(cam.project_world(world, b))
    alpha, tau = motion_from_relative_pose(relative(a, b))
    assert np.allclose((rotation(alpha) @ qa.T).T + tau, qb, atol=1e-8)
    rel = relative_pose_from_motion(alpha, tau)
    assert np.allclose(compose(a, rel)[:2], b[:2], atol=1e-8)


def test_forward_is_plus_u_and_left_is_plus_v():
    cam = Camera.from_fov(320, 240, ceiling_height=2.0)
    u, v = cam.project_world([[1.0, 0.0, 2.0]], (0.0, 0.0, 0.0))[0]
    assert u > cam.cx and abs(v - cam.cy) < 1e-9
    u, v = cam.project_world([[0.0, 1.0, 2.0]], (0.0, 0.0, 0.0))[0]
    assert v > cam.cy and abs(u - cam.cx) < 1e-9
    # facing +Y, the point at +Y is forward
    u, v = cam.project_world([[0.0, 1.0, 2.0]], (0.0, 0.0, math.pi / 2))[0]
    assert u > cam.cx and abs(v - cam.cy) < 1e-9


def test_eq24_reading_global_heading_matches_ground_truth():
    """Chaining relative poses reproduces a trajectory only when eq. (24) rotates
    by the global heading; the printed reading (relative heading) drifts."""
    truth = [np.array([0.0, 0.0, 0.0])]
    rng = np.random.default_rng(1)
    for _ in range(10):
        truth.append(compose(truth[-1], [rng.uniform(0.3, 1.0), rng.uniform(-0.3, 0.3),
                                         rng.uniform(-0.6, 0.6)]))
    rels = [relative(p, q) for p, q in zip(truth, truth[1:])]
    chained = [truth[0]]
    printed = [truth[0]]
    for d in rels:
        chained.append(compose(chained[-1], d))
        x, y, h = printed[-1]
        xy = rotation(d[2]) @ d[:2] + np.array([x, y])  # eq. 24 as printed
        printed.append(np.array([xy[0], xy[1], h + d[2]]))
    assert np.allclose(np.array(chained)[:, :2], np.array(truth)[:, :2], atol=1e-9)
    assert np.abs(np.array(printed)[:, :2] - np.array(truth)[:, :2]).max() > 0.5


@pytest.mark.parametrize("angle", [-25.0, 0.0, 12.0])
def test_synthetic_pair_motion_matches_warp(angle):
    """Warping A by the documented pixel motion reproduces B on the shared area."""
    pair = make_pair("brick", angle_deg=angle, shift_px=(15.0, -8.0))
    cam = pair.camera
    warped = cv2.warpAffine(pair.frame_a, pair.motion_px, (cam.width, cam.height),
                            flags=cv2.INTER_LINEAR, borderValue=0)
    cover = cv2.warpAffine(np.ones_like(pair.frame_a), pair.motion_px, (cam.width, cam.height),
                           flags=cv2.INTER_NEAREST, borderValue=0).astype(bool)
    cover = cv2.erode(cover.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    diff = np.abs(warped.astype(float) - pair.frame_b.astype(float))[cover]
    assert cover.mean() > 0.5
    assert diff.mean() < 8.0


@pytest.mark.bad_input
def test_camera_validation_names_the_field():
    with pytest.raises(ValueError, match="ceiling_height"):
        Camera(fx=100, fy=100, cx=10, cy=10, width=20, height=20, ceiling_height=0)
    with pytest.raises(ValueError, match="missing ceiling_height"):
        Camera.from_dict({"fx": 1, "fy": 1, "cx": 0, "cy": 0, "width": 2, "height": 2})


def test_scaled_camera_keeps_the_field_of_view():
    cam = Camera.from_fov(640, 480, fov_deg=100)
    half = cam.scaled(320, 240)
    assert half.fx == pytest.approx(cam.fx / 2)
    assert half.cx == pytest.approx((320 - 1) / 2)


# -- Camera.from_yaml: the one camera-file reader ---------------------------------------
GOOD_CAMERA = {"fx": 134.26, "fy": 134.5, "cx": 159.5, "cy": 119.5, "width": 320, "height": 240,
               "ceiling_height": 2.5}


def _write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


def test_from_yaml_reads_a_camera_file(tmp_path):
    import yaml

    path = _write(tmp_path / "camera.yaml", yaml.safe_dump(GOOD_CAMERA))
    assert Camera.from_yaml(path) == Camera(**GOOD_CAMERA)
    # what Camera.to_dict writes reads back exactly
    cam = Camera.from_fov(640, 480, fov_deg=90.0, ceiling_height=2.8)
    assert Camera.from_yaml(_write(tmp_path / "c2.yaml", yaml.safe_dump(cam.to_dict()))) == cam


def test_from_yaml_reads_the_camera_block_of_a_simulator_scene(tmp_path):
    import yaml

    doc = {"camera": {**GOOD_CAMERA, "camera_height": 0.3, "fov_deg": 100.0},
           "simulation": {"run": "study"}, "scene": {"name": "x"}}
    assert Camera.from_yaml(_write(tmp_path / "scene.yaml", yaml.safe_dump(doc))) == \
        Camera(**GOOD_CAMERA)


def test_from_yaml_overrides_replace_or_complete_the_file(tmp_path):
    import yaml

    partial = {k: v for k, v in GOOD_CAMERA.items() if k != "ceiling_height"}
    path = _write(tmp_path / "cam.yaml", yaml.safe_dump(partial))
    cam = Camera.from_yaml(path, overrides={"ceiling_height": 3.0, "fx": 140.0})
    assert cam.ceiling_height == 3.0 and cam.fx == 140.0 and cam.fy == GOOD_CAMERA["fy"]


def _one_line_error(path, match):
    with pytest.raises(ValueError) as info:
        Camera.from_yaml(path)
    message = str(info.value)
    assert "\n" not in message, message
    assert str(path) in message, message
    assert match in message, message
    return message


@pytest.mark.bad_input
def test_from_yaml_missing_key_is_named(tmp_path):
    import yaml

    partial = {k: v for k, v in GOOD_CAMERA.items() if k not in ("ceiling_height", "cy")}
    path = _write(tmp_path / "cam.yaml", yaml.safe_dump(partial))
    msg = _one_line_error(path, "missing cy, ceiling_height")
    assert "fx" not in msg.split("missing")[1]


@pytest.mark.bad_input
def test_from_yaml_syntax_error_is_one_line(tmp_path):
    path = _write(tmp_path / "cam.yaml", "fx: 134.26\nfy: [1, 2\ncx: 3\n")
    _one_line_error(path, "not valid YAML")


@pytest.mark.parametrize("field, value, words", [
    ("fx", "abc", "fx must be a number"),
    ("fy", "[1, 2]", "fy must be a number"),
    ("cx", "true", "cx must be a number"),
    ("width", "320.5", "width must be a whole number"),
    ("height", "", "height must be a number"),        # 'height:' alone is null
    ("ceiling_height", "-2.5", "ceiling_height must be a positive"),
    ("fx", ".nan", "fx must be a positive finite"),
])
@pytest.mark.bad_input
def test_from_yaml_bad_values_are_named(tmp_path, field, value, words):
    lines = [f"{k}: {value if k == field else v}" for k, v in GOOD_CAMERA.items()]
    path = _write(tmp_path / "cam.yaml", "\n".join(lines) + "\n")
    _one_line_error(path, words)


def test_from_yaml_accepts_numbers_pyyaml_reads_as_text(tmp_path):
    # PyYAML (YAML 1.1) reads 1.3426e2 as a float but 1e2 as a string; both mean a number
    lines = [f"{k}: {v}" for k, v in GOOD_CAMERA.items() if k != "fx"] + ["fx: 1e2"]
    path = _write(tmp_path / "cam.yaml", "\n".join(lines) + "\n")
    assert Camera.from_yaml(path).fx == 100.0


@pytest.mark.parametrize("text, words", [
    ("- 1\n- 2\n", "does not describe a camera"),
    ("", "does not describe a camera"),
    ("camera: 3\n", "does not describe a camera"),
])
@pytest.mark.bad_input
def test_from_yaml_not_a_mapping(tmp_path, text, words):
    _one_line_error(_write(tmp_path / "cam.yaml", text), words)


@pytest.mark.bad_input
def test_from_yaml_missing_or_unreadable_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such camera file") as info:
        Camera.from_yaml(tmp_path / "nope.yaml")
    assert str(tmp_path / "nope.yaml") in str(info.value)
    (tmp_path / "folder.yaml").mkdir()
    _one_line_error(tmp_path / "folder.yaml", "is a folder")
    (tmp_path / "bin.yaml").write_bytes(b"fx: \xff\xfe\n")
    _one_line_error(tmp_path / "bin.yaml", "not a UTF-8 text file")


@pytest.mark.bad_input
def test_from_yaml_syntax_error_names_file_and_line(tmp_path):
    path = _write(tmp_path / "cam.yaml", "fx: 134.26\nfy: [1, 2\ncx: 3\n")
    message = _one_line_error(path, "not valid YAML")
    assert message.startswith(f"{path}:3: "), message


# -- values no real camera has (issue 12, item 5): refused, one line, before any work ------
IMPOSSIBLE = [
    ("fx", "1e300", "fx / ceiling_height is 4e+299 pixels per ceiling metre, more than the "
                    "image width"),
    ("fx", "0", "fx must be a positive finite number"),
    ("fx", "-1", "fx must be a positive finite number"),
    ("fx", ".nan", "fx must be a positive finite number"),
    ("fy", ".inf", "fy must be a positive finite number"),
    ("fy", "0.5", "fy / ceiling_height is 0.2 pixels per ceiling metre, less than one pixel"),
    ("fy", "1000", "more than the image height (240 pixels)"),
    ("cx", "-5000", "cx is -5000, outside the image"),
    ("cy", "240", "cy is 240, outside the image"),
    ("cx", "nan", "cx must be a finite number"),
    ("width", "320.5", "width must be a whole number of pixels"),
    ("width", "1e6", "width is 1000000 pixels, more than the 32768"),
    ("height", "0", "height must be a positive integer"),
    ("ceiling_height", "0", "ceiling_height must be a positive finite number"),
    ("ceiling_height", "1e9", "ceiling_height is 1e+09 m, higher than any ceiling"),
    ("ceiling_height", "1" + "0" * 400, "ceiling_height must be a positive finite number"),
]


@pytest.mark.bad_input
@pytest.mark.parametrize("field, value, words", IMPOSSIBLE)
def test_from_yaml_refuses_impossible_values_at_their_line(tmp_path, field, value, words):
    lines = [f"{k}: {value if k == field else v}" for k, v in GOOD_CAMERA.items()]
    path = _write(tmp_path / "cam.yaml", "\n".join(lines) + "\n")
    message = _one_line_error(path, words)
    assert message.startswith(f"{path}:{list(GOOD_CAMERA).index(field) + 1}: {field}"), message


@pytest.mark.bad_input
@pytest.mark.parametrize("field, value, words", [
    ("fx", 1e300, "Camera.fx / ceiling_height"), ("fx", float("nan"), "Camera.fx must be"),
    ("fx", True, "Camera.fx must be"), ("width", True, "Camera.width must be"),
    ("width", 320.0, "Camera.width must be a positive integer"), ("cx", -5000.0, "outside the image"),
    ("ceiling_height", 1e9, "higher than any ceiling"), ("ceiling_height", 0.001, "more than the image"),
])
def test_constructor_refuses_impossible_values(field, value, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(")) as info:
        Camera(**{**GOOD_CAMERA, field: value})
    assert "\n" not in str(info.value)


@settings(max_examples=60)
@given(st.floats(1.0, 6000.0), st.floats(0.3, 50.0), st.integers(16, 4096), st.integers(16, 4096),
       st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_every_camera_accepted_has_a_metre_between_a_pixel_and_the_image(f, tz, w, h, u, v):
    """Property: the constructor accepts exactly the cameras whose ceiling metre is 1 px .. the image."""
    fits = 1.0 <= f / tz <= min(w, h)
    try:
        cam = Camera(fx=f, fy=f, cx=u * (w - 1), cy=v * (h - 1), width=w, height=h,
                     ceiling_height=tz)
    except ValueError as exc:
        assert not fits, exc
        assert "pixels per ceiling metre" in str(exc)
    else:
        assert fits
        sx, sy = cam.pixels_per_metre
        assert 1.0 <= sx <= w and 1.0 <= sy <= h


def test_the_cameras_of_the_project_are_accepted():
    from kfcore.io import ceiling_pairs_camera

    real = ceiling_pairs_camera()
    assert real.scaled(320, 240).pixels_per_metre[0] == pytest.approx(2425.8 / 2.8 / 4.025)
    for w, h in ((8, 6), (64, 48), (320, 240), (1280, 960)):
        Camera.from_fov(w, h)


@pytest.mark.bad_input
def test_from_dict_refuses_what_it_used_to_round_or_crash_on():
    base = dict(GOOD_CAMERA)
    with pytest.raises(ValueError, match="Camera.width must be a whole number of pixels, got 320.5"):
        Camera.from_dict({**base, "width": 320.5})          # was silently 320
    with pytest.raises(ValueError, match="Camera.fx must be a number, got None"):
        Camera.from_dict({**base, "fx": None})              # was a TypeError traceback
    assert Camera.from_dict({**base, "width": "320"}).width == 320


@pytest.mark.bad_input
def test_from_yaml_refuses_an_alias_bomb_and_a_huge_file(tmp_path):
    lines = ["a0: &a0 [" + ", ".join(["x"] * 9) + "]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 9)]
    bomb = _write(tmp_path / "bomb.yaml", "\n".join(lines) + "\n" +
                  "\n".join(f"{k}: {v}" for k, v in GOOD_CAMERA.items()) + "\n")
    message = _one_line_error(bomb, "aliases")
    assert message.startswith(f"{bomb}:1: "), message
    big = _write(tmp_path / "big.yaml", "\n".join(f"{k}: {v}" for k, v in GOOD_CAMERA.items())
                 + "\n" + "# padding\n" * (2 * 2**20 // 10))
    _one_line_error(big, "at most 1 MiB")


@pytest.mark.bad_input
def test_from_yaml_override_errors_carry_no_line_of_the_file(tmp_path):
    import yaml

    path = _write(tmp_path / "cam.yaml", yaml.safe_dump(GOOD_CAMERA))
    with pytest.raises(ValueError) as info:
        Camera.from_yaml(path, overrides={"ceiling_height": 0.0})
    assert str(info.value).startswith(f"{path}: ceiling_height must be"), info.value
