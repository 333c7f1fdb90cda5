"""PoseGraphParams and LocalizerParams: defaults, validation, dict round trip, and where they
are recorded (the map's params, a localization run)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from kfcore.io.store import load_map, save_map
from kfcore.mapping.baselines import FeatureOnlyLocalizer
from kfcore.mapping.build import build_map
from kfcore.mapping import Localizer, localize_frames
from kfcore.mapping.params import DEFAULT_MIN_SIMILARITY, LocalizerParams, PoseGraphParams


# ----------------------------------------------------------------------------- known answers
def test_pose_graph_defaults_are_the_former_refine_poses_defaults():
    assert PoseGraphParams().to_dict() == {
        "max_distance_m": None, "max_candidates": 6, "gate_m": 1.0, "gate_deg": 15.0,
        "min_points": 12, "min_similarity_share": 0.25, "sigma_m": 0.02, "sigma_deg": 0.5,
        # the verified closures (issue #9): uncertainty gate and confirmation
        "chi2_gate": 16.27, "min_confirmations": 1, "confirm_keyframes": 2,
        "confirm_m": 0.15, "confirm_deg": 3.0, "max_retrieved": 2}


def test_localizer_defaults_are_the_former_localizer_defaults():
    assert DEFAULT_MIN_SIMILARITY == 10.0
    assert LocalizerParams().to_dict() == {
        "min_similarity": 10.0, "shortlist": 8, "vote_features": 128, "vote_neighbours": 4,
        "vote_max_distance": 64, "skip_by_bound": True, "max_searches": 3,
        # the place check (localized / ambiguous), added with the frame status
        "ambiguity_ratio": 0.7, "place_separation_m": 0.5, "place_separation_deg": 30.0,
        # the faiss index of the votes (exactly the former brute-force votes)
        "retrieval": "flat"}


# ----------------------------------------------------------------------------- validation
POSE_GRAPH_BAD = [
    ("max_distance_m", 0.0), ("max_distance_m", -1.0), ("max_distance_m", float("inf")),
    ("max_distance_m", "1"), ("max_candidates", 0), ("max_candidates", 2.5),
    ("max_candidates", 2.0), ("max_candidates", True), ("gate_m", 0.0),
    ("gate_m", float("nan")), ("gate_deg", 0.0), ("gate_deg", 181.0), ("min_points", -1),
    ("min_points", None), ("min_similarity_share", -0.1), ("sigma_m", 0.0), ("sigma_m", -1),
    ("sigma_deg", 0.0), ("sigma_deg", None),
]

LOCALIZER_BAD = [
    ("min_similarity", -1.0), ("min_similarity", float("nan")), ("min_similarity", "10"),
    ("min_similarity", None), ("shortlist", 0), ("shortlist", -1), ("shortlist", 1.5),
    ("shortlist", True), ("vote_features", 0), ("vote_features", 2.0),
    ("vote_neighbours", 0), ("vote_neighbours", True), ("vote_max_distance", -1),
    ("vote_max_distance", 1.5), ("skip_by_bound", 1), ("skip_by_bound", None),
    ("max_searches", 0), ("max_searches", -1), ("max_searches", 1.5), ("max_searches", True),
]


@pytest.mark.parametrize("name, value", POSE_GRAPH_BAD)
def test_pose_graph_bad_value_names_the_field(name, value):
    with pytest.raises(ValueError, match=rf"^PoseGraphParams\.{name} must be"):
        PoseGraphParams(**{name: value})


@pytest.mark.parametrize("name, value", LOCALIZER_BAD)
def test_localizer_bad_value_names_the_field(name, value):
    with pytest.raises(ValueError, match=rf"^LocalizerParams\.{name} must be"):
        LocalizerParams(**{name: value})


@pytest.mark.parametrize("cls, bad", [(PoseGraphParams, POSE_GRAPH_BAD),
                                      (LocalizerParams, LOCALIZER_BAD)])
def test_messages_are_one_line(cls, bad):
    for name, value in bad:
        with pytest.raises(ValueError) as info:
            cls(**{name: value})
        assert "\n" not in str(info.value)


def test_good_edge_values_and_normalised_types():
    p = PoseGraphParams(max_distance_m=np.float32(0.5), max_candidates=np.int64(2), min_points=0,
                        min_similarity_share=0, gate_deg=180)
    assert type(p.max_distance_m) is float and p.max_distance_m == 0.5
    assert type(p.max_candidates) is int and type(p.min_similarity_share) is float
    s = LocalizerParams(min_similarity=0, shortlist=None, max_searches=None,
                        vote_max_distance=np.int32(0), skip_by_bound=np.bool_(False))
    assert type(s.min_similarity) is float and s.shortlist is None and s.max_searches is None
    assert type(s.vote_max_distance) is int and s.skip_by_bound is False


# ----------------------------------------------------------------------------- dicts, replace
@pytest.mark.parametrize("params", [
    PoseGraphParams(), PoseGraphParams(max_distance_m=0.75, max_candidates=3, gate_m=0.4,
                                       gate_deg=5.0, min_points=20, min_similarity_share=0.5,
                                       sigma_m=0.05, sigma_deg=1.5),
    LocalizerParams(), LocalizerParams(min_similarity=25.0, shortlist=None, vote_features=64,
                                       vote_neighbours=2, vote_max_distance=40,
                                       skip_by_bound=False, max_searches=None),
])
def test_dict_round_trip_through_json(params):
    data = json.loads(json.dumps(params.to_dict()))
    back = type(params).from_dict(data)
    assert back == params and back.to_dict() == params.to_dict()


@pytest.mark.parametrize("cls", [PoseGraphParams, LocalizerParams])
def test_from_dict_errors_and_defaults(cls):
    assert cls.from_dict({}) == cls()
    with pytest.raises(ValueError, match=rf"unknown {cls.__name__} field\(s\): bogus"):
        cls.from_dict({"bogus": 1})
    with pytest.raises(ValueError, match="mapping"):
        cls.from_dict([1, 2])


def test_frozen_and_replace_validates():
    p = PoseGraphParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.gate_m = 2.0
    assert p.replace(gate_m=2.0).gate_m == 2.0 and p.gate_m == 1.0
    with pytest.raises(ValueError, match="PoseGraphParams.gate_m"):
        p.replace(gate_m=-2.0)
    with pytest.raises(ValueError, match="unknown PoseGraphParams field"):
        p.replace(gate=2.0)
    s = LocalizerParams()
    assert s.replace(shortlist=None).shortlist is None
    with pytest.raises(ValueError, match="LocalizerParams.max_searches"):
        s.replace(max_searches=0)


# ----------------------------------------------------------------------------- recorded in the map
def test_build_map_records_the_default_pose_graph(tiny_map):
    *_, kmap = tiny_map
    assert kmap.params["pose_graph"] == PoseGraphParams().to_dict()
    assert "pose_graph" in kmap.provenance          # the figures of the refinement


def test_pose_graph_params_survive_save_and_load(tiny_map, tmp_path):
    run, frames, gt, kmap = tiny_map
    custom = PoseGraphParams(max_distance_m=0.6, max_candidates=2, gate_m=0.5, gate_deg=10.0,
                             min_points=10, min_similarity_share=0.3, sigma_m=0.03,
                             sigma_deg=0.7)
    built = build_map(frames, run.camera, window=15, origin=gt[0], command="test",
                      pose_graph=custom)
    assert built.params["pose_graph"] == custom.to_dict()
    save_map(built, tmp_path / "m.zarr", progress=False)
    loaded = load_map(tmp_path / "m.zarr")
    assert loaded.params == built.params
    assert PoseGraphParams.from_dict(loaded.params["pose_graph"]) == custom
    # the same keyframes; the poses refined with other settings
    np.testing.assert_array_equal(built.frame_indices, kmap.frame_indices)
    plain = build_map(frames[:20], run.camera, window=15, origin=gt[0], loop_closure=False)
    assert plain.params["pose_graph"] is None and "pose_graph" not in plain.provenance


def test_build_map_rejects_a_bad_pose_graph(tiny_map):
    run, frames, *_ = tiny_map
    with pytest.raises(ValueError, match="pose_graph must be a PoseGraphParams"):
        build_map(frames[:5], run.camera, window=3, pose_graph={"gate_m": 1.0})


# ----------------------------------------------------------------------------- the localizer
LOCALIZER_REJECTED_BEFORE = [
    ("min_similarity", float("nan")), ("min_similarity", -1.0), ("min_similarity", "10"),
    ("shortlist", 0), ("shortlist", -3), ("shortlist", 1.5), ("shortlist", True),
    ("max_searches", 0), ("max_searches", -1), ("max_searches", 1.5), ("max_searches", True),
    ("vote_features", 0), ("vote_features", True), ("vote_neighbours", 0),
    ("vote_neighbours", 2.5),
]


@pytest.mark.parametrize("name, value", LOCALIZER_REJECTED_BEFORE)
def test_localizer_rejects_what_it_rejected_before(tiny_map_and_runs, name, value):
    kmap, *_ = tiny_map_and_runs
    with pytest.raises(ValueError, match=name):
        Localizer(kmap, **{name: value})


def test_localizer_keywords_and_settings(tiny_map_and_runs):
    kmap, _study, other = tiny_map_and_runs
    frames = [(i, other.render(i)) for i in range(0, len(other), 15)]
    by_keywords = Localizer(kmap, shortlist=2, max_searches=None, min_similarity=5)
    by_settings = Localizer(kmap, settings=LocalizerParams(shortlist=2, max_searches=None,
                                                           min_similarity=5.0))
    assert by_keywords.settings == by_settings.settings
    assert by_keywords.min_similarity == 5.0 and by_keywords.max_searches is None
    assert by_keywords.shortlist == 2 and by_keywords.vote_features == 128
    a, b = localize_frames(by_keywords, frames), localize_frames(by_settings, frames)
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.similarities, b.similarities)
    # the run records the settings it was made with
    assert a.localizer_settings == by_settings.settings.to_dict()
    assert LocalizerParams.from_dict(a.localizer_settings) == by_settings.settings
    # keywords override the settings given
    mixed = Localizer(kmap, settings=LocalizerParams(shortlist=2), shortlist=None)
    assert mixed.settings.shortlist is None and mixed.shortlist is None
    # a shortlist holding every keyframe is none in effect (the settings keep what was asked)
    whole = Localizer(kmap, shortlist=len(kmap))
    assert whole.shortlist is None and whole.settings.shortlist == len(kmap)
    assert localize_frames(FeatureOnlyLocalizer(kmap), frames[:1]).localizer_settings is None


def test_localizer_argument_errors(tiny_map_and_runs):
    kmap, *_ = tiny_map_and_runs
    with pytest.raises(TypeError, match="shortlst"):
        Localizer(kmap, shortlst=3)
    with pytest.raises(ValueError, match="settings must be a LocalizerParams"):
        Localizer(kmap, settings={"shortlist": 3})
