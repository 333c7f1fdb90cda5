"""The real ceiling-camera images of ``../shared/data/real/ceiling_pairs`` (test data only).

The six frames are never copied into the project; this module only knows their
camera (from the source repository, as its README gives it), their names, their
bytes' SHA-256 (so that ``kf pairs`` / ``kf match`` recognise the photographs
themselves, wherever they are and whatever the folder is called, when no
``camera.yaml`` lies beside them) and which pairs overlap.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from kfcore.camera import Camera

__all__ = ["ceiling_pairs_camera", "CEILING_PAIRS", "CEILING_FRAMES", "README_ROTATION_DEG",
           "CEILING_FRAME_SHA256", "is_ceiling_pairs_photograph", "default_ceiling_pairs_dir"]

#: frame names (file stems) of the folder
CEILING_FRAMES = ("pg1", "pg2", "pg3", "pg4", "pg5", "pg6")
#: SHA-256 of each photograph's file, as downloaded from Wangduo428/ceilingLocalize src/images/
CEILING_FRAME_SHA256 = {
    "pg1": "78b900a2c3e924332ae1cbbb03db0dc6c425dc55c405cadf99e1a4df13e082d1",
    "pg2": "79526f4e18f8c7acb4714a9ece345845c44109f153b5aa994653a6d3628d2c2b",
    "pg3": "be9dfd10f1711d8ca96e7434eae29120d9d22064db632086bbe21c57cb762ccf",
    "pg4": "275d42574bb2f0742231e7005ad83e32d85a25c926e3c65ce71c0c179e5081f4",
    "pg5": "5c0dbecabcf6102c7368b9637fa363d5822f2228006f60842d59a49643c3f1d7",
    "pg6": "e8089ebb2273edf9a0b089a075e3c8365fcf983d1ca8a53d1fa71ee7acf92d1b",
}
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


def is_ceiling_pairs_photograph(path) -> bool:
    """Whether the file at ``path`` is one of the six photographs, byte for byte (by its
    SHA-256, not its name); False for a file that cannot be read or is larger than 16 MiB."""
    path = Path(path)
    try:
        if not path.is_file() or path.stat().st_size > (16 << 20):
            return False
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return False
    return digest in CEILING_FRAME_SHA256.values()


def default_ceiling_pairs_dir() -> Path:
    """Where the folder is when the project sits beside ``shared/`` (may not exist)."""
    # kfcore/io/realdata.py -> the project folder is parents[2], shared/ sits beside it
    return Path(__file__).resolve().parents[3] / "shared" / "data" / "real" / "ceiling_pairs"
