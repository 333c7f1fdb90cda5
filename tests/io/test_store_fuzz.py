"""Every file of a small map store, damaged in each of five ways, is refused everywhere (issue 12.4).

One small store (3 keyframes, one item of each annotation kind) is saved once
per session. Each case copies it, damages one of its files (delete it,
truncate it to half, make it zero bytes, flip 8 bytes in its middle, replace
it by a symbolic link to an identical copy outside the store) and asks the
four entry points that read a map: :func:`load_map`, ``kf info``,
``kf localize`` and ``kf serve``. Each must refuse it with exactly one line on
stderr (exit 2) that names the damaged file relative to the store, and write
nothing (no trajectory, no server). A damage that leaves a store that is still
fully valid and loads as the same map would be accepted, and the test then
checks it is the same map; with these five mutations there is none (every
chunk carries a CRC-32C checksum, and flipping bytes of JSON never leaves
valid UTF-8 JSON), but a change of the layout could make some.

The files are listed from the layout (:data:`kfcore.io.store_format.ARRAY_LAYOUT`),
so a new array is fuzzed without touching this file, and
:func:`test_the_fuzz_covers_every_file_of_the_store` checks the list against
the store on disk.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from kfcore.cli import main as kf_main
from kfcore.io.annotations import Annotations
from kfcore.io.store import StoreError, load_map, save_map
from kfcore.io.store_format import SCHEMA_VERSION, array_layout
from kfcore.keyframe_map import KeyframeMap, synthetic_keyframe_map

K = 3  # keyframes of the fuzzed map: one segment, K - 1 links, K windows
MUTATIONS = ("delete", "truncate", "zero", "flip", "symlink")
#: placeholders for the random ids of the annotation items
SIGN, NOTE = "<sign>", "<note>"


def _store_files() -> list[str]:
    """Every file of the fuzzed store, relative to it (item ids as placeholders)."""
    files = ["zarr.json"]
    layout = array_layout(SCHEMA_VERSION)
    for group in sorted({g for g, _n in layout}):
        files.append(f"{group}/zarr.json")
    for (group, name), (dims, _dtype) in layout.items():
        key = f"{group}/{name}"
        files.append(f"{key}/zarr.json")
        if key == "keyframes/image":
            files += [f"{key}/c.{i}.0.0" for i in range(K)]
        else:
            files.append(f"{key}/c." + ".".join("0" * len(dims)))
    files += ["annotations/zarr.json"]
    files += [f"annotations/{kind}/zarr.json" for kind in ("decisions", "labels", "notes", "placements",
                                                            "signs")]
    files += ["annotations/labels/0/zarr.json", "annotations/decisions/1/zarr.json",
              f"annotations/signs/{SIGN}/zarr.json", f"annotations/notes/{NOTE}/zarr.json"]
    return sorted(files)


FILES = _store_files()


@pytest.fixture(scope="session")
def fuzz_template(tmp_path_factory):
    """The saved store, its map, and the ids that replace the placeholders."""
    folder = tmp_path_factory.mktemp("fuzz-template")
    kmap = synthetic_keyframe_map(K, seed=21)
    path = save_map(kmap, folder / "site.zarr")
    ann = Annotations(path, author="fuzz")
    ann.set_label(0, "hall")
    ann.set_decision(1, True)
    ids = {SIGN: ann.add_sign("exit", keyframe=2, u=10.0, v=12.0), NOTE: ann.add_note("lamp")}
    frames = folder / "frames"
    frames.mkdir()
    for i in (0, 1):
        cv2.imwrite(str(frames / f"frame{i}.png"), kmap.images[i])
    return {"path": path, "map": load_map(path), "ids": ids, "frames": frames}


def _real(rel: str, ids: dict) -> str:
    for placeholder, value in ids.items():
        rel = rel.replace(placeholder, value)
    return rel


def _damage(store: Path, rel: str, how: str, outside: Path) -> None:
    file = store / rel
    data = file.read_bytes()
    if how == "delete":
        file.unlink()
    elif how == "truncate":
        file.write_bytes(data[: len(data) // 2])
    elif how == "zero":
        file.write_bytes(b"")
    elif how == "flip":
        mid = max(0, len(data) // 2 - 4)
        file.write_bytes(data[:mid] + bytes(b ^ 0xFF for b in data[mid:mid + 8]) + data[mid + 8:])
    elif how == "symlink":
        copy = outside / rel.replace("/", "__")
        copy.write_bytes(data)
        file.unlink()
        file.symlink_to(copy)
    else:  # pragma: no cover
        raise AssertionError(how)


def _same_map(a: KeyframeMap, b: KeyframeMap) -> None:
    assert a.camera == b.camera and a.params == b.params and a.provenance == b.provenance
    for name in ("images", "frame_indices", "poses", "segments"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert [(x.src, x.dst, x.n_points, x.residual_px, x.similarity) for x in a.links] == \
        [(x.src, x.dst, x.n_points, x.residual_px, x.similarity) for x in b.links]
    assert [(w.keyframe, w.s_max, w.chosen_frame, w.reason) for w in a.windows] == \
        [(w.keyframe, w.s_max, w.chosen_frame, w.reason) for w in b.windows]


def _names(message: str, rel: str) -> bool:
    """``message`` names ``rel`` as a path of its own (not as the tail of a longer one)."""
    return re.search(rf"(?<![\w/.-]){re.escape(rel)}(?![\w/.-])", message) is not None


def _refused_by_cli(argv: list[str], capsys, rel: str) -> None:
    code = kf_main(argv)
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    command = argv[0]
    assert code == 2, (argv, captured.err)
    assert len(lines) == 1, (argv, captured.err)
    assert lines[0].startswith(f"kf {command}: error: "), lines[0]
    assert _names(lines[0], rel), (rel, lines[0])
    assert captured.out == "", (argv, captured.out)  # no summary, no server URL


def test_the_fuzz_covers_every_file_of_the_store(fuzz_template):
    root = fuzz_template["path"]
    on_disk = sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())
    assert on_disk == sorted(_real(rel, fuzz_template["ids"]) for rel in FILES)


@pytest.mark.bad_input
@pytest.mark.parametrize("how", MUTATIONS)
@pytest.mark.parametrize("rel", FILES)
def test_a_damaged_file_is_refused_everywhere(fuzz_template, tmp_path, capsys, rel, how):
    rel = _real(rel, fuzz_template["ids"])
    store = Path(shutil.copytree(fuzz_template["path"], tmp_path / "site.zarr"))
    outside = tmp_path / "outside"
    outside.mkdir()
    _damage(store, rel, how, outside)
    try:
        kmap = load_map(store)
    except StoreError as exc:
        message = str(exc)
        assert "\n" not in message and exc.__cause__ is None
        assert message.startswith(f"{store}: ") and _names(message, rel), message
    else:  # still a whole, valid store: then it must be the very same map (none so far)
        _same_map(kmap, fuzz_template["map"])
        assert kf_main(["info", str(store)]) == 0
        return
    _refused_by_cli(["info", str(store)], capsys, rel)
    _refused_by_cli(["info", str(store), "--json"], capsys, rel)
    out = tmp_path / "traj.tum"
    _refused_by_cli(["localize", str(store), str(fuzz_template["frames"]), "--out", str(out),
                     "--no-progress"], capsys, rel)
    assert not out.exists()
    _refused_by_cli(["serve", str(store), "--port", "0"], capsys, rel)
