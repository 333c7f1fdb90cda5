"""Merging maps (kfcore.mapping.merge): known answers on simulated runs, the consensus rules.

The `tiny` building's study map (anchored at the true first pose) and a map of
its localize run built in a frame of its own (origin 0, 0, 0): the merge must
place the second where the ground truth says. A map of another building (the
first 150 frames of `twin-rooms`) must be left out. The consensus of
:func:`find_placement` is checked against its rules on synthetic pairs (one
pair is not enough, nor three pairs of one keyframe; two confirmed places are
ambiguous), and recovers a random transform exactly (hypothesis).
"""

from __future__ import annotations

import json
import math
import shutil

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from kfcore import sim
from kfcore.camera import Camera, compose, relative
from kfcore.io import load_map, save_map
from kfcore.mapping import merge as merge_module
from kfcore.mapping.build import build_map
from kfcore.mapping.merge import LEFT_OUT, PLACED, MergeParams, merge_maps
from kfcore.mapping.merge_candidates import (CrossPair, find_placement, histogram_distances,
                                             keyframe_histograms, placement_of_pair)

RULES = dict(min_agreeing_pairs=3, neighbour_m=3.0, confirm_m=0.15, confirm_deg=3.0,
             separation_m=0.5, separation_deg=30.0, ambiguity_ratio=0.7)


@pytest.fixture(scope="module")
def three_maps(tiny_map_and_runs):
    """(study map, localize map in its own frame, other building's map, localize truth)."""
    study_map, _study, loc = tiny_map_and_runs
    loc_map = build_map(loc, loc.camera, origin=(0.0, 0.0, 0.0), command="test")
    other = sim.simulate("twin-rooms", run="study")
    frames = [other.render(i) for i in range(150)]
    other_map = build_map(frames, other.camera, origin=(0.0, 0.0, 0.0), command="test")
    truth = loc.groundtruth[["x", "y", "heading"]].to_numpy(float)
    return study_map, loc_map, other_map, truth


@pytest.fixture(scope="module")
def merged(three_maps):
    study_map, loc_map, other_map, _truth = three_maps
    return merge_maps([study_map, loc_map, other_map], sources=["study", "localize", "other"])


def test_the_second_run_is_placed_where_the_ground_truth_says(merged, three_maps):
    study_map, loc_map, _other, truth = three_maps
    ref, loc, other = merged.placements
    assert (ref.status, loc.status) == ("reference", PLACED)
    kmap = merged.kmap
    assert len(kmap) == len(study_map) + len(loc_map)
    ses = kmap.session_of_keyframe
    assert ses.tolist() == [0] * len(study_map) + [1] * len(loc_map)
    mine = ses == 1
    np.testing.assert_array_equal(kmap.frame_indices[mine], loc_map.frame_indices)
    err = np.hypot(*(kmap.poses[mine, :2] - truth[kmap.frame_indices[mine], :2]).T)
    assert err.max() < 0.10, err
    # the reference stays where its own map had it (within the joint solve's give)
    assert np.abs(kmap.poses[0] - study_map.poses[0]).max() < 1e-6
    # the placement is the true pose of the run's first frame (its map's origin)
    t = loc.transform
    assert math.hypot(*(t[:2] - truth[0, :2])) < 0.10
    assert abs(math.degrees(math.remainder(t[2] - truth[0, 2], 2 * math.pi))) < 2.0
    assert loc.n_keyframes >= 3 and loc.n_pairs >= 3


def test_another_building_is_left_out_and_never_fused(merged, three_maps):
    _study, _loc, other_map, _truth = three_maps
    other = merged.placements[2]
    assert other.status == LEFT_OUT and "not confirmed" in other.reason
    assert 2 not in set(merged.kmap.session_of_keyframe.tolist())
    record = merged.kmap.session_info[2]
    assert record["n_keyframes"] == 0 and record["placement"]["status"] == LEFT_OUT
    assert any("map 2" in line and "left out" in line for line in merged.lines())


