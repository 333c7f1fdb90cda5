"""The zarr 3 map store: round trips, the documented layout read without kfcore, clear errors,
atomic replacement (in-process interruptions; kill -9 is in test_store_crash.py)."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
import shutil
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from kfcore.io import atomic_swap, store_write
from kfcore.io.annotations import Annotations
from kfcore.camera import Camera
from kfcore.cli import main as kf_main
from kfcore.keyframe_map import KeyframeMap, synthetic_keyframe_map
from kfcore.io.store import (SCHEMA_VERSION, StoreError, load_map, read_store_info, save_map,
                             verify_store)

REPO = Path(__file__).resolve().parents[2]


def assert_maps_equal(a: KeyframeMap, b: KeyframeMap) -> None:
    assert a.camera == b.camera
    for name in ("images", "frame_indices", "poses", "segments"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        np.testing.assert_array_equal(x, y, err_msg=name)
    assert len(a.links) == len(b.links)
    for la, lb in zip(a.links, b.links):
        assert (la.src, la.dst, la.n_points) == (lb.src, lb.dst, lb.n_points)
        assert (la.residual_px, la.similarity) == (lb.residual_px, lb.similarity)
        np.testing.assert_array_equal(la.relative_pose, lb.relative_pose)
    assert len(a.windows) == len(b.windows)
    for wa, wb in zip(a.windows, b.windows):
        assert (wa.keyframe, wa.s_max, wa.chosen_frame, wa.reason) == \
            (wb.keyframe, wb.s_max, wb.chosen_frame, wb.reason)
        np.testing.assert_array_equal(wa.frame_indices, wb.frame_indices)
        np.testing.assert_array_equal(wa.similarity, wb.similarity)
        assert wa.frame_indices.dtype == wb.frame_indices.dtype == np.int64
    assert a.params == b.params and a.provenance == b.provenance


def hidden_entries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.fixture
def kmap() -> KeyframeMap:
    return synthetic_keyframe_map(9, n_segments=2, seed=11)


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    return save_map(synthetic_keyframe_map(9, n_segments=2, seed=11),
                    tmp_path_factory.mktemp("template") / "site.zarr")


@pytest.fixture
def saved(tmp_path, template) -> Path:
    """A fresh copy of a saved map (of the ``kmap`` fixture's map)."""
    return Path(shutil.copytree(template, tmp_path / "site.zarr"))


# -- round trips -------------------------------------------------------------------------
@pytest.mark.parametrize("k,segments,window", [(1, 1, 5), (2, 2, 5), (9, 1, 25), (30, 4, 40)])
def test_round_trip_is_exact(tmp_path, k, segments, window):
    kmap = synthetic_keyframe_map(k, n_segments=segments, window=window, seed=k)
    out = save_map(kmap, tmp_path / "m.zarr")
    assert out == tmp_path / "m.zarr"
    assert_maps_equal(kmap, load_map(out))
    assert hidden_entries(tmp_path) == []


_floats = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(k=st.integers(1, 6), seed=st.integers(0, 2 ** 16), pose_values=st.lists(_floats, min_size=3,
                                                                               max_size=3),
       similarity=_floats, reason=st.text(min_size=0, max_size=40))
def test_round_trip_is_bit_exact_for_any_values(k, seed, pose_values, similarity, reason):
    """Extreme floats (subnormal, -0.0, 1e308), any reason text: stored and read back bit for bit."""
    import tempfile

    kmap = synthetic_keyframe_map(k, seed=seed)
    kmap.poses[-1] = pose_values
    if kmap.links:
        kmap.links[0].similarity = similarity
        kmap.links[0].relative_pose = np.array(pose_values)
    kmap.windows[0].reason = reason
    kmap.windows[0].s_max = similarity
    kmap.params["note"] = reason
    with tempfile.TemporaryDirectory() as tmp:
        loaded = load_map(save_map(kmap, Path(tmp) / "m.zarr"))
    assert_maps_equal(kmap, loaded)
    assert loaded.poses.tobytes() == kmap.poses.tobytes()  # -0.0 stays -0.0


def test_round_trip_without_links_or_windows(tmp_path):
    cam = Camera.from_fov(20, 10, ceiling_height=3.1)
    kmap = KeyframeMap(cam, np.zeros((3, 10, 20), np.uint8), [0, 5, 9], np.zeros((3, 3)), [0, 1, 2],
                       params={"nested": {"a": [1, 2.5, "x"], "flag": True}, "none": None})
    loaded = load_map(save_map(kmap, tmp_path / "m.zarr"))
    assert_maps_equal(kmap, loaded)
    assert loaded.links == [] and loaded.windows == []


def test_real_frames_round_trip(tmp_path, real_pairs_dir):
    from kfcore.io.frame_source import open_frames

    src = open_frames(real_pairs_dir, resize=(320, 240))
    images = np.stack([img for _i, img in src])
    cam = Camera(fx=2425.8, fy=2415.1, cx=685.95, cy=467.55, width=1288, height=964,
                 ceiling_height=2.8).scaled(320, 240)
    kmap = KeyframeMap(cam, images, np.arange(len(src)), np.zeros((len(src), 3)),
                       np.arange(len(src)), params={},
                       provenance={"source_path": str(real_pairs_dir), "source_sha256": src.sha256()})
    loaded = load_map(save_map(kmap, tmp_path / "real.zarr"))
    assert_maps_equal(kmap, loaded)
    assert loaded.images.std() > 10  # real texture, not a blank fill


@pytest.mark.bad_input
def test_save_rejects_an_inconsistent_map_and_writes_nothing(tmp_path, kmap):
    kmap.poses = kmap.poses[:-1]
    with pytest.raises(ValueError, match="poses must be"):
        save_map(kmap, tmp_path / "m.zarr")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="needs a KeyframeMap"):
        save_map({"images": 1}, tmp_path / "m.zarr")


