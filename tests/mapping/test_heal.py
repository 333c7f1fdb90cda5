"""Broken sequences heal (issue 10, part 4).

The tiny building with a study run that comes back into the room, and a
blackout (the lights off for 10 s) while the robot leaves the room: the map
breaks there, and the segment after it starts in the corridor, which the first
segment never saw (its first keyframe matches nothing verifiable). Its later
keyframes come back under the room's ceiling: healing anchors the segment
through one of them, by the anchor's standard, at the true pose.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from kfcore import MatchParams, sim
from kfcore.mapping.build import build_map
from kfcore.mapping.chain import HEAL_SHORTLIST, segment_anchors, vote_shortlist
from kfcore.mapping.keyframes import extract_keyframes
from kfcore.mapping.retrieval import brute_force_neighbours, votes_from_neighbours
from kfcore.matching.features import compute_features
from kfcore.sim.nuisances import Nuisances

TINY = Path(sim.__file__).parent / "presets" / "tiny.yaml"
RETURN_PATH = """    path:
      - goto: [3.0, 1.2]
      - goto: [3.7, 1.6]
      - goto: [6.0, 1.6]
      - turn: 180
      - goto: [3.7, 1.6]
      - goto: [1.5, 1.4]"""


@pytest.fixture(scope="module")
def broken_run(tmp_path_factory):
    text = TINY.read_text()
    old = text[text.index("    path:\n      - goto: [3.0, 1.2]"):text.index("  localize:")]
    scene = tmp_path_factory.mktemp("heal") / "tiny-return.yaml"
    scene.write_text(text.replace(old, RETURN_PATH + "\n").replace("name: tiny", "name: ret"))
    run = sim.simulate(sim.load_scene(scene),
                       nuisances=Nuisances(noise_sigma=1.0, blackout_start_s=8.0,
                                           blackout_s=10.0))
    gt = run.groundtruth[["x", "y", "heading"]].to_numpy(float)
    frames = [run.render(i) for i in range(len(run))]
    extraction = extract_keyframes(frames, run.camera, MatchParams())
    return run, frames, gt, extraction


def _anchors(broken_run, heal):
    run, _, gt, ex = broken_run
    from kfcore.mapping.chain import links_from_extraction
    links = links_from_extraction(ex)
    return segment_anchors(ex, run.camera, MatchParams(), links, gt[0], heal=heal)


def test_the_blackout_breaks_the_map_and_the_first_keyframe_cannot_anchor(broken_run):
    _, _, _, ex = broken_run
    assert len(np.unique(ex.segments)) == 2
    anchors, records, links = _anchors(broken_run, heal=False)
    assert anchors == {} and not records[0]["anchored"]          # what the map did before


def test_healing_anchors_the_segment_through_a_later_keyframe_at_the_true_pose(broken_run):
    _, _, gt, ex = broken_run
    anchors, records, links = _anchors(broken_run, heal=True)
    (rec,) = records
    n = rec["keyframe"]
    assert rec["anchored"] and rec["healed_by"] is not None and rec["healed_by"] > n
    assert rec["similarity"] >= 10 and "healed" in rec["note"]
    (link,) = [l for l in links if l.verified]
    assert link.kind == "anchor" and link.dst == n and ex.segments[link.src] == 0
    truth = gt[ex.frame_indices[n]]
    assert math.hypot(*(anchors[n][:2] - truth[:2])) < 0.03
    assert abs(math.degrees(anchors[n][2] - truth[2])) < 1.0


def test_the_healed_map_is_one_verified_piece(broken_run):
    run, frames, gt, ex = broken_run
    kmap = build_map(frames, run.camera, origin=gt[0], command="test")
    health = kmap.provenance["health"]
    assert health["one_piece"] and health["warning"] is None
    err = np.hypot(*(kmap.poses[:, :2] - gt[kmap.frame_indices, :2]).T)
    assert err.max() < 0.03, err


def test_vote_shortlist_keeps_the_most_voted_keyframes(broken_run):
    _, _, _, ex = broken_run
    feats = {m: compute_features(ex.images[m]) for m in range(len(ex))}
    query = feats[len(ex) - 1]
    pool = list(range(len(ex) - 1))
    assert vote_shortlist(feats.__getitem__, pool, query, len(pool)) == pool
    short = vote_shortlist(feats.__getitem__, pool, query, 2)
    assert len(short) == 2 and short == sorted(short)
    # the brute-force reference: the votes of every candidate, one per descriptor and keyframe
    descs, owners = [], []
    for i, m in enumerate(pool):
        keep = np.sort(np.argsort(-feats[m].response, kind="stable")[:128])
        descs.append(feats[m].descriptors[keep])
        owners.append(np.full(len(keep), i))
    q = query.descriptors[np.sort(np.argsort(-query.response, kind="stable")[:128])]
    dist, rows = brute_force_neighbours(q, np.vstack(descs), 4)
    votes = votes_from_neighbours(dist, rows, np.concatenate(owners), len(pool), 64)
    chosen = [pool.index(m) for m in short]
    others = [i for i in range(len(pool)) if i not in chosen]
    assert min(votes[chosen]) >= max(votes[others])
    assert HEAL_SHORTLIST == 8
