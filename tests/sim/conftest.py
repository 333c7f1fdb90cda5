"""Fixtures of the simulator tests."""

from __future__ import annotations

import pytest

from sim_scenes import hall_data


@pytest.fixture
def scene_data():
    """A fresh copy of a valid scene description (a big hall and a side corridor)."""
    return hall_data()
