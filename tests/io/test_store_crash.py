"""Atomic saving, proved by killing a process that saves a large map over an existing one.

Each trial copies one saved, annotated map into a fresh folder, starts a
subprocess that saves a different, larger map over it, and kills it (SIGKILL,
or SIGINT = Ctrl-C) either at a random moment after it prints "writing" or at
a chosen step of the save (through a patched step that kills the process).
Afterwards the map at the path must be the old map, file for file and byte for
byte, or (when the kill came after the swap) the complete new map, with the
annotations of the old one in both cases; and the next save must clean every
leftover.
"""

from __future__ import annotations

import os
from pathlib import Path
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from kfcore.io.annotations import Annotations
from kfcore.camera import Camera
from kfcore.keyframe_map import synthetic_keyframe_map
from kfcore.io.store import load_map, resolve_store, save_map

REPO = Path(__file__).resolve().parents[2]
BIG = dict(n_keyframes=80, seed=7)           # ~6 MB of incompressible images at 320x240
SMALL = dict(n_keyframes=20, seed=5)         # for kills at chosen steps: size does not matter
OLD = dict(n_keyframes=15, n_segments=2, seed=3)

SAVER = textwrap.dedent("""
    import os, signal, sys
    from pathlib import Path
    from kfcore.io import atomic_swap, store_write
    from kfcore.camera import Camera
    from kfcore.keyframe_map import synthetic_keyframe_map

    # a Ctrl-C raises KeyboardInterrupt here even when the tests run as a background job, whose
    # children inherit SIGINT ignored (POSIX: no job control)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    target, stage = sys.argv[1], sys.argv[2]
    kmap = synthetic_keyframe_map(int(sys.argv[3]), camera=Camera.from_fov(320, 240),
                                  seed=int(sys.argv[4]))

    def die():
        os.kill(os.getpid(), signal.SIGKILL)

    def after(module, name):
        real = getattr(module, name)
        def patched(*args, **kwargs):
            out = real(*args, **kwargs)
            die()
            return out
        setattr(module, name, patched)

    def before(module, name):
        def patched(*args, **kwargs):
            die()
        setattr(module, name, patched)

    if stage == "arrays-written":
        before(store_write, "create_annotations_group")
    elif stage == "pause-mid-write":    # arrays in the temporary copy, then a pause: a Ctrl-C lands
        real_create = store_write.create_annotations_group
        def slow_create(*args, **kwargs):
            import time
            time.sleep(3.0)
            return real_create(*args, **kwargs)
        store_write.create_annotations_group = slow_create
    elif stage == "annotations-copied":
        after(store_write, "copy_items")
    elif stage == "fsynced":
        after(atomic_swap, "_fsync_tree")
    elif stage == "swapped":
        after(atomic_swap, "_exchange")
    elif stage == "merging":
        before(store_write, "merge_items")
    elif stage == "deleting-old":
        real_rmtree = atomic_swap.shutil.rmtree
        def half_rmtree(path, ignore_errors=False):
            files = sorted(Path(path).rglob("*"))
            for f in files[: len(files) // 2]:
                if f.is_file():
                    f.unlink()
            die()
        atomic_swap.shutil.rmtree = half_rmtree
    elif stage == "set-aside":          # fallback without renameat2
        real_rename = os.rename
        def rename(src, dst, *a, **k):
            real_rename(src, dst, *a, **k)
            if ".kfmap-aside-" in os.fspath(dst):
                die()
        os.rename = rename
    elif stage == "retired":            # fallback: the old tree has left the aside name
        real_rename = os.rename
        def rename(src, dst, *a, **k):
            real_rename(src, dst, *a, **k)
            if ".kfmap-aside-" in os.fspath(src) and ".kfmap-trash-" in os.fspath(dst):
                die()
        os.rename = rename
    print("writing", flush=True)
    store_write.save_map(kmap, target, overwrite=True)
    print("saved", flush=True)
""")