def test_parent_folders_are_created(tmp_path, kmap):
    out = save_map(kmap, tmp_path / "a" / "b" / "m.zarr")
    assert_maps_equal(kmap, load_map(out))


def test_progress_bar_on_request(tmp_path, kmap, capsys):
    save_map(kmap, tmp_path / "m.zarr", progress=True)
    assert "saving map" in capsys.readouterr().err


# -- the layout, read without kfcore ------------------------------------------------------
PLAIN_READER = textwrap.dedent("""
    import json, sys
    import numpy as np
    import xarray as xr
    import zarr

    path = sys.argv[1]
    root = zarr.open_group(path, mode="r")
    attrs = root.attrs.asdict()
    out = {"kfmap": attrs["kfmap"], "camera": attrs["camera"], "params": attrs["params"]}
    img = root["keyframes/image"]
    out["image_shape"] = list(img.shape)
    out["image_chunks"] = list(img.chunks)
    out["image_dims"] = list(img.metadata.dimension_names)
    out["image_sum"] = int(np.asarray(img[:], dtype=np.int64).sum())
    out["pose"] = root["keyframes/pose"][:].tolist()
    out["pose_attrs"] = root["keyframes/pose"].attrs.asdict()

    ds = xr.open_zarr(path, group="keyframes", consolidated=False)
    out["xr_dims"] = {k: int(v) for k, v in ds.sizes.items()}
    out["xr_image_dims"] = list(ds["image"].dims)
    out["xr_image_dtype"] = str(ds["image"].dtype)
    out["xr_pose"] = ds["pose"].values.tolist()
    out["xr_frame_index"] = ds["frame_index"].values.tolist()

    w = xr.open_dataset(path, group="windows", engine="zarr", consolidated=False)
    offsets = w["offsets"].values
    cats = w["reason_code"].attrs["categories"]
    out["windows"] = [
        {"keyframe": int(w["keyframe"].values[j]),
         "frames": w["frame_index"].values[offsets[j]:offsets[j + 1]].tolist(),
         "similarity": w["similarity"].values[offsets[j]:offsets[j + 1]].tolist(),
         "chosen": int(w["chosen_frame"].values[j]),
         "reason": cats[int(w["reason_code"].values[j])]}
        for j in range(w.sizes["window"])]
    links = xr.open_zarr(path, group="links", consolidated=False)
    out["links_dims"] = {k: int(v) for k, v in links.sizes.items()}
    out["link_pose"] = links["relative_pose"].values.tolist()
    out["signs"] = [dict(g.attrs) for _n, g in root["annotations/signs"].groups()]
    out["kfcore_imported"] = any(m == "kfcore" or m.startswith("kfcore.") for m in sys.modules)
    print(json.dumps(out))
""")


