"""Subblock rebuild (eq. 20): grid, exclusion, displacements, rebuilt overlap."""

import numpy as np
import pytest

from kfcore.matching.overlap import extract_overlap
from kfcore.matching.subblocks import block_grid, gather_blocks, rebuild_subblocks
from kfcore.sim.synthetic import texture

IMG = texture("gravel", size=240)[:240, :320].astype(np.float32)
EYE = np.hstack([np.eye(2), np.zeros((2, 1))])


def test_grid_is_centred_and_covers_the_frame():
    org, grid = block_grid((250, 330), (16, 16))
    assert grid == (15, 20) and org.shape == (300, 2)
    assert tuple(org[0]) == (5, 5) and tuple(org[-1]) == (5 + 14 * 16, 5 + 19 * 16)
    with pytest.raises(ValueError, match="larger than the working image"):
        block_grid((10, 10), (16, 16))


def test_identical_frames_match_in_place_and_rebuild_b():
    ov = extract_overlap(IMG, IMG, EYE)
    blocks, rebuilt, rmask = rebuild_subblocks(ov, IMG, block_shape=(16, 16), search_radius=6)
    assert blocks.inside.all()
    textured = blocks.texture >= 4.0
    assert np.array_equal(blocks.searched, textured)
    assert (blocks.displacement[blocks.searched] == 0).all()
    assert (blocks.sad[blocks.searched] == 0).all()
    assert np.allclose(rebuilt[rmask], IMG[rmask])
    assert set(blocks.status) <= {"searched", "excluded"}


def test_local_shift_is_found_per_block():
    """B = A moved by (drow, dcol) = (3, -2) in its interior: the blocks report that shift."""
    for radius, method in ((5, "full"), (5, "fast"), (None, "full")):
        a = IMG if radius is not None else IMG[:112, :144]  # exhaustive: a smaller frame
        h, w = a.shape
        b = np.roll(a, (3, -2), axis=(0, 1))
        ov = extract_overlap(a, b, EYE)
        blocks, rebuilt, rmask = rebuild_subblocks(ov, b, search_radius=radius, sad_method=method)
        interior = blocks.searched & (blocks.origins[:, 0] >= 8) & (blocks.origins[:, 1] >= 8) & (
            blocks.origins[:, 0] <= h - 24) & (blocks.origins[:, 1] <= w - 24)
        assert interior.sum() > (150 if radius is not None else 25)
        assert (blocks.displacement[interior] == [3, -2]).all(), (radius, method)
        # rebuilt A equals B where the interior blocks were placed (a few pixels may be
        # overwritten by a border block placed after them)
        target = blocks.origins[interior] + blocks.displacement[interior]
        same = np.isclose(gather_blocks(rebuilt, target, (16, 16)),
                          gather_blocks(b, target, (16, 16)))
        # (exhaustive search sends the wrapped border blocks anywhere, over interior ones)
        if radius is not None:
            assert same.mean() > 0.97
        assert rmask[target[:, 0] + 8, target[:, 1] + 8].all()


def test_flat_and_outside_blocks_are_excluded_with_a_reason():
    a = IMG.copy()
    a[:, :160] = 100.0  # flat left half
    m = np.array([[1.0, 0, 0], [0, 1.0, 120.0]])  # only the lower half of B is covered
    ov = extract_overlap(a, a, m)
    blocks, _, _ = rebuild_subblocks(ov, a, texture_threshold=4.0)
    cols = blocks.origins[:, 1]
    rows = blocks.origins[:, 0]
    assert (blocks.excluded_reason[rows < 120] == "outside").all()
    low_left = (rows >= 120) & (cols + 16 <= 160)
    assert (blocks.excluded_reason[low_left] == "flat").all()
    assert not blocks.searched[low_left].any()
    assert blocks.searched[(rows >= 120) & (cols >= 160)].mean() > 0.9


def test_shape_mismatch_is_an_error():
    ov = extract_overlap(IMG, IMG, EYE)
    with pytest.raises(ValueError, match="image_b has shape"):
        rebuild_subblocks(ov, IMG[:200])
