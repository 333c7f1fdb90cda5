"""The executor layer (:mod:`kfcore.mapping.executor`): serial, forked processes, a Dask cluster.

The same tasks on each give the same results in the same order; a slot is
one process; closing a map cancels what is pending; frames go to a cluster as
files; keyframe extraction, localization and the pose graph's pair matches on
a ``LocalCluster`` (two worker processes on 127.0.0.1) equal the serial run.
"""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from kfcore import sim
from kfcore.io import open_frames
from kfcore.mapping import (DaskExecutor, FrameReference, Localizer, ProcessExecutor,
                            SerialExecutor, build_map, extract_keyframes, frame_reference,
                            localize_frames, make_executor, select_frames)
from kfcore.mapping.executor import _realign
from kfcore.mapping.pose_graph import _match_pairs

distributed = pytest.importorskip("distributed")


def _times(shared, item):
    return shared * item


def _pid_and(value):
    return os.getpid(), value


def _fail_on(shared, item):
    if item == shared:
        raise ValueError(f"item {item} is bad")
    return item


def _slow(shared, item):
    time.sleep(shared)
    return item


@pytest.fixture(scope="module")
def dask_executor(cluster):
    with make_executor(scheduler=cluster.scheduler_address) as ex:
        yield ex


@pytest.fixture(params=["serial", "processes", "dask"])
def executor(request, dask_executor):
    if request.param == "dask":
        yield dask_executor
        return
    with make_executor(1 if request.param == "serial" else 2) as ex:
        yield ex


def test_make_executor_kinds(dask_executor):
    assert isinstance(make_executor(1), SerialExecutor)
    with make_executor(3) as ex:
        assert isinstance(ex, ProcessExecutor) and ex.n_workers == ex.n_slots == 3
    assert isinstance(dask_executor, DaskExecutor) and dask_executor.distributed
    assert dask_executor.n_slots == 2 and dask_executor.n_workers == 2
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="workers must be a positive integer"):
            make_executor(bad)


@pytest.mark.parametrize("chunksize", [1, 3, 50])
def test_map_yields_every_result_in_order(executor, chunksize):
    assert list(executor.map(_times, iter(range(23)), shared=3, chunksize=chunksize)) == \
        [3 * i for i in range(23)]
    assert list(executor.map(_times, [], shared=3)) == []


def test_map_raises_the_task_error(executor):
    with pytest.raises(ValueError, match="item 5 is bad"):
        list(executor.map(_fail_on, range(10), shared=5, chunksize=2))


def test_slots_are_one_process_each(executor):
    pids = {}
    for n in range(3 * executor.n_slots):
        pid, value = executor.submit_to(n % executor.n_slots, _pid_and, n).result()
        assert value == n
        pids.setdefault(n % executor.n_slots, set()).add(pid)
    assert all(len(p) == 1 for p in pids.values())
    assert len(set().union(*pids.values())) == executor.n_slots
    with pytest.raises(ValueError, match="slot"):
        executor.submit_to(executor.n_slots, _pid_and, 0)
    executor.release_slots()


def test_cancel_ends_the_map(executor):
    cancel = threading.Event()
    got = []
    for res in executor.map(_times, range(100), shared=1, cancel=cancel):
        got.append(res)
        if len(got) == 5:
            cancel.set()
    assert got == [0, 1, 2, 3, 4]


def test_closing_a_dask_map_cancels_its_pending_tasks(dask_executor):
    client = dask_executor.client
    results = dask_executor.map(_slow, range(40), shared=0.2)
    assert next(results) == 0
    results.close()
    deadline = time.time() + 10
    while time.time() < deadline:
        processing = client.processing()
        if not any(processing.values()):
            break
        time.sleep(0.1)
    assert not any(client.processing().values())
    assert not [k for k, v in client.who_has().items() if "_dask_chunk" in str(k)]


