"""Issue #11, part 5, in a real browser: a merged map's sessions, their legend, accept / reject.

The merged map (tests/workbench/merged_map.py: the `tiny` demo's study map and its
localize run's map) is written inside the served folder and opened by ``?map=``; the
map tab's legend names each session's source; rejecting, then accepting, the placed
session is stored in the map store and shown at once.
"""

from __future__ import annotations

from pathlib import Path
import sys
import time
from urllib.parse import quote

import pytest
from playwright.sync_api import expect

from kfcore import Annotations

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "workbench"))
from merged_map import SOURCES, make_merged_map  # noqa: E402
from test_workbench_browser import ACTION_TIMEOUT, open_workbench, show_tab  # noqa: E402

pytestmark = pytest.mark.browser


def test_a_merged_map_shows_its_sessions_and_a_placement_is_rejected(server, new_page,
                                                                     artifacts_dir):
    folder = server.map_path.parent / f"merged-{int(time.time() * 1000) % 100000}"
    folder.mkdir()
    merged = make_merged_map(server.demo, folder)
    p = new_page()
    pg = p.page
    rel = merged.relative_to(server.map_path.parent)
    open_workbench(pg, server.url("?map=" + quote(str(rel), safe="")))
    expect(pg.locator(".kf-header")).to_contain_text(merged.name, timeout=ACTION_TIMEOUT)
    show_tab(pg, "Map")
    legend = pg.locator(".kf-session-legend")
    for source in SOURCES:
        expect(legend).to_contain_text(source, timeout=ACTION_TIMEOUT)
    session1 = legend.locator(".kf-session-1")
    expect(session1).to_contain_text("placed")
    expect(session1).to_contain_text("not reviewed")
    expect(session1).to_contain_text("cross-map links")
    pg.locator(".kf-session-note input").fill("the corridor is not there")
    pg.locator(".kf-session-reject button").click()
    expect(session1).to_contain_text("REJECTED", timeout=ACTION_TIMEOUT)
    expect(session1).to_contain_text("the corridor is not there")
    expect(pg.locator(".kf-session-status")).to_contain_text("placement of session 1 rejected")
    stored = Annotations(merged).placement_decisions()
    assert stored[1]["accepted"] is False and stored[1]["note"] == "the corridor is not there"
    pg.locator(".kf-plot-map canvas").first.scroll_into_view_if_needed()
    pg.wait_for_timeout(1000)
    pg.screenshot(path=str(artifacts_dir / "workbench_sessions_rejected.png"), full_page=True)
    pg.locator(".kf-session-note input").fill("")
    pg.locator(".kf-session-accept button").click()
    expect(session1).to_contain_text("accepted", timeout=ACTION_TIMEOUT)
    assert Annotations(merged).placement_decisions()[1]["accepted"] is True
    assert p.errors == [], p.errors
