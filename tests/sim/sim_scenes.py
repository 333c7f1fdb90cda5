"""Small scene descriptions built in code for the simulator tests."""

from __future__ import annotations

import copy

BASE = {
    "name": "test-hall",
    "ceiling_height": 2.6,
    "camera": {"height": 0.15, "fov_deg": 100},
    "spaces": [
        {"name": "hall", "kind": "room", "rect": [0.0, 0.0, 16.0, 12.0],
         "ceiling": {"texture": "gravel", "tile": 2.0},
         "walls": {"texture": "grass", "tint": 0.5},
         "ceiling_objects": [{"model": "square_lamp", "at": [8.0, 6.0]},
                             {"model": "ac_outlet", "at": [9.5, 6.5], "angle_deg": 20},
                             {"model": "smoke_detector", "at": [7.0, 5.2]}]},
        {"name": "side", "kind": "corridor", "rect": [16.0, 5.0, 20.0, 7.0],
         "ceiling": {"texture": "brick"}, "walls": {"texture": "page"}},
    ],
    "doorways": [{"between": ["hall", "side"], "at": [16.0, 6.0], "width": 1.0, "height": 2.0}],
    "runs": {"study": {"fps": 3, "start": [6.0, 6.0, 0],
                       "path": [{"goto": [10.0, 6.0]}, {"turn": 90}, {"goto": [10.0, 8.0]}]}},
}


def hall_data() -> dict:
    """A fresh copy of a valid scene description (a 16 m x 12 m hall and a side corridor)."""
    return copy.deepcopy(BASE)
