"""Keyframe extraction (kfcore.mapping.keyframes): the streaming driver on simulated video
(serial == parallel, bounded look-ahead, breaks, end of video, cancel)."""

from __future__ import annotations

import multiprocessing as mp
import threading

import numpy as np
import pytest

from kfcore import sim
from kfcore.mapping.keyframe_selection import REASON_BREAK, REASON_END, select_next_keyframe
from kfcore.mapping.keyframes import extract_keyframes, iter_windows


# ----------------------------------------------------------------------------- the driver
@pytest.fixture(scope="module")
def tiny():
    run = sim.simulate("tiny", run="study")
    frames = [run.render(i) for i in range(len(run))]
    return run, frames


def test_extraction_on_tiny_follows_the_rule_and_keeps_every_window(tiny):
    run, frames = tiny
    ex = extract_keyframes(frames[:45], run.camera, window=12, ratio=0.5)
    assert ex.frame_indices[0] == 0
    assert len(ex.windows) == len(ex)
    assert (np.diff(ex.frame_indices) >= 1).all() and (np.diff(ex.frame_indices) <= 12).all()
    for n, w in enumerate(ex.windows):
        kf = ex.frame_indices[n]
        # each window compares the keyframe with the next frames, in order
        assert w.frame_indices.tolist() == list(range(kf + 1, min(kf + 13, 45)))
        sel = select_next_keyframe(w.similarity, ratio=0.5,
                                   window=12 if w.frame_indices.size == 12 else 10 ** 6)
        if n + 1 < len(ex):
            assert w.chosen_frame == ex.frame_indices[n + 1]
            assert w.chosen_frame == w.frame_indices[sel.offset]
            assert ex.links[n] is not None and ex.links[n].frame_index == w.chosen_frame
            assert ex.links[n].relative_pose is not None
    assert ex.windows[-1].chosen_frame is None
    assert ex.windows[-1].reason == REASON_END
    assert not ex.cancelled and ex.frames_read == 45


def test_parallel_extraction_is_identical_to_serial(tiny):
    run, frames = tiny
    a = extract_keyframes(frames[:40], run.camera, window=10, workers=1)
    b = extract_keyframes(frames[:40], run.camera, window=10, workers=2)
    assert np.array_equal(a.frame_indices, b.frame_indices)
    assert np.array_equal(a.images, b.images)
    for wa, wb in zip(a.windows, b.windows, strict=True):
        assert np.array_equal(wa.frame_indices, wb.frame_indices)
        assert np.array_equal(wa.similarity, wb.similarity)       # bit for bit
        assert (wa.chosen_frame, wa.reason) == (wb.chosen_frame, wb.reason)
    for la, lb in zip(a.links, b.links, strict=True):
        assert np.array_equal(la.relative_pose, lb.relative_pose)
        assert (la.n_points, la.residual_px) == (lb.n_points, lb.residual_px)


def test_driver_reads_at_most_one_window_ahead(tiny):
    run, frames = tiny
    read = []

    def source():
        for i, f in enumerate(frames[:40]):
            read.append(i)
            yield i, f

    W = 8
    for step in iter_windows(source(), run.camera, window=W):
        # when a keyframe's step is produced, nothing beyond its window was read
        assert len(read) <= step.frame_index + W + 1
        assert step.frames_read == len(read)


def test_break_starts_a_new_segment_after_flat_frames(tiny):
    run, frames = tiny
    flat = np.full_like(frames[0], 128)
    # room start, a covered camera, then the far end of the corridor (no overlap)
    seq = frames[:8] + [flat] * 4 + frames[70:80]
    ex = extract_keyframes(seq, run.camera, window=6)
    assert ex.segments[0] == 0 and ex.segments.max() >= 1
    breaks = [w for w in ex.windows if w.reason == REASON_BREAK]
    assert breaks and all(w.chosen_frame is None and w.s_max == 0 for w in breaks)
    first_new = int(np.flatnonzero(ex.segments == 1)[0])
    assert ex.frame_indices[first_new] == 12          # the first frame after the flat ones
    assert ex.links[first_new - 1] is None


def test_progress_and_cancel(tiny):
    run, frames = tiny
    calls = []
    cancel = threading.Event()

    def progress(done, total):
        calls.append((done, total))
        if len(calls) == 2:
            cancel.set()

    ex = extract_keyframes(frames[:40], run.camera, window=6, progress=progress, cancel=cancel)
    assert ex.cancelled and len(ex) == 2 and len(calls) == 2
    assert calls[0][1] == 40 and calls[0][0] < calls[1][0] <= 40


def test_cancel_with_workers_stops_them(tiny):
    run, frames = tiny
    cancel = threading.Event()
    cancel.set()
    ex = extract_keyframes(frames[:30], run.camera, window=6, workers=2, cancel=cancel)
    assert ex.cancelled and len(ex) == 1
    assert not [p for p in mp.active_children() if p.is_alive()]


def test_bad_inputs(tiny):
    run, frames = tiny
    cam = run.camera
    with pytest.raises(ValueError, match="empty"):
        extract_keyframes([], cam)
    with pytest.raises(ValueError, match="window"):
        extract_keyframes(frames[:3], cam, window=0)
    with pytest.raises(ValueError, match="workers"):
        extract_keyframes(frames[:3], cam, workers=0)
    with pytest.raises(ValueError, match="160 x 120 pixels but the camera is 320 x 240"):
        extract_keyframes([frames[0], frames[1][:120, :160]], cam, window=3)
    with pytest.raises(ValueError, match="NaN|finite"):
        bad = frames[1].astype(float)
        bad[0, 0] = np.nan
        extract_keyframes([frames[0], bad], cam, window=3)

