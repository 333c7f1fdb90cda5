"""The keyframe selection rule (kfcore.mapping.keyframe_selection) on hand-made curves."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from kfcore.mapping.keyframe_selection import (REASON_BREAK, REASON_END, REASON_WINDOW_END,
                                               select_next_keyframe)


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