def test_plain_zarr_and_xarray_read_the_store_without_kfcore(tmp_path, saved, kmap):
    Annotations(saved, author="qa").add_sign("exit", x=1.5, y=-2.0)
    script = tmp_path / "reader.py"
    script.write_text(PLAIN_READER)
    # Run from an empty folder with a clean environment: kfcore is not imported by the reader.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, str(script), str(saved)], capture_output=True, text=True,
                          cwd=tmp_path, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["kfcore_imported"] is False
    assert out["kfmap"] == {"schema": "kfmap.keyframe_map", "schema_version": SCHEMA_VERSION}
    assert out["camera"] == kmap.camera.to_dict() and out["params"] == kmap.params
    k, h, w = kmap.images.shape
    assert out["image_shape"] == [k, h, w]
    assert out["image_chunks"] == [1, h, w]  # one chunk per keyframe
    assert out["image_dims"] == ["keyframe", "row", "col"]
    assert out["image_sum"] == int(kmap.images.astype(np.int64).sum())
    np.testing.assert_array_equal(out["pose"], kmap.poses)
    assert out["pose_attrs"]["components"] == ["x", "y", "heading"]
    assert out["pose_attrs"]["units"] == ["m", "m", "rad"]
    assert out["xr_dims"] == {"keyframe": k, "row": h, "col": w, "pose_component": 3,
                              "pose_component_2": 3}
    assert out["xr_image_dims"] == ["keyframe", "row", "col"] and out["xr_image_dtype"] == "uint8"
    np.testing.assert_array_equal(out["xr_pose"], kmap.poses)  # no fill-value masking
    assert out["xr_frame_index"] == kmap.frame_indices.tolist()
    assert len(out["windows"]) == len(kmap.windows)
    for got, win in zip(out["windows"], kmap.windows):
        assert got["keyframe"] == win.keyframe and got["reason"] == win.reason
        assert got["frames"] == win.frame_indices.tolist()
        assert got["similarity"] == win.similarity.tolist()
        assert got["chosen"] == (-1 if win.chosen_frame is None else win.chosen_frame)
    assert out["links_dims"] == {"link": len(kmap.links), "pose_component": 3}
    np.testing.assert_array_equal(out["link_pose"], [lk.relative_pose for lk in kmap.links])
    assert [s["name"] for s in out["signs"]] == ["exit"]


def test_every_array_has_dimension_names_and_a_checksum(saved):
    for meta in saved.rglob("zarr.json"):
        doc = json.loads(meta.read_text())
        if doc["node_type"] != "array":
            continue
        assert doc["dimension_names"] and all(doc["dimension_names"]), meta
        assert "crc32c" in [c["name"] for c in doc["codecs"]], meta


# -- what is wrong with a bad store -------------------------------------------------------
def _edit_root(path: Path, edit) -> None:
    meta = path / "zarr.json"
    doc = json.loads(meta.read_text())
    edit(doc)
    meta.write_text(json.dumps(doc))


