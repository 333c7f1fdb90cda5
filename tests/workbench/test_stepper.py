"""StepperState: stepping keyframe extraction, running to the end, cancelling."""

from __future__ import annotations

import threading

import numpy as np

from workbench.state import StepperState


def test_forward_back_and_replay(session, demo_map):
    st = StepperState(session)
    assert st.current is None and st.position == -1
    assert st.forward()
    first = st.current
    assert first.frame_index == 0 and first.keyframe == 0
    w = first.window
    assert len(w.frame_indices) == min(session.window, session.n_frames - 1)
    assert np.isclose(w.s_max, w.similarity.max())
    # the chosen frame is the map builder's second keyframe (same rule, same frames)
    assert w.chosen_frame == int(demo_map.frame_indices[1])
    assert st.forward()
    assert st.current.frame_index == w.chosen_frame
    assert st.keyframes == [int(k) for k in demo_map.frame_indices[:2]]
    assert st.back() and st.current is first
    assert not st.back()                       # already at the first step
    n = st.n_steps
    assert st.forward() and st.n_steps == n    # replayed, not recomputed
    assert st.current.frame_index == int(demo_map.frame_indices[1])


def test_run_to_end_finds_the_maps_keyframes(session, demo_map):
    st = StepperState(session)
    done = threading.Event()
    st.run_to_end(wait=True, on_done=done.set)
    assert done.is_set() and not st.running
    assert st.finished and st.progress == 1.0
    assert st.all_keyframes == [int(k) for k in demo_map.frame_indices]
    for step, win in zip(st.steps, demo_map.windows):
        np.testing.assert_array_equal(step.window.frame_indices, win.frame_indices)
        np.testing.assert_allclose(step.window.similarity, win.similarity)
        assert step.window.reason == win.reason
    assert st.position == len(st.steps) - 1
    assert not st.forward() and "end" in st.message


def test_cancel_stops_a_run_and_keeps_the_steps(session, demo_map):
    assert len(demo_map) >= 3
    st = StepperState(session)
    # press cancel (from the page's thread) as soon as the second keyframe is found
    st.param.watch(lambda e: st.cancel(wait=False) if e.new == 2 else None, "n_steps")
    st.run_to_end(wait=True)
    assert not st.running and not st.finished
    assert st.n_steps == 2 and "cancelled after 2 keyframes" in st.message
    assert st.all_keyframes == [int(k) for k in demo_map.frame_indices[:2]]
    assert st.forward()                          # stepping resumes where it stopped
    assert st.current.frame_index == int(demo_map.frame_indices[2])


def test_parameter_change_restarts_the_extraction(session):
    st = StepperState(session)
    st.forward()
    assert st.n_steps == 1
    session.window = 10
    assert st.n_steps == 0 and st.current is None
    st.forward()
    assert len(st.current.window.frame_indices) == 10


def test_forward_is_refused_while_running(session):
    st = StepperState(session)
    st.run_to_end()
    try:
        if st.running:
            assert not st.forward()
            assert "cancel" in st.message
    finally:
        st.cancel()
