"""Fixtures of the headless workbench tests, over the `tiny` demo of ``tests/conftest.py``."""

from __future__ import annotations

import shutil

import pytest

from kfcore import load_map
from workbench.state import Session


@pytest.fixture(scope="session")
def demo_map(demo):
    return load_map(demo.map_path)


@pytest.fixture
def map_copy(demo, tmp_path):
    """A private copy of the demo map (tests that write annotations use it)."""
    dst = tmp_path / "map.zarr"
    shutil.copytree(demo.map_path, dst)
    return dst


@pytest.fixture
def session(demo):
    return Session.from_path(demo.study, map_path=demo.map_path)
