"""The real ceiling-camera images of ``../shared/data/real/ceiling_pairs`` (test data only).

The six frames are never copied into the project; this module only knows their
camera (from the source repository, as its README gives it), their names and
which pairs overlap.
"""

from __future__ import annotations

from pathlib import Path

from kfcore.camera import Camera

__all__ = ["ceiling_pairs_camera", "CEILING_PAIRS", "CEILING_FRAMES", "README_ROTATION_DEG",
           "default_ceiling_pairs_dir"]

#: frame names (file stems) of the folder
CEILING_FRAMES = ("pg1", "pg2", "pg3", "pg4", "pg5", "pg6")
#: the known overlapping pairs (every other pairing is a non-pair)
CEILING_PAIRS = (("pg1", "pg2"), ("pg3", "pg4"), ("pg5", "pg6"))
#: approximate content rotations the folder's README gives for the pairs, degrees (the
#: README's sign, alpha = -dH; see tests/matching/test_real_pairs.py for ours). The README
#: gave ~25 deg for pg5/pg6 until it was corrected to ~-6.4 deg, what the engine finds.
README_ROTATION_DEG = {("pg1", "pg2"): 13.0, ("pg3", "pg4"): -18.0, ("pg5", "pg6"): -6.4}


def ceiling_pairs_camera() -> Camera:
    """The camera of the real images: fx 2425.8, fy 2415.1, cx 685.95, cy 467.55 at
    1288 x 964, ceiling 2.8 m above the camera."""
    return Camera(fx=2425.8, fy=2415.1, cx=685.95, cy=467.55, width=1288, height=964,
                  ceiling_height=2.8)


def default_ceiling_pairs_dir() -> Path:
    """Where the folder is when the project sits beside ``shared/`` (may not exist)."""
    # kfcore/io/realdata.py -> the project folder is parents[2], shared/ sits beside it
    return Path(__file__).resolve().parents[3] / "shared" / "data" / "real" / "ceiling_pairs"