def _corrupt_chunk(path: Path) -> None:
    chunk = path / "keyframes" / "image" / "c.3.0.0"
    data = bytearray(chunk.read_bytes())
    data[len(data) // 2] ^= 0x5A
    chunk.write_bytes(bytes(data))


def _rewrite_pose(path: Path) -> None:
    import zarr

    group = zarr.open_group(str(path / "keyframes"), mode="a")
    del group["pose"]
    group.create_array("pose", data=np.zeros((4, 3)), dimension_names=("keyframe", "pose_component"))


BAD_STORES = {
    "file": (lambda p: (shutil.rmtree(p), p.write_text("hello")), "is a file, not a map store"),
    "empty folder": (lambda p: (shutil.rmtree(p), p.mkdir()), "not a zarr store"),
    "zarr v2": (lambda p: (shutil.rmtree(p), p.mkdir(), (p / ".zgroup").write_text("{}")),
                "zarr v2 store"),
    "garbage root": (lambda p: (p / "zarr.json").write_text("{not json"), "corrupt map store: zarr.json"),
    "array root": (lambda p: _edit_root(p, lambda d: d.update(node_type="array")), "is a zarr array"),
    "foreign": (lambda p: _edit_root(p, lambda d: d["attributes"].pop("kfmap")), "not a kfmap keyframe map"),
    "other schema": (lambda p: _edit_root(p, lambda d: d["attributes"]["kfmap"].update(schema="x")),
                     "not a kfmap keyframe map"),
    "newer": (lambda p: _edit_root(p, lambda d: d["attributes"]["kfmap"].update(
        schema_version=SCHEMA_VERSION + 1)),
              f"schema version {SCHEMA_VERSION + 1}, newer than this software reads"),
    "bad version": (lambda p: _edit_root(p, lambda d: d["attributes"]["kfmap"].update(schema_version="1")),
                    "schema_version is '1'"),
    "bad camera": (lambda p: _edit_root(p, lambda d: d["attributes"]["camera"].pop("ceiling_height")),
                   "bad camera attribute.*ceiling_height"),
    "missing arrays": (lambda p: (shutil.rmtree(p / "keyframes" / "pose"), shutil.rmtree(p / "links")),
                       "truncated map store: missing keyframes/pose, links/src"),
    "missing chunk": (lambda p: (p / "keyframes" / "image" / "c.5.0.0").unlink(),
                      "truncated map store: keyframes/image has 8 of its 9 chunks"),
    "corrupt chunk": (_corrupt_chunk, "corrupt map store: cannot read keyframes/image"),
    "array metadata": (lambda p: (p / "links" / "src" / "zarr.json").write_text("[]"),
                       "corrupt map store: cannot open links/src/zarr.json"),
    # issue 12.4: what `kf info` used to accept
    "zero-byte chunk": (lambda p: (p / "keyframes" / "image" / "c.4.0.0").write_bytes(b""),
                        "corrupt map store: cannot read keyframes/image/c.4.0.0 .*checksum"),
    "deleted link chunk": (lambda p: (p / "links" / "n_points" / "c.0").unlink(),
                           "truncated map store: links/n_points has 0 of its 1 chunks: "
                           "links/n_points/c.0 is missing"),
    "symlinked chunk": (lambda p: _symlink_to_copy(p, "keyframes/image/c.2.0.0"),
                        "keyframes/image/c.2.0.0 is a symbolic link"),
    "symlinked folder": (lambda p: _symlink_to_copy(p, "windows"), "windows is a symbolic link"),
    "link to keyframe 99": (lambda p: _set_array(p, "links/dst", lambda a: np.where(a == a[0], 99, a)),
                            r"inconsistent map store: links/dst\[0\] = 99 is not a keyframe"),
    "truncated group metadata": (lambda p: _truncate(p / "links" / "zarr.json"),
                                 "corrupt map store: cannot open links/zarr.json .not JSON"),
    "missing group metadata": (lambda p: (p / "windows" / "zarr.json").unlink(),
                               "truncated map store: windows/zarr.json is missing"),
    "group is an array": (lambda p: _edit_json(p / "links" / "zarr.json",
                                               lambda d: d.update(node_type="array")),
                          "links/zarr.json describes an array"),
    "bad params": (lambda p: _edit_root(p, lambda d: d["attributes"].update(params=[1, 2])),
                   "the 'params' attribute in zarr.json is a list"),
    "bad categories": (lambda p: _edit_json(p / "windows" / "reason_code" / "zarr.json",
                                            lambda d: d["attributes"].update(categories=3)),
                       "'categories' of windows/reason_code are not a list"),
    "corrupt annotation": (lambda p: (p / "annotations" / "notes" / "zarr.json").write_text("{"),
                           "cannot open annotations/notes/zarr.json"),
    "shapes": (_rewrite_pose, r"inconsistent map store: keyframes/pose has shape \(4, 3\), expected \(9, 3\)"),
    "offsets": (lambda p: _set_array(p, "windows/offsets", lambda a: a + 1), "windows/offsets do not split"),
    "records": (lambda p: _set_array(p, "links/dst", lambda a: a + 100), "inconsistent map store: links"),
    "reason code": (lambda p: _set_array(p, "windows/reason_code", lambda a: a + 50), "reason_code"),
}


def _symlink_to_copy(path: Path, rel: str) -> None:
    """Replace ``rel`` by a symbolic link to an identical copy outside the store."""
    target = path / rel
    copy = path.parent / ("outside-" + rel.replace("/", "-"))
    if target.is_dir():
        shutil.copytree(target, copy)
        shutil.rmtree(target)
    else:
        shutil.copy2(target, copy)
        target.unlink()
    target.symlink_to(copy)


def _truncate(file: Path) -> None:
    data = file.read_bytes()
    file.write_bytes(data[: len(data) // 2])


def _edit_json(file: Path, edit) -> None:
    doc = json.loads(file.read_text())
    edit(doc)
    file.write_text(json.dumps(doc))


def _set_array(path: Path, key: str, change) -> None:
    import zarr

    arr = zarr.open_array(str(path / key), mode="r+")
    arr[...] = change(arr[...])


@pytest.mark.bad_input
@pytest.mark.parametrize("case", sorted(BAD_STORES))
def test_load_says_what_is_wrong(saved, case):
    damage, message = BAD_STORES[case]
    damage(saved)
    with pytest.raises(StoreError, match=message) as info:
        load_map(saved)
    assert str(saved) in str(info.value)
    assert info.value.__cause__ is None  # the user sees one message, not a chain


@pytest.mark.bad_input
@pytest.mark.parametrize("case", sorted(BAD_STORES))
def test_info_refuses_what_load_refuses(saved, case, capsys):
    """Issue 12.4: `kf info` runs load_map's whole check and prints its message on one line."""
    damage, message = BAD_STORES[case]
    damage(saved)
    with pytest.raises(StoreError, match=message):
        read_store_info(saved)
    assert kf_main(["info", str(saved)]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert err.startswith("kf info: error: ") and "\n" not in err and "Traceback" not in err
    assert re.search(message, err) and captured.out == ""


@pytest.mark.bad_input
def test_missing_store(tmp_path):
    with pytest.raises(StoreError, match="no such map store"):
        load_map(tmp_path / "nothing.zarr")


# -- saving over things ----------------------------------------------------------------
@pytest.mark.bad_input
def test_existing_store_needs_overwrite(saved, kmap):
    with pytest.raises(StoreError, match="already exists; pass overwrite=True"):
        save_map(kmap, saved)


def test_overwrite_replaces_the_map_and_keeps_annotations(saved):
    ann = Annotations(saved, author="a")
    ann.set_label(2, "corridor 1")
    sign = ann.add_sign("door", keyframe=1, u=10, v=20)
    other = synthetic_keyframe_map(12, seed=99)
    save_map(other, saved, overwrite=True)
    assert_maps_equal(other, load_map(saved))
    again = Annotations(saved)
    assert again.labels() == {2: "corridor 1"}
    assert [s["id"] for s in again.signs()] == [sign]
    assert hidden_entries(saved.parent) == []


def test_overwrite_can_drop_annotations(saved, kmap):
    Annotations(saved).add_note("old note")
    save_map(kmap, saved, overwrite=True, keep_annotations=False)
    assert Annotations(saved).notes() == []


@pytest.mark.bad_input
@pytest.mark.parametrize("what", ["file", "foreign folder", "foreign zarr"])
def test_overwrite_never_replaces_something_else(tmp_path, kmap, what):
    target = tmp_path / "thing"
    if what == "file":
        target.write_text("precious")
    elif what == "foreign folder":
        target.mkdir()
        (target / "notes.txt").write_text("precious")
    else:
        import zarr

        zarr.open_group(str(target), mode="w", attributes={"other": "tool"})
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    with pytest.raises(StoreError, match="not replacing it"):
        save_map(kmap, target, overwrite=True)
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before


def test_fallback_without_rename_exchange(saved, monkeypatch):
    monkeypatch.setenv("KFMAP_NO_RENAME_EXCHANGE", "1")
    assert atomic_swap._exchange_function() is None
    Annotations(saved).set_decision(3, False)
    other = synthetic_keyframe_map(5, seed=4)
    save_map(other, saved, overwrite=True)
    assert_maps_equal(other, load_map(saved))
    assert Annotations(saved).decisions() == {3: False}
    assert hidden_entries(saved.parent) == []


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_interrupted_fallback_save_is_recovered(saved, kmap):
    """A save killed between its two renames left only the aside copy: load it, then put it back."""
    aside = saved.parent / f".{saved.name}.kfmap-aside-{_dead_pid()}-0badcafe"
    os.rename(saved, aside)
    assert_maps_equal(kmap, load_map(saved))
    info = read_store_info(saved)
    assert info["recovered_from"] == str(aside) and info["n_keyframes"] == len(kmap)
    other = synthetic_keyframe_map(4, seed=8)
    with pytest.raises(StoreError, match="already exists"):  # the recovered map is there again
        save_map(other, saved)
    assert saved.is_dir() and not aside.exists()
    save_map(other, saved, overwrite=True)
    assert_maps_equal(other, load_map(saved))
    assert hidden_entries(saved.parent) == []


def test_leftovers_of_dead_saves_are_cleaned(saved, kmap):
    pid = _dead_pid()
    for kind in ("tmp", "trash"):
        junk = saved.parent / f".{saved.name}.kfmap-{kind}-{pid}-deadbeef"
        junk.mkdir()
        (junk / "zarr.json").write_text("{}")
    # an old copy left aside while the new map is in place
    shutil.copytree(saved, saved.parent / f".{saved.name}.kfmap-aside-{pid}-0ddba11")
    # a leftover of an earlier, interrupted save of this very process
    (saved.parent / f".{saved.name}.kfmap-tmp-{os.getpid()}-0000000a").mkdir()
    # a save of another process that is still running is not touched
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        live = saved.parent / f".{saved.name}.kfmap-tmp-{sleeper.pid}-00000001"
        live.mkdir()
        save_map(kmap, saved, overwrite=True)
        assert hidden_entries(saved.parent) == [live.name]
    finally:
        sleeper.kill()
        sleeper.wait()


@pytest.mark.parametrize("module, stage", [(store_write, "_write_store"),
                                           (atomic_swap, "_fsync_tree"),
                                           (atomic_swap, "_exchange")])
def test_ctrl_c_before_the_swap_leaves_the_old_map(saved, kmap, monkeypatch, module, stage):
    before = {p.relative_to(saved): p.read_bytes() for p in saved.rglob("*") if p.is_file()}
    real = getattr(module, stage)

    def interrupted(*args, **kwargs):
        if stage == "_write_store":
            real(*args, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(module, stage, interrupted)
    with pytest.raises(KeyboardInterrupt):
        save_map(synthetic_keyframe_map(5, seed=2), saved, overwrite=True)
    after = {p.relative_to(saved): p.read_bytes() for p in saved.rglob("*") if p.is_file()}
    assert after == before
    assert hidden_entries(saved.parent) == []
    assert_maps_equal(kmap, load_map(saved))


def test_ctrl_c_after_the_swap_leaves_the_new_map(saved, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(atomic_swap, "_discard", interrupted)
    other = synthetic_keyframe_map(5, seed=2)
    with pytest.raises(KeyboardInterrupt):
        save_map(other, saved, overwrite=True)
    assert_maps_equal(other, load_map(saved))
    monkeypatch.undo()
    save_map(other, saved, overwrite=True)  # and the next save cleans the old copy
    assert hidden_entries(saved.parent) == []


def test_annotations_written_during_a_save_are_not_lost(saved, monkeypatch):
    """Items written to the old store after the copy and before the swap are merged over."""
    ann = Annotations(saved, author="workbench")
    kept = ann.add_note("before")
    removed = ann.add_note("removed during the save")
    ann.set_label(0, "room 1")
    real = atomic_swap._fsync_tree
    late = {}

    def write_meanwhile(folder):
        late["note"] = ann.add_note("during the save")
        ann.set_label(0, "room 2")
        ann.remove_note(removed)
        real(folder)

    monkeypatch.setattr(atomic_swap, "_fsync_tree", write_meanwhile)
    save_map(synthetic_keyframe_map(6, seed=1), saved, overwrite=True)
    after = Annotations(saved)
    assert sorted(n["id"] for n in after.notes()) == sorted([kept, late["note"]])
    assert after.labels() == {0: "room 2"}


def test_the_full_check_is_not_fooled_by_annotations_written_meanwhile(saved):
    """Items appear, change and vanish (hidden temporaries, renames) while a reader walks the store."""
    ann = Annotations(saved, author="busy")
    stop = threading.Event()
    errors: list = []
    rounds = [0]

    def annotate():
        try:
            while not stop.is_set():
                note = ann.add_note("flicker")
                ann.set_label(1, "hall")
                ann.remove_note(note)
                ann.clear_label(1)
                rounds[0] += 1
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    writer = threading.Thread(target=annotate)
    writer.start()
    try:
        checks = 0
        while checks < 10 or rounds[0] < 2:  # the reads overlap at least two rounds of writes
            assert verify_store(saved) == saved
            checks += 1
    finally:
        stop.set()
        writer.join(30)
    assert errors == []


def test_fallback_swap_loses_no_note_landing_in_the_aside_copy_after_the_scan(saved, monkeypatch):
    """Issue 12.8: the window of the two-rename fallback, closed.

    Between its two renames MAP.zarr is missing and ``resolve_store`` sends a
    writer to the aside copy. This writer looks the store up right then, and
    its note lands in the copy only after the carry-over scanned it: the old
    code then deleted the copy with the note in it. Now the copy leaves the
    aside name before the scan, so the late rename fails and the writer
    writes again, into the new map.
    """
    monkeypatch.setenv("KFMAP_NO_RENAME_EXCHANGE", "1")
    ann = Annotations(saved, author="workbench")
    kept = ann.add_note("before the save")
    real_rename, real_merge = os.rename, store_write.merge_items
    at_rename, scanned, landed = threading.Event(), threading.Event(), threading.Event()
    seen: dict = {}

    def write_note():
        seen["note"] = ann.add_note("written while MAP.zarr was missing")

    writer = threading.Thread(target=write_note)

    def rename(src, dst, *args, **kwargs):
        if threading.current_thread() is writer and "gated" not in seen:
            seen["gated"] = os.fspath(src)  # the note, complete, in the folder the writer found
            at_rename.set()
            scanned.wait(10)  # ... lands only after the carry-over scanned the old copy
            try:
                return real_rename(src, dst, *args, **kwargs)
            finally:
                landed.set()
        out = real_rename(src, dst, *args, **kwargs)
        if threading.current_thread() is not writer and ".kfmap-aside-" in os.fspath(dst):
            writer.start()  # MAP.zarr is missing right now: the writer looks the store up
            assert at_rename.wait(10), "the writer never reached its rename"
        return out

    def merge_then_let_the_writer_land(old, new, snapshot):
        real_merge(old, new, snapshot)
        scanned.set()
        assert landed.wait(10)

    monkeypatch.setattr(os, "rename", rename)
    monkeypatch.setattr(store_write, "merge_items", merge_then_let_the_writer_land)
    save_map(synthetic_keyframe_map(6, seed=1), saved, overwrite=True)
    writer.join(10)
    monkeypatch.undo()
    assert ".kfmap-aside-" in seen["gated"]  # the writer did go to the aside copy
    notes = sorted(n["id"] for n in Annotations(saved).notes())
    assert notes == sorted([kept, seen["note"]])
    assert hidden_entries(saved.parent) == []


# -- info -------------------------------------------------------------------------------
def test_read_store_info(saved, kmap):
    ann = Annotations(saved)
    ann.set_label(0, "room")
    ann.add_note("n1")
    ann.add_note("n2")
    info = read_store_info(saved)
    assert info["schema_version"] == SCHEMA_VERSION and info["n_keyframes"] == len(kmap)
    assert info["n_segments"] == 2 and info["image_size"] == [64, 48]
    assert info["n_links"] == len(kmap.links) and info["n_windows"] == len(kmap.windows)
    pts = [lk.n_points for lk in kmap.links]
    assert info["links"]["n_points"] == {"min": min(pts), "median": float(np.median(pts)),
                                         "max": max(pts)}
    assert info["annotations"] == {"labels": 1, "decisions": 0, "signs": 0, "notes": 2,
                                   "placements": 0}
    assert info["frame_range"] == [0, int(kmap.frame_indices[-1])]
    json.dumps(info)  # plain JSON


@pytest.mark.bad_input
def test_info_refuses_damaged_image_chunks(saved, capsys):
    """It used to read no image chunk and summarise a store load_map refuses (issue 12.4)."""
    for chunk in (saved / "keyframes" / "image").glob("c.*"):
        chunk.write_bytes(b"broken")
    with pytest.raises(StoreError, match="cannot read keyframes/image/c.0.0.0"):
        read_store_info(saved)
    assert kf_main(["info", str(saved)]) == 2
    assert "keyframes/image/c.0.0.0" in capsys.readouterr().err


def test_verify_store_checks_what_load_checks(saved):
    assert verify_store(saved) == saved
    (saved / "links" / "zarr.json").write_text('{"zarr_format": 3, "node_')
    with pytest.raises(StoreError, match="cannot open links/zarr.json"):
        verify_store(saved)
    with pytest.raises(StoreError, match="cannot open links/zarr.json"):
        load_map(saved)


def test_kf_info_command(saved, capsys):
    assert kf_main(["info", str(saved)]) == 0
    out = capsys.readouterr().out
    assert f"schema         kfmap.keyframe_map version {SCHEMA_VERSION}" in out
    assert "keyframes      9 (64x48 px)" in out and "segments       2" in out
    assert "ceiling height 2.5 m" in out and "annotations    0 labels" in out
    assert kf_main(["info", str(saved), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_keyframes"] == 9


def test_a_version_1_store_still_reads_with_the_defaults_of_version_2(tmp_path):
    """Maps written before schema 2 (no covariances, link kinds, checks) load unchanged."""
    import shutil
    from kfcore.io.store_format import ARRAY_LAYOUT_V2

    kmap = synthetic_keyframe_map(5, seed=3)
    kmap.covariances = np.tile(np.eye(3) * 1e-4, (5, 1, 1))
    path = save_map(kmap, tmp_path / "v2.zarr")
    assert load_map(path).covariances is not None
    for group, name in ARRAY_LAYOUT_V2:
        shutil.rmtree(path / group / name)
    _edit_root(path, lambda d: d["attributes"]["kfmap"].update(schema_version=1))
    old = load_map(path)
    assert old.covariances is None
    assert all(link.verified and link.kind == "chain" and link.note is None for link in old.links)
    assert all(w.check is None and w.continuous is None for w in old.windows)
    np.testing.assert_array_equal(old.poses, kmap.poses)


def test_version_2_fields_round_trip(tmp_path):
    """Link kind / verified / note, window checks and continuity, covariances survive a save."""
    from kfcore.keyframe_map import MapLink

    kmap = synthetic_keyframe_map(6, seed=4)
    rng = np.random.default_rng(0)
    a = rng.normal(size=(6, 3, 3))
    kmap.covariances = a @ a.transpose(0, 2, 1)
    kmap.links.append(MapLink(src=0, dst=3, relative_pose=[1.0, 0.0, 0.1], n_points=20,
                              residual_px=0.5, similarity=40.0, verified=False,
                              note="moves keyframes 4.1 sigma beyond their uncertainty"))
    kmap.windows[0].continuous = np.arange(kmap.windows[0].similarity.size) % 2 == 0
    kmap.windows[0].check = "chosen frame rejected: jump of 3.00 m"
    back = load_map(save_map(kmap, tmp_path / "m.zarr"))
    np.testing.assert_allclose(back.covariances, kmap.covariances)
    last = back.links[-1]
    assert (last.kind, last.verified, last.note) == ("closure", False, kmap.links[-1].note)
    assert back.links[0].kind == "chain" and back.links[0].verified
    np.testing.assert_array_equal(back.windows[0].continuous, kmap.windows[0].continuous)
    assert back.windows[0].check == kmap.windows[0].check
    assert back.windows[1].check is None and back.windows[1].continuous is None