def test_an_unreachable_scheduler_is_one_line():
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"^cannot reach the Dask scheduler at tcp://127.0.0.1:9 "):
        make_executor(scheduler="tcp://127.0.0.1:9", timeout=1.0)
    assert time.perf_counter() - start < 30


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=200),
       st.integers(0, 7))
def test_realign_keeps_every_value_and_makes_fresh_arrays(values, offset):
    raw = np.zeros(len(values) * 8 + 8, np.uint8)
    shifted = raw[offset:offset + len(values) * 8].view(np.float64)   # any alignment
    shifted[:] = values
    obj = {"a": [shifted, (shifted, 3)], "b": shifted}
    out = _realign(obj, set())
    for arr in (out["a"][0], out["a"][1][0], out["b"]):
        assert arr.flags.owndata and arr.ctypes.data % 16 == 0
        assert arr.tobytes() == shifted.tobytes()
    assert float(np.sum(out["b"])) == float(np.sum(np.array(values)))


# ----------------------------------------------------------------------------- the engine on it
@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("executor")
    study = sim.simulate("tiny", run="study")
    other = sim.simulate("tiny", run="localize")
    sim.write_run(study, d / "study", progress=False)
    sim.write_run(other, d / "loc", progress=False)
    return study.camera, open_frames(d / "study" / "frames"), open_frames(d / "loc" / "frames")


def test_frames_go_to_the_cluster_as_files(tiny):
    camera, study, _ = tiny
    ref = frame_reference(study)
    assert isinstance(ref, FrameReference) and os.path.isabs(ref.path)
    assert np.array_equal(ref.read(7), study.read(7))
    sel = select_frames(study, [1, 4, 9])
    assert frame_reference(sel) == ref and len(sel) == 3
    assert [i for i, _ in sel] == [1, 4, 9]
    assert frame_reference([study.read(0)]) is None


def test_extraction_on_the_cluster_equals_serial(tiny, dask_executor):
    camera, study, _ = tiny
    a = extract_keyframes(study, camera, window=12, workers=1)
    b = extract_keyframes(study, camera, window=12, workers=dask_executor)
    c = extract_keyframes(study, camera, window=12, workers=2)
    for other in (b, c):
        assert np.array_equal(a.frame_indices, other.frame_indices)
        assert a.images.tobytes() == other.images.tobytes()
        for wa, wb in zip(a.windows, other.windows):
            assert wa.similarity.tobytes() == wb.similarity.tobytes()
        for la, lb in zip(a.links, other.links):
            assert (la is None) == (lb is None)
            if la is not None:
                assert np.asarray(la.relative_pose).tobytes() == \
                    np.asarray(lb.relative_pose).tobytes()


def _cached_frames():
    from kfcore.mapping import window_scorers

    return len(window_scorers._SLOT_FRAMES) + len(window_scorers._SLOT_KEYFRAME)


def test_the_workers_forget_a_finished_extraction(tiny, dask_executor):
    camera, study, _ = tiny
    extract_keyframes(select_frames(study, range(30)), camera, window=8, workers=dask_executor)
    deadline = time.time() + 20
    while time.time() < deadline:
        left = dask_executor.client.run(_cached_frames)
        if not any(left.values()):
            break
        time.sleep(0.2)
    assert len(left) == 2 and not any(left.values()), left


def test_frames_in_memory_cannot_go_to_the_cluster(tiny, dask_executor):
    camera, study, _ = tiny
    frames = [img for _, img in study][:10]
    with pytest.raises(ValueError, match="image folder"):
        extract_keyframes(frames, camera, window=5, workers=dask_executor)
    kmap = build_map(study, camera, window=12)
    with pytest.raises(ValueError, match="image folder"):
        localize_frames(Localizer(kmap), frames, workers=dask_executor)


