"""The in-memory keyframe map: construction, convenience, and validate() naming every inconsistency."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from kfcore.camera import Camera, compose
from kfcore.keyframe_map import (KeyframeMap, MapLink, SimilarityWindow, make_provenance,
                                 synthetic_keyframe_map)


@pytest.fixture
def kmap() -> KeyframeMap:
    return synthetic_keyframe_map(10, n_segments=2, seed=3)


def test_synthetic_map_is_consistent(kmap):
    assert kmap.validate() is kmap
    assert len(kmap) == 10
    assert kmap.images.shape == (10, 48, 64) and kmap.images.dtype == np.uint8
    assert kmap.frame_indices.dtype == np.int64 and kmap.poses.dtype == np.float64
    assert kmap.segments.dtype == np.int32
    assert kmap.n_segments == 2
    # One window per keyframe, one link per consecutive pair inside a segment.
    assert len(kmap.windows) == 10
    assert len(kmap.links) == 10 - 2
    assert sum(w.reason == "break: S_max = 0" for w in kmap.windows) == 1
    assert kmap.windows[-1].reason == "end of video" and kmap.windows[-1].chosen_frame is None


def test_links_compose_to_the_global_poses(kmap):
    for link in kmap.links:
        np.testing.assert_allclose(compose(kmap.poses[link.src], link.relative_pose),
                                   kmap.poses[link.dst], atol=1e-12)


def test_keyframe_accessor(kmap):
    kf = kmap.keyframe(4)
    assert kf.index == 4 and kf.frame_index == int(kmap.frame_indices[4])
    np.testing.assert_array_equal(kf.image, kmap.images[4])
    np.testing.assert_array_equal(kf.pose, kmap.poses[4])
    assert kf.segment == int(kmap.segments[4])
    assert kmap.keyframe(-1).index == 9
    with pytest.raises(IndexError, match="out of range: the map has 10 keyframes"):
        kmap.keyframe(10)
    with pytest.raises(ValueError, match="integer"):
        kmap.keyframe(1.5)


def test_records_coerce_and_reject():
    link = MapLink(0, 1, [1, 2, 3], 5, 0.5, 2)
    assert link.relative_pose.dtype == np.float64 and isinstance(link.similarity, float)
    win = SimilarityWindow(0, [1, 2], [0.5, 1.0], 1.0, 2, "window end")
    assert win.frame_indices.dtype == np.int64
    assert SimilarityWindow(0, [], [], 0, None, "end of video").frame_indices.dtype == np.int64
    with pytest.raises(ValueError, match="frame_indices must be integers"):
        SimilarityWindow(0, [1.5], [1.0], 1.0, None, "x")
    with pytest.raises(ValueError, match="keyframe must be an integer"):
        SimilarityWindow(True, [1], [1.0], 1.0, None, "x")
    with pytest.raises(ValueError, match="reason must be a string"):
        SimilarityWindow(0, [1], [1.0], 1.0, None, 3)
    with pytest.raises(ValueError, match="n_points must be an integer"):
        MapLink(0, 1, [0, 0, 0], 2.5, 0.0, 0.0)
    with pytest.raises(ValueError, match="residual_px must be a number"):
        MapLink(0, 1, [0, 0, 0], 2, "big", 0.0)


def _mutations():
    """(name, mutate(kmap), expected message) for validate()."""
    def setattr_(name, value):
        def f(m):
            setattr(m, name, value(m) if callable(value) else value)
        return f

    def link(field, value):
        def f(m):
            setattr(m.links[0], field, value)
        return f

    def window(field, value):
        def f(m):
            setattr(m.windows[0], field, value)
        return f

    return [
        ("camera", setattr_("camera", {"fx": 1}), "camera must be a kfcore.camera.Camera"),
        ("images 2-D", setattr_("images", lambda m: m.images[0]), r"images must be \(K, H, W\)"),
        ("images float", setattr_("images", lambda m: m.images.astype(float)), "images must be uint8"),
        ("images empty", setattr_("images", lambda m: m.images[:0]), "no keyframes"),
        ("image size", setattr_("images", lambda m: m.images[:, :, :-1]), "keyframe image is 63 x 48 pixels but the camera is 64 x 48"),
        ("frame count", setattr_("frame_indices", lambda m: m.frame_indices[:-1]), r"frame_indices must be \(10,\)"),
        ("frame negative", setattr_("frame_indices", lambda m: m.frame_indices - 5), "non-negative"),
        ("frame order", setattr_("frame_indices", lambda m: m.frame_indices[::-1].copy()), "strictly increasing"),
        ("frame float", setattr_("frame_indices", lambda m: m.frame_indices.astype(float)), "integers"),
        ("poses shape", setattr_("poses", lambda m: m.poses[:, :2]), r"poses must be \(10, 3\)"),
        ("poses nan", setattr_("poses", lambda m: np.where(np.arange(10)[:, None] == 6, np.nan, m.poses)), "keyframe 6 are not finite"),
        ("segments start", setattr_("segments", lambda m: m.segments + 1), "segments must start at 0"),
        ("segments jump", setattr_("segments", lambda m: np.r_[0, 2 * np.ones(9)].astype(np.int32)), "grow by 0 or 1"),
        ("segments shape", setattr_("segments", lambda m: m.segments[:3]), r"segments must be \(10,\)"),
        ("link type", setattr_("links", lambda m: [(0, 1)]), r"links\[0\] is a tuple"),
        ("link range", link("dst", 10), r"links\[0\].dst = 10 is not a keyframe"),
        ("link self", lambda m: setattr(m.links[0], "dst", m.links[0].src), "joins keyframe 0 to itself"),
        ("link pose", link("relative_pose", np.array([0.0, np.nan, 0.0])), "relative_pose must be 3 finite"),
        ("link pose shape", link("relative_pose", np.zeros(2)), "relative_pose must be 3 finite"),
        ("link points", link("n_points", -1), "n_points must be >= 0"),
        ("link residual", link("residual_px", -0.1), "residual_px must be finite and >= 0"),
        ("link similarity", link("similarity", float("inf")), "similarity must be finite"),
        ("window type", setattr_("windows", lambda m: ["w"]), r"windows\[0\] is a str"),
        ("window keyframe", window("keyframe", 99), r"windows\[0\].keyframe = 99 is not a keyframe"),
        ("window lengths", window("similarity", np.zeros(3)), "frame indices but 3 similarities"),
        ("window chosen", window("chosen_frame", 10 ** 6), "is not one of the frames the window compared"),
        ("window smax", window("s_max", float("nan")), "s_max must be finite"),
        ("params nan", setattr_("params", {"ratio": float("nan")}), "params is not plain JSON"),
        ("params tuple", setattr_("params", {"size": (1, 2)}), "JSON round trip"),
        ("params object", setattr_("params", {"x": object()}), "params is not plain JSON"),
        ("provenance type", setattr_("provenance", ["a"]), "provenance must be a dict"),
    ]


@pytest.mark.parametrize("name,mutate,message", _mutations(), ids=[m[0] for m in _mutations()])
def test_validate_names_the_inconsistency(name, mutate, message):
    kmap = synthetic_keyframe_map(10, seed=1)
    mutate(kmap)
    with pytest.raises(ValueError, match=message):
        kmap.validate()


def test_link_across_a_break_is_rejected():
    kmap = synthetic_keyframe_map(6, n_segments=2, seed=5)
    boundary = int(np.argmax(np.diff(kmap.segments))) + 1
    kmap.links.append(MapLink(boundary - 1, boundary, [0.1, 0, 0], 10, 0.1, 1.0))
    with pytest.raises(ValueError, match="different segments"):
        kmap.validate()


def test_hand_built_map_validates():
    cam = Camera.from_fov(8, 6)
    kmap = KeyframeMap(camera=cam, images=np.zeros((2, 6, 8), np.uint8), frame_indices=[0, 7],
                       poses=[[0, 0, 0], [1, 0, 0]], segments=[0, 0],
                       links=[MapLink(0, 1, [1, 0, 0], 12, 0.3, 9.5)],
                       windows=[SimilarityWindow(0, np.arange(1, 9), np.linspace(9, 1, 8), 9.0, 7,
                                                 "last >= 0.5 S_max after S_max")])
    assert kmap.validate().frame_indices.dtype == np.int64
    assert kmap.segments.dtype == np.int32 and kmap.poses.dtype == np.float64


def test_make_provenance(tmp_path):
    prov = make_provenance(tmp_path / "video.mp4", source_sha256="ab" * 32, command="kf build")
    assert prov["source_path"] == str((tmp_path / "video.mp4").resolve())
    assert prov["source_sha256"] == "ab" * 32 and prov["command"] == "kf build"
    assert prov["software"] == "kfmap" and prov["software_version"]
    assert prov["created"].endswith("+00:00")  # ISO UTC
    kmap = synthetic_keyframe_map(2)
    kmap.provenance = prov
    kmap.validate()


def test_synthetic_map_arguments_are_checked():
    with pytest.raises(ValueError, match="n_keyframes"):
        synthetic_keyframe_map(0)
    with pytest.raises(ValueError, match="n_segments"):
        synthetic_keyframe_map(3, n_segments=4)


@settings(max_examples=40, deadline=None)
@given(k=st.integers(1, 30), seed=st.integers(0, 10_000), data=st.data())
def test_synthetic_maps_always_validate(k, seed, data):
    n_seg = data.draw(st.integers(1, k))
    kmap = synthetic_keyframe_map(k, n_segments=n_seg, seed=seed, window=data.draw(st.integers(2, 40)))
    kmap.validate()
    assert kmap.n_segments == n_seg
    assert len(kmap.links) == k - n_seg
    for link in kmap.links:
        np.testing.assert_allclose(compose(kmap.poses[link.src], link.relative_pose),
                                   kmap.poses[link.dst], atol=1e-9)
    # validate() does not mutate: a deep copy still compares equal.
    twin = copy.deepcopy(kmap)
    np.testing.assert_array_equal(twin.images, kmap.images)