def tree_bytes(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def hidden_entries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def annotation_records(path: Path) -> dict:
    rec = Annotations(path).to_records()
    rec.pop("map")
    return rec


@pytest.fixture(scope="module")
def original(tmp_path_factory):
    """A saved, annotated map, its file bytes and annotations."""
    folder = tmp_path_factory.mktemp("original")
    path = save_map(synthetic_keyframe_map(**OLD, camera=Camera.from_fov(320, 240)),
                    folder / "site.zarr")
    ann = Annotations(path, author="survey")
    ann.set_label(1, "room 1")
    ann.set_decision(4, False)
    ann.add_sign("fire exit", keyframe=2, u=100.5, v=80.0, x=3.0, y=-1.0)
    ann.add_note("lamp flickers", keyframe=7)
    script = folder / "saver.py"
    script.write_text(SAVER)
    return {"path": path, "bytes": tree_bytes(path), "annotations": annotation_records(path),
            "map": load_map(path), "script": script}


@pytest.fixture(scope="module")
def new_map():
    return synthetic_keyframe_map(**BIG, camera=Camera.from_fov(320, 240))


@pytest.fixture(scope="module")
def small_new_map():
    return synthetic_keyframe_map(**SMALL, camera=Camera.from_fov(320, 240))


def start_saver(original, target: Path, stage: str, *, fallback: bool = False, new=BIG):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    if fallback:
        env["KFMAP_NO_RENAME_EXCHANGE"] = "1"
    proc = subprocess.Popen([sys.executable, str(original["script"]), str(target), stage,
                             str(new["n_keyframes"]), str(new["seed"])],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    line = proc.stdout.readline()
    assert line.strip() == "writing", proc.stderr.read()
    return proc


def fresh_copy(original, tmp_path: Path, name: str) -> Path:
    target = tmp_path / name / "site.zarr"
    target.parent.mkdir()
    shutil.copytree(original["path"], target)
    return target


def check_outcome(original, new_map, target: Path) -> str:
    """Old map byte for byte, or the whole new map; annotations kept either way."""
    folder = resolve_store(target)
    loaded = load_map(target)
    if tree_bytes(folder) == original["bytes"]:
        outcome = "old"
    else:
        assert len(loaded) == len(new_map)
        np.testing.assert_array_equal(loaded.images, new_map.images)
        np.testing.assert_array_equal(loaded.poses, new_map.poses)
        np.testing.assert_array_equal(loaded.frame_indices, new_map.frame_indices)
        assert [w.reason for w in loaded.windows] == [w.reason for w in new_map.windows]
        outcome = "new"
    assert annotation_records(target) == original["annotations"]
    return outcome


def next_save_cleans_up(original, target: Path) -> None:
    save_map(original["map"], target, overwrite=True)
    assert hidden_entries(target.parent) == []
    assert annotation_records(target) == original["annotations"]


@pytest.mark.parametrize("stage,fallback,expected", [
    ("arrays-written", False, "old"),
    ("annotations-copied", False, "old"),
    ("fsynced", False, "old"),
    ("swapped", False, "new"),
    ("merging", False, "new"),
    ("deleting-old", False, "new"),
    ("set-aside", True, "old"),
    ("retired", True, "new"),
    ("deleting-old", True, "new"),
])
def test_kill_at_each_step_of_a_save(original, small_new_map, tmp_path, stage, fallback, expected):
    target = fresh_copy(original, tmp_path, "trial")
    proc = start_saver(original, target, stage, fallback=fallback, new=SMALL)
    proc.wait(timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read()
    assert check_outcome(original, small_new_map, target) == expected
    next_save_cleans_up(original, target)


def test_kill_9_at_random_moments(original, new_map, tmp_path):
    # How long a whole save takes here (noisy: shared cores).
    target = fresh_copy(original, tmp_path, "timing")
    proc = start_saver(original, target, "none")
    t0 = time.perf_counter()
    assert proc.stdout.readline().strip() == "saved"
    duration = time.perf_counter() - t0
    proc.wait(timeout=120)
    assert check_outcome(original, new_map, target) == "new"

    rng = random.Random(2024)
    delays = [0.0] + [rng.uniform(0.0, duration * 1.1) for _ in range(4)]
    outcomes = []
    for j, delay in enumerate(delays):
        target = fresh_copy(original, tmp_path, f"kill{j}")
        proc = start_saver(original, target, "none")
        time.sleep(delay)
        proc.kill()
        proc.wait(timeout=120)
        outcomes.append(check_outcome(original, new_map, target))
        next_save_cleans_up(original, target)
    assert "old" in outcomes, (duration, delays, outcomes)


def test_ctrl_c_at_random_moments(original, new_map, tmp_path):
    rng = random.Random(77)
    outcomes = []
    # the first Ctrl-C is sure to land mid-save (the saver pauses after writing its arrays to
    # the temporary copy), whatever the machine's load; the others at random moments
    for j, delay in enumerate([0.3] + [rng.uniform(0.0, 0.6) for _ in range(2)]):
        target = fresh_copy(original, tmp_path, f"int{j}")
        proc = start_saver(original, target, "pause-mid-write" if j == 0 else "none")
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _out, err = proc.communicate(timeout=120)
        outcome = check_outcome(original, new_map, target)
        outcomes.append(outcome)
        if outcome == "old":
            assert "KeyboardInterrupt" in err
            # The interrupted save removed its own temporary copy.
            assert hidden_entries(target.parent) == []
        next_save_cleans_up(original, target)
    assert outcomes[0] == "old" and "old" in outcomes, outcomes
