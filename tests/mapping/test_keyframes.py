"""Keyframe extraction: the selection rule on hand-made curves, the streaming driver on
simulated video (serial == parallel, bounded look-ahead, breaks, end of video, cancel)."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from kfcore.mapping.keyframes import (REASON_BREAK, REASON_END, REASON_WINDOW_END, extract_keyframes,
                              iter_windows, select_next_keyframe)


# ----------------------------------------------------------------------------- the rule
def test_rule_picks_the_last_frame_above_half_s_max():
    s = [10, 9, 8, 6, 5, 4.9, 3, 2]          # S_max at 0, 0.5 * 10 = 5
    sel = select_next_keyframe(s, ratio=0.5)
    assert sel.offset == 4 and sel.s_max == 10 and sel.argmax == 0
    assert sel.reason == "last >= 0.5 S_max after S_max"


def test_rule_a_dip_that_recovers_does_not_end_the_keyframe():
    # a passing occluder: S dips below 0.5 S_max, then comes back
    s = [10, 9, 8, 3, 2, 8, 7, 6, 4, 1]
    assert select_next_keyframe(s, ratio=0.5).offset == 7


def test_rule_starts_from_the_maximum_not_from_the_start():
    # frames before S_max never count
    s = [9, 2, 10, 8, 6, 2, 1]
    sel = select_next_keyframe(s, ratio=0.5)
    assert sel.argmax == 2 and sel.offset == 4
    # nothing after S_max stays above: S_max's own frame
    assert select_next_keyframe([3, 10, 1, 1], ratio=0.5).offset == 1


def test_rule_window_end_when_nothing_falls_below():
    sel = select_next_keyframe([5, 6, 7, 6, 5], ratio=0.5, window=5)
    assert sel.offset == 4 and sel.reason == REASON_WINDOW_END


def test_rule_end_of_video_inside_a_short_window():
    sel = select_next_keyframe([5, 6, 7], ratio=0.5, window=50)
    assert sel.offset is None and sel.reason == REASON_END
    # but a drop inside a short window still gives a keyframe
    sel = select_next_keyframe([5, 6, 2], ratio=0.5, window=50)
    assert sel.offset == 1


def test_rule_break_and_empty():
    assert select_next_keyframe([0, 0, 0]).reason == REASON_BREAK
    assert select_next_keyframe([0, 0, 0]).offset is None
    assert select_next_keyframe([]).reason == REASON_END


def test_rule_ratio_changes_the_choice():
    s = [10, 8, 6, 4, 2]
    assert select_next_keyframe(s, ratio=0.5).offset == 2
    assert select_next_keyframe(s, ratio=0.7).offset == 1
    assert select_next_keyframe(s, ratio=0.3).offset == 3


@pytest.mark.parametrize("bad, match", [
    ([[1, 2]], "1-D"), ([1, float("nan")], "non-finite"), ([1, -1], "negative"),
])
def test_rule_bad_curves(bad, match):
    with pytest.raises(ValueError, match=match):
        select_next_keyframe(bad)


def test_rule_bad_ratio():
    with pytest.raises(ValueError, match="ratio"):
        select_next_keyframe([1, 2], ratio=0)
    with pytest.raises(ValueError, match="ratio"):
        select_next_keyframe([1, 2], ratio=1.5)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(0, 100, allow_nan=False), min_size=1, max_size=60),
       st.floats(0.05, 1.0), st.booleans())
def test_rule_properties(curve, ratio, complete):
    s = np.array(curve)
    window = len(s) if complete else len(s) + 5
    sel = select_next_keyframe(s, ratio=ratio, window=window)
    if s.max() <= 0:
        assert sel.reason == REASON_BREAK and sel.offset is None
        return
    i_max = int(np.argmax(s))
    thr = ratio * s.max()
    # brute force: the last frame from S_max on that is >= thr
    last = max(j for j in range(i_max, len(s)) if s[j] >= thr)
    fell = any(s[j] < thr for j in range(i_max + 1, len(s)))
    if fell:
        assert sel.offset == last
        assert s[sel.offset] >= thr and (s[sel.offset + 1:] < thr).all()
        assert sel.offset >= i_max
    elif complete:
        assert sel.offset == len(s) - 1 and sel.reason == REASON_WINDOW_END
    else:
        assert sel.offset is None and sel.reason == REASON_END


# ----------------------------------------------------------------------------- the driver
@pytest.fixture(scope="module")
def tiny():
    from kfcore import sim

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
    import multiprocessing as mp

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
    with pytest.raises(ValueError, match="160x120 but the camera is 320x240"):
        extract_keyframes([frames[0], frames[1][:120, :160]], cam, window=3)
    with pytest.raises(ValueError, match="NaN|finite"):
        bad = frames[1].astype(float)
        bad[0, 0] = np.nan
        extract_keyframes([frames[0], bad], cam, window=3)