def test_localization_and_pose_graph_on_the_cluster_equal_serial(tiny, dask_executor):
    camera, study, loc_frames = tiny
    kmap = build_map(study, camera, window=12)
    localizer = Localizer(kmap, shortlist=3)
    a = localize_frames(localizer, loc_frames, workers=1)
    b = localize_frames(localizer, loc_frames, workers=dask_executor)
    for name in ("frame_index", "poses", "similarities", "keyframe", "covariance"):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    assert list(a.status) == list(b.status) and a.localized.sum() > 10
    every = select_frames(loc_frames, range(0, len(loc_frames), 3))
    c = localize_frames(localizer, every, workers=dask_executor)
    assert np.array_equal(c.frame_index, a.frame_index[::3])
    assert c.poses.tobytes() == a.poses[::3].tobytes()

    from kfcore.matching.features import compute_features

    images = kmap.images
    feats = {n: compute_features(images[n], localizer.params) for n in range(len(images))}
    pairs = [(i, j) for j in range(len(images)) for i in range(j)]
    serial = _match_pairs(images, feats, camera, localizer.params, pairs, workers=1)
    remote = _match_pairs(images, feats, camera, localizer.params, pairs, workers=dask_executor)
    assert len(pairs) >= 8 and len(serial) == len(remote)
    for x, y in zip(serial, remote):
        assert (x is None) == (y is None)
        if x is not None:
            assert x[:3] == y[:3] and x[3].tobytes() == y[3].tobytes()


@pytest.fixture(scope="module")
def tilted_tiny(tmp_path_factory):
    """tiny seen by a camera tilted 3 deg behind paper-site-tilted's barrel lens, written to an image folder."""
    from kfcore.io import rectified_frames
    from kfcore.sim import load_scene

    raw = dict(load_scene("tiny").raw)
    raw["camera"] = dict(raw["camera"], tilt_deg=3.0, tilt_azimuth_deg=40.0, k1=-0.2, k2=0.03)
    run = sim.simulate(load_scene(raw), "study")
    d = tmp_path_factory.mktemp("tilted")
    sim.write_run(run, d / "study", progress=False)
    return run.camera, rectified_frames(open_frames(d / "study" / "frames"), run.camera)


def test_rectified_frames_go_to_the_cluster_as_files_and_are_rectified_there(tilted_tiny,
                                                                           dask_executor):
    camera, frames = tilted_tiny
    ref = frame_reference(frames)
    assert ref is not None and ref.camera == camera
    assert np.array_equal(ref.read(5), frames.read(5))          # rectified, as the source
    assert not np.array_equal(ref.read(5), frames.source.read(5))
    assert frame_reference(select_frames(frames, [2, 3])) == ref
    level = camera.level()
    a = extract_keyframes(frames, level, window=12, workers=1)
    b = extract_keyframes(frames, level, window=12, workers=dask_executor)
    assert np.array_equal(a.frame_indices, b.frame_indices) and len(a.frame_indices) > 2
    assert a.images.tobytes() == b.images.tobytes()


def test_raw_frames_of_a_camera_with_optics_are_refused_in_one_line(tilted_tiny):
    """build_map / localize_frames given a tilted camera and its unrectified frames: an error
    naming the problem, not a map of the wrong geometry."""
    camera, frames = tilted_tiny
    raw = frames.source
    with pytest.raises(ValueError, match="not rectified") as err:
        build_map(raw, camera, window=12)
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="not rectified"):
        build_map(select_frames(raw, range(20)), camera, window=12)
    import dataclasses
    other = dataclasses.replace(camera, tilt_deg=1.0)
    with pytest.raises(ValueError, match="another camera"):
        build_map(frames, other, window=12)
    kmap = build_map(select_frames(frames, range(40)), camera, window=12)
    assert kmap.camera == camera
    with pytest.raises(ValueError, match="localize_frames: .* not rectified"):
        localize_frames(Localizer(kmap), raw)
    run = localize_frames(Localizer(kmap), select_frames(frames, range(0, 40, 5)))
    assert run.localized.sum() >= 6