def test_a_placement_its_overlaps_contradict_is_refused(three_maps, monkeypatch):
    # the consensus found 1.5 m off: the keyframes it puts over the study map's match them,
    # but where the truth says, more than the pose graph's gate away from it
    study_map, loc_map, _other, _truth = three_maps
    real = merge_module.find_placement

    def shifted(*args, **kwargs):
        out = real(*args, **kwargs)
        if out.transform is not None:
            out.transform = compose(out.transform, [1.5, 0.0, 0.0])
        return out

    monkeypatch.setattr(merge_module, "find_placement", shifted)
    result = merge_maps([study_map, loc_map])
    loc = result.placements[1]
    assert loc.status == LEFT_OUT and loc.reason.startswith("contradicted"), loc.reason
    checked = [p for p in result.pairs if "overlap check" in p.note]
    assert checked and not any(p.note.endswith("agrees") for p in checked)


def test_cross_map_links_and_records(merged):
    kmap = merged.kmap
    cross = [l for l in kmap.links if kmap.session_of_keyframe[l.src]
             != kmap.session_of_keyframe[l.dst]]
    assert cross and all(l.kind == "closure" and l.note.startswith("merge:") for l in cross)
    assert sum(l.verified for l in cross) == merged.placements[1].n_pairs
    assert kmap.params["merge"] == MergeParams().to_dict()
    assert kmap.provenance["merge"]["sources"] == ["study", "localize", "other"]
    assert [r["session"] for r in kmap.session_info] == [0, 1, 2]
    json.dumps(kmap.session_info, allow_nan=False)
    assert merged.candidates and len(merged.pairs) == len(merged.candidates)


def test_the_health_of_a_merged_map_names_the_links_that_joined_a_session(merged):
    from kfcore.mapping.health import map_health

    kmap = merged.kmap
    health = map_health(kmap)
    second = [s for s in health.segments if s["segment"] != 0]
    assert health.one_piece and second and all(s["anchored"] for s in second)
    for s in second:
        other = s["anchored_to"]
        assert other is not None and kmap.segments[other] != s["segment"]
        assert s["similarity"] > 0 and s["note"].startswith("joined by")
    text = "\n".join(health.lines())
    assert "None" not in text and "S = 0.0" not in text


def test_a_merged_map_round_trips_and_an_old_store_reads_as_one_session(merged, tmp_path):
    path = save_map(merged.kmap, tmp_path / "m.zarr")
    back = load_map(path)
    np.testing.assert_array_equal(back.session_of_keyframe, merged.kmap.session_of_keyframe)
    assert back.session_info == merged.kmap.session_info
    # a schema-2 store (no keyframes/session): every keyframe in session 0
    single = merged.kmap
    single = type(single)(camera=single.camera, images=single.images[:3],
                          frame_indices=single.frame_indices[:3], poses=single.poses[:3],
                          segments=single.segments[:3])
    old = save_map(single, tmp_path / "old.zarr")
    shutil.rmtree(old / "keyframes" / "session")
    meta = json.loads((old / "zarr.json").read_text())
    meta["attributes"]["kfmap"]["schema_version"] = 2
    meta["attributes"].pop("sessions")
    (old / "zarr.json").write_text(json.dumps(meta))
    back = load_map(old)
    assert back.n_sessions == 1 and back.session_of_keyframe.tolist() == [0, 0, 0]


def test_appending_to_a_merged_map_keeps_its_sessions(merged, three_maps):
    study_map, loc_map, _other, _truth = three_maps
    again = merge_maps([merged.kmap, loc_map], sources=["merged", "localize again"])
    # the merged map brings its three sessions (0, 1 and the left-out 2): the map added is 3
    assert again.placements[1].status == PLACED
    assert sorted(set(again.kmap.session_of_keyframe.tolist())) == [0, 1, 3]


def test_bad_inputs_are_one_line_errors(three_maps):
    study_map, loc_map, _other, _truth = three_maps
    with pytest.raises(ValueError, match="at least two maps"):
        merge_maps([study_map])
    with pytest.raises(ValueError, match="same map"):
        merge_maps([study_map, study_map], sources=["a", "b"])
    wide = type(loc_map)(**{**loc_map.__dict__,
                            "camera": Camera(**{**loc_map.camera.__dict__,
                                                "fx": loc_map.camera.fx * 1.2})})
    with pytest.raises(ValueError, match="different cameras") as info:
        merge_maps([study_map, wide], sources=["a", "b"])
    assert "\n" not in str(info.value) and "fx" in str(info.value)


def test_histograms_compare_a_keyframe_with_itself_as_nearest(three_maps):
    study_map = three_maps[0]
    h = keyframe_histograms(study_map.images, 32)
    np.testing.assert_allclose(h.sum(axis=1), 1.0)
    d = histogram_distances(h, h)
    np.testing.assert_allclose(np.diag(d), 0.0, atol=1e-3)
    assert (d >= 0).all()


