"""Shared fixtures: where ../shared is, the real images, artifacts."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
REAL_PAIRS = SHARED / "data" / "real" / "ceiling_pairs"
ARTIFACTS = REPO / "tests" / "artifacts"


@pytest.fixture(scope="session")
def real_pairs_dir() -> Path:
    """The real ceiling images of ../shared; skipped (with the reason) on a clone without it."""
    if not (REAL_PAIRS / "pg1.png").is_file():
        pytest.skip(f"real images not found at {REAL_PAIRS} (this clone has no ../shared beside it)")
    return REAL_PAIRS


@pytest.fixture(scope="session")
def artifacts_dir() -> Path:
    """Folder for screenshots and reports the tests leave behind for a person to look at."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    return ARTIFACTS


@pytest.fixture(scope="module")
def cluster():
    """A ``dask.distributed.LocalCluster`` of 2 worker processes (one thread each) on
    127.0.0.1 for the tests of one module; closed after them."""
    distributed = pytest.importorskip("distributed")
    cl = distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                                  processes=True, dashboard_address=":0")
    try:
        yield cl
    finally:
        cl.close()


@pytest.fixture(scope="session")
def demo(tmp_path_factory):
    """The `tiny` demo of the workbench (study + localize runs, map), built once into a private cache."""
    from workbench.demo_data import ensure_demo

    cache = tmp_path_factory.mktemp("kfmap-cache")
    return ensure_demo("tiny", cache=cache, progress=lambda *a: None)


# Hypothesis: a fixed, reproducible search under CI (CI=true); the usual
# randomised search elsewhere, so developers keep finding new cases.
import os as _os

from hypothesis import settings as _settings

_settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
_settings.register_profile("dev", deadline=None)
_settings.load_profile("ci" if _os.environ.get("CI") else "dev")

# Hypothesis (6.13x and later) also draws values from the literals of the project's own loaded
# modules: a derandomized run then tries other examples after any code change, even one that
# touches no tested path, and which modules a test run happened to import changes them too.
# CI must run the same examples for the same tests, so the local constants are turned off
# there (internal API: if it moves, the examples merely depend on the code again).
if _os.environ.get("CI"):
    try:
        from hypothesis.internal.conjecture import providers as _providers

        _empty = _providers._local_constants
        _providers._get_local_constants = lambda: _empty
    except (ImportError, AttributeError):  # pragma: no cover - another hypothesis version
        pass
