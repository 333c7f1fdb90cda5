"""Real-browser fixtures: `panel serve apps/workbench.py` on 127.0.0.1 and Debian's chromium.

The server is started once per test session on a free port, on a private copy
of the `tiny` demo map (built into a private cache), and its whole process
group is stopped at the end. Chromium is Debian's (/usr/bin/chromium) driven
by Playwright's own driver; nothing is downloaded.
"""

from __future__ import annotations

from pathlib import Path
import shutil
import sys

from playwright.sync_api import sync_playwright
import pytest

from workbench.demo_data import ensure_demo

sys.path.insert(0, str(Path(__file__).resolve().parent))

from server_util import CHROMIUM, CHROMIUM_ARGS, Server, start_server, stop_server  # noqa: E402,F401


@pytest.fixture(scope="session")
def browser_demo(tmp_path_factory):
    """The `tiny` demo in a private cache, and a copy of its map that tests may annotate."""
    cache = tmp_path_factory.mktemp("kfmap-browser-cache")
    demo = ensure_demo("tiny", cache=cache, progress=lambda *a: None)
    work = tmp_path_factory.mktemp("kfmap-browser-map")
    map_copy = work / "annotated.zarr"
    shutil.copytree(demo.map_path, map_copy)
    return cache, demo, map_copy


@pytest.fixture(scope="session")
def server(browser_demo, tmp_path_factory):
    cache, demo, map_copy = browser_demo
    log = tmp_path_factory.mktemp("kfmap-serve") / "serve.log"
    proc, base = start_server(map_copy, cache, log)
    try:
        yield Server(base, map_copy, demo, log)
    finally:
        stop_server(proc)


@pytest.fixture(scope="session")
def browser():
    if not CHROMIUM.exists():
        pytest.skip("Debian's chromium is not installed at /usr/bin/chromium "
                    "(scripts/test installs it with apt)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


class Page:
    """A page with its console errors collected."""

    def __init__(self, page):
        self.page = page
        self.errors: list[str] = []
        page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: self.errors.append(f"page error: {e}"))


@pytest.fixture
def new_page(browser):
    """``new_page()`` -> Page in a fresh browser context (its own cookies / session)."""
    contexts = []

    def make():
        ctx = browser.new_context(viewport={"width": 1500, "height": 1100})
        contexts.append(ctx)
        return Page(ctx.new_page())

    yield make
    for c in contexts:
        c.close()