# ----------------------------------------------------------------------------- consensus
def _pairs(t, b_poses, *, a_keys=None, noise=None, rng=None):
    """Verified pairs consistent with transform ``t``: keyframe b_n of map 1 seen from a_n."""
    own = {}
    out = []
    for n, pb in enumerate(b_poses):
        own[(1, n)] = np.asarray(pb, float)
        pa = compose(compose(t, pb), [0.3, -0.2, 0.1])      # an a keyframe near it
        rel = relative(pa, compose(t, pb))
        if noise is not None:
            rel = rel + noise * rng.standard_normal(3)
        key_a = (0, n) if a_keys is None else a_keys[n]
        pair = CrossPair(key_a, (1, n), 50.0, 40, 0.5, rel, True, "verified")
        pair.placement = placement_of_pair(pa, pb, rel)
        out.append(pair)
    return out, (lambda key: own[key])


def test_one_pair_is_not_enough():
    t = np.array([4.0, -2.0, 0.7])
    pairs, own = _pairs(t, [[0.0, 0.0, 0.0]])
    out = find_placement(pairs, own, **RULES)
    assert out.transform is None and "not confirmed" in out.reason


def test_three_pairs_of_one_keyframe_are_not_enough():
    t = np.array([4.0, -2.0, 0.7])
    pairs, own = _pairs(t, [[0.0, 0.0, 0.0]] * 3, a_keys=[(0, 0), (0, 1), (0, 2)])
    pairs = [CrossPair(p.a, (1, 0), p.similarity, p.n_points, p.residual_px, p.relative_pose,
                       True, "verified", p.placement) for p in pairs]
    out = find_placement(pairs, own, **RULES)
    assert out.transform is None and out.n_keyframes == 1


def test_three_neighbouring_keyframes_place_and_far_ones_do_not():
    t = np.array([4.0, -2.0, 0.7])
    near, own = _pairs(t, [[0, 0, 0], [1.0, 0.2, 0.1], [2.0, -0.1, 0.3]])
    assert find_placement(near, own, **RULES).transform is not None
    far, own = _pairs(t, [[0, 0, 0], [10.0, 0, 0], [20.0, 0, 0]])
    assert find_placement(far, own, **RULES).transform is None


def test_a_disagreeing_pair_does_not_count():
    t = np.array([4.0, -2.0, 0.7])
    pairs, own = _pairs(t, [[0, 0, 0], [1.0, 0.2, 0.1], [2.0, -0.1, 0.3]])
    bad = pairs[2]
    bad.placement = compose(bad.placement, [0.5, 0.0, 0.0])     # 0.5 m off
    out = find_placement(pairs, own, **RULES)
    assert out.transform is None and out.n_keyframes == 2


def test_two_confirmed_places_are_ambiguous():
    poses = [[0, 0, 0], [1.0, 0.2, 0.1], [2.0, -0.1, 0.3]]
    here, own = _pairs(np.array([4.0, -2.0, 0.7]), poses)
    there, _ = _pairs(np.array([10.0, -2.0, 0.7]), poses, a_keys=[(0, 5), (0, 6), (0, 7)])
    out = find_placement(here + there, own, **RULES)
    assert out.transform is None and out.reason.startswith("ambiguous")
    # an alias with fewer than 0.7 of the best's keyframes does not block it
    out = find_placement(here + there[:1], own, **RULES)
    assert out.transform is not None


@settings(max_examples=60, deadline=None)
@given(st.floats(-30, 30), st.floats(-30, 30), st.floats(-math.pi, math.pi),
       st.integers(3, 6), st.integers(0, 10_000))
def test_the_placement_is_the_transform_the_pairs_imply(x, y, h, n, seed):
    rng = np.random.default_rng(seed)
    t = np.array([x, y, h])
    b = np.column_stack([rng.uniform(0, 2, n), rng.uniform(0, 1, n), rng.uniform(-3, 3, n)])
    pairs, own = _pairs(t, b)
    out = find_placement(pairs, own, **RULES)
    assert out.transform is not None and out.n_keyframes == n
    for pb in b:
        np.testing.assert_allclose(compose(out.transform, pb)[:2], compose(t, pb)[:2], atol=1e-9)
