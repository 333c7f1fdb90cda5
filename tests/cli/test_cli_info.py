"""``kf info``: the summary of a good store, and the refusal of every store load_map refuses.

Issue 12.4: ``kf info`` used to exit 0 on truncated or corrupt stores (it read
no image chunk and checked no checksum) and printed ``points used min 0,
median 0, max 0`` for a deleted chunk. It now runs load_map's whole check, so
its message is load_map's, on one line.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import shutil
import subprocess
import sys

import numpy as np
import pytest
import zarr

from kfcore.cli import main as kf_main
from kfcore.io.annotations import Annotations
from kfcore.io.store import StoreError, load_map, read_store_info, save_map
from kfcore.keyframe_map import synthetic_keyframe_map
from kfcore.mapping import map_health


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    kmap = synthetic_keyframe_map(9, n_segments=2, seed=11)
    path = save_map(kmap, tmp_path_factory.mktemp("info") / "site.zarr")
    return path, kmap


@pytest.fixture
def store(tmp_path, template) -> Path:
    return Path(shutil.copytree(template[0], tmp_path / "site.zarr"))


def _flip(file: Path) -> None:
    data = bytearray(file.read_bytes())
    mid = len(data) // 2 - 4
    data[mid:mid + 8] = bytes(b ^ 0xFF for b in data[mid:mid + 8])
    file.write_bytes(bytes(data))


def _symlink(store: Path, rel: str) -> None:
    file = store / rel
    copy = store.parent / "elsewhere.bin"
    copy.write_bytes(file.read_bytes())
    file.unlink()
    file.symlink_to(copy)


def _link_to_99(store: Path) -> None:
    arr = zarr.open_array(str(store / "links" / "dst"), mode="r+")
    dst = arr[...]
    dst[0] = 99
    arr[...] = dst


def _truncate(file: Path) -> None:
    data = file.read_bytes()
    file.write_bytes(data[: len(data) // 2])


#: The eleven kinds of store `kf info` accepted (issue 12.4): damage, and the file it names.
DAMAGED = {
    "missing image chunk": (lambda s: (s / "keyframes/image/c.4.0.0").unlink(), "keyframes/image/c.4.0.0"),
    "missing link chunk": (lambda s: (s / "links/n_points/c.0").unlink(), "links/n_points/c.0"),
    "zero-byte image chunk": (lambda s: (s / "keyframes/image/c.0.0.0").write_bytes(b""),
                              "keyframes/image/c.0.0.0"),
    "zero-byte offsets chunk": (lambda s: (s / "windows/offsets/c.0").write_bytes(b""),
                                "windows/offsets/c.0"),
    "flipped image bytes": (lambda s: _flip(s / "keyframes/image/c.7.0.0"), "keyframes/image/c.7.0.0"),
    "flipped pose bytes": (lambda s: _flip(s / "keyframes/pose/c.0.0"), "keyframes/pose/c.0.0"),
    "symlinked image chunk": (lambda s: _symlink(s, "keyframes/image/c.2.0.0"), "keyframes/image/c.2.0.0"),
    "symlinked link chunk": (lambda s: _symlink(s, "links/src/c.0"), "links/src/c.0"),
    "link to keyframe 99": (_link_to_99, "links/dst"),
    "corrupt links/zarr.json": (lambda s: (s / "links/zarr.json").write_text("{garbage"),
                                "links/zarr.json"),
    "truncated links/zarr.json": (lambda s: _truncate(s / "links/zarr.json"), "links/zarr.json"),
}


def test_info_summarises_a_good_store(store, template, capsys):
    _path, kmap = template
    Annotations(store).add_note("checked")
    assert kf_main(["info", str(store)]) == 0
    out = capsys.readouterr().out
    pts = [lk.n_points for lk in kmap.links]
    assert f"links          {len(kmap.links)}" in out
    assert (f"points used  min {min(pts):.4g}, median {np.median(pts):.4g}, max {max(pts):.4g}"
            in out)
    assert "keyframes      9 (64x48 px)" in out and "annotations    0 labels" in out
    assert "1 notes" in out
    assert kf_main(["info", str(store), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    # kf info adds the map's health (kfcore.mapping.map_health) to the store summary
    assert printed.pop("health") == map_health(load_map(store)).as_dict()
    assert printed.pop("health_lines") == map_health(load_map(store)).lines()
    assert printed == read_store_info(store)


@pytest.mark.bad_input
@pytest.mark.parametrize("case", sorted(DAMAGED))
def test_info_refuses_with_load_maps_message(store, case, capsys):
    damage, rel = DAMAGED[case]
    damage(store)
    with pytest.raises(StoreError) as refused:
        load_map(store)
    assert rel in str(refused.value)
    assert kf_main(["info", str(store)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # no "points used min 0, median 0, max 0"
    assert captured.err == f"kf info: error: {refused.value}\n"


def test_what_plain_zarr_cannot_open_is_refused(store):
    """The oracle for the truncated group metadata: plain zarr cannot open it either."""
    _truncate(store / "links" / "zarr.json")
    with pytest.raises(Exception):
        zarr.open_group(str(store), mode="r")["links"]
    with pytest.raises(StoreError, match="cannot open links/zarr.json"):
        load_map(store)


def test_info_reads_a_copy_set_aside_by_an_interrupted_save(store, capsys):
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    aside = store.parent / f".{store.name}.kfmap-aside-{proc.pid}-0badcafe"
    os.rename(store, aside)
    assert kf_main(["info", str(store)]) == 0
    assert f"recovered from {aside}" in capsys.readouterr().out


def test_a_store_without_annotations_group_is_summarised(store, capsys):
    """Annotations are optional (``Annotations`` creates the group): their absence is no damage."""
    shutil.rmtree(store / "annotations")
    assert kf_main(["info", str(store)]) == 0
    assert "0 labels, 0 decisions, 0 signs, 0 notes" in capsys.readouterr().out


@pytest.mark.bad_input
def test_info_of_nothing(tmp_path, capsys):
    assert kf_main(["info", str(tmp_path / "none.zarr")]) == 2
    assert capsys.readouterr().err == f"kf info: error: {tmp_path / 'none.zarr'}: no such map store\n"
