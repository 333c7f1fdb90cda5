"""End to end in a real browser: chromium against `panel serve apps/workbench.py`."""

from __future__ import annotations

from pathlib import Path
import re
import sys
import time
from urllib.parse import quote

import cv2
import numpy as np
import pytest
from playwright.sync_api import expect

from kfcore import Annotations

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "workbench"))
from hostile_map import HOSTILE_NAME, PAYLOADS, XSS, make_hostile_map  # noqa: E402

pytestmark = pytest.mark.browser

LOAD_TIMEOUT = 90_000     # ms: first page of a loaded 2-core machine
ACTION_TIMEOUT = 60_000


def open_workbench(pg, url):
    pg.goto(url)
    expect(pg.locator(".kf-similarity .kf-S")).to_contain_text("S =", timeout=LOAD_TIMEOUT)


def show_tab(pg, name):
    pg.locator(".kf-tabs").get_by_text(name, exact=True).first.click()


def s_value(pg) -> float:
    return float(re.search(r"S = ([0-9.]+)", pg.locator(".kf-similarity .kf-S").inner_text())
                 .group(1))


def blue_pixels(png: bytes) -> int:
    """Pixels of the similarity curve's blue (#1f77b4) in a screenshot."""
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR).astype(int)
    b, g, r = img[..., 0], img[..., 1], img[..., 2]
    return int(((abs(r - 31) < 30) & (abs(g - 119) < 30) & (abs(b - 180) < 30)).sum())


def set_number(pg, css, value):
    box = pg.locator(f"{css} input").first
    box.fill(str(value))
    box.press("Enter")


def test_app_loads_without_console_errors(server, new_page, artifacts_dir):
    p = new_page()
    open_workbench(p.page, server.url())
    expect(p.page.locator(".kf-header")).to_contain_text(server.map_path.name)
    p.page.wait_for_timeout(1500)        # let every figure draw
    p.page.screenshot(path=str(artifacts_dir / "workbench_pair_inspector.png"), full_page=True)
    assert p.errors == [], p.errors


def test_pair_inspector_shows_S_and_follows_a_parameter(server, new_page, artifacts_dir):
    p = new_page()
    pg = p.page
    open_workbench(pg, server.url())
    set_number(pg, ".kf-frame-a", 3)
    expect(pg.locator(".kf-similarity")).to_contain_text("A = frame 3", timeout=ACTION_TIMEOUT)
    set_number(pg, ".kf-frame-b", 12)
    expect(pg.locator(".kf-similarity")).to_contain_text("A = frame 3, B = frame 12",
                                                         timeout=ACTION_TIMEOUT)
    s_before = s_value(pg)
    assert s_before > 0
    text_before = pg.locator(".kf-similarity .kf-S").inner_text()
    set_number(pg, ".kf-param-block-shape", "(8, 8)")   # (rows, columns) of a subblock
    expect(pg.locator(".kf-similarity .kf-S")).not_to_have_text(text_before,
                                                                timeout=ACTION_TIMEOUT)
    s_after = s_value(pg)
    assert s_after != s_before
    # the figures follow: the block grid's title gives the new count of blocks
    expect(pg.locator(".kf-stage-details")).to_contain_text("8x8 px", timeout=ACTION_TIMEOUT)
    pg.wait_for_timeout(1500)
    pg.screenshot(path=str(artifacts_dir / "workbench_pair_inspector_8px.png"), full_page=True)
    assert p.errors == [], p.errors


def test_keyframe_stepper_steps_and_redraws_the_curve(server, new_page, artifacts_dir):
    p = new_page()
    pg = p.page
    open_workbench(pg, server.url())
    show_tab(pg, "Keyframe stepper")
    status = pg.locator(".kf-stepper-status")
    expect(status).to_contain_text("Press", timeout=ACTION_TIMEOUT)
    curve = pg.locator(".kf-plot-curve")
    expect(curve.locator("canvas").first).to_be_visible(timeout=ACTION_TIMEOUT)
    pg.wait_for_timeout(800)
    empty_curve = curve.screenshot()
    pg.locator(".kf-step-forward button").click()
    expect(status).to_contain_text("keyframe 0", timeout=ACTION_TIMEOUT)
    nxt = int(pg.locator(".kf-stepper-status .kf-next-keyframe").inner_text().split()[-1])
    pg.wait_for_timeout(1200)
    first_curve = curve.screenshot()
    assert first_curve != empty_curve
    # the curve itself is drawn (not just a new title): many more pixels of its blue
    assert blue_pixels(first_curve) > blue_pixels(empty_curve) + 300
    pg.locator(".kf-step-forward button").click()
    expect(status).to_contain_text(f"keyframe 1 = frame {nxt}", timeout=ACTION_TIMEOUT)
    pg.wait_for_timeout(1200)
    assert curve.screenshot() != first_curve            # the curve of the new window
    pg.screenshot(path=str(artifacts_dir / "workbench_keyframe_stepper.png"), full_page=True)
    pg.locator(".kf-step-back button").click()
    expect(status).to_contain_text("keyframe 0 = frame 0", timeout=ACTION_TIMEOUT)
    assert p.errors == [], p.errors


def test_annotation_survives_reload_and_shows_in_a_second_context(server, new_page,
                                                                  artifacts_dir):
    label = f"corridor-{int(time.time() * 1000) % 100000}"
    a = new_page()
    pg = a.page
    open_workbench(pg, server.url())
    show_tab(pg, "Annotations")
    set_number(pg, ".kf-ann-keyframe", 1)
    pg.locator(".kf-label-input input").fill(label)
    pg.locator(".kf-label-set button").click()
    table = pg.locator(".kf-ann-table")
    expect(table).to_contain_text(label, timeout=ACTION_TIMEOUT)
    pg.locator(".kf-note-input textarea").fill("lamp above the door flickers")
    pg.locator(".kf-note-add button").click()
    expect(table).to_contain_text("lamp above the door flickers", timeout=ACTION_TIMEOUT)
    pg.screenshot(path=str(artifacts_dir / "workbench_annotations.png"), full_page=True)
    # after a reload (a new server session reading the store)
    pg.reload()
    expect(pg.locator(".kf-similarity .kf-S")).to_contain_text("S =", timeout=LOAD_TIMEOUT)
    show_tab(pg, "Annotations")
    expect(pg.locator(".kf-ann-table")).to_contain_text(label, timeout=ACTION_TIMEOUT)
    # in a second browser context, which adds its own note; nothing of either is lost
    b = new_page()
    open_workbench(b.page, server.url())
    show_tab(b.page, "Annotations")
    expect(b.page.locator(".kf-ann-table")).to_contain_text(label, timeout=ACTION_TIMEOUT)
    b.page.locator(".kf-note-input textarea").fill("second reviewer was here")
    b.page.locator(".kf-note-add button").click()
    expect(b.page.locator(".kf-ann-table")).to_contain_text("second reviewer was here",
                                                           timeout=ACTION_TIMEOUT)
    # the first page picks it up by itself (periodic re-read of the store)
    expect(pg.locator(".kf-ann-table")).to_contain_text("second reviewer was here",
                                                       timeout=ACTION_TIMEOUT)
    ann = Annotations(server.map_path)
    assert ann.labels()[1] == label
    assert {"lamp above the door flickers", "second reviewer was here"} <= {
        n["text"] for n in ann.notes()}
    assert a.errors == [] and b.errors == [], (a.errors, b.errors)


def test_bad_map_path_shows_the_message(server, new_page, artifacts_dir):
    p = new_page()
    pg = p.page
    open_workbench(pg, server.url())
    show_tab(pg, "Maps")
    pg.locator(".kf-open-path input").fill("/no/such/place/map.zarr")
    pg.locator(".kf-open button").click()
    msg = pg.locator(".kf-map-message")
    expect(msg).to_contain_text("cannot open /no/such/place/map.zarr", timeout=ACTION_TIMEOUT)
    expect(pg.locator(".kf-map-info")).to_contain_text(server.map_path.name)   # map kept
    # outside the served folder: one message, whether the place exists or not
    pg.locator(".kf-open-path input").fill("/etc/passwd")
    pg.locator(".kf-open button").click()
    expect(msg).to_contain_text("cannot open /etc/passwd: outside the served folder",
                                timeout=ACTION_TIMEOUT)
    pg.screenshot(path=str(artifacts_dir / "workbench_maps_bad_path.png"), full_page=True)
    # a bad ?map= in the URL: the demo opens, with the message at the top
    q = new_page()
    open_workbench(q.page, server.url("?map=/no/such/other.zarr"))
    expect(q.page.locator(".kf-app-message")).to_contain_text("cannot open /no/such/other.zarr",
                                                             timeout=ACTION_TIMEOUT)
    assert "Traceback" not in q.page.content()
    q.page.screenshot(path=str(artifacts_dir / "workbench_bad_map_url.png"), full_page=True)
    assert p.errors == [] and q.errors == [], (p.errors, q.errors)


def test_screenshots_of_the_map_and_similarity_views(server, new_page, artifacts_dir):
    p = new_page()
    pg = p.page
    open_workbench(pg, server.url())
    show_tab(pg, "Map")
    expect(pg.locator(".kf-keyframe-info")).to_contain_text("keyframe 0", timeout=ACTION_TIMEOUT)
    set_number(pg, ".kf-map-keyframe", 2)
    expect(pg.locator(".kf-keyframe-info")).to_contain_text("keyframe 2", timeout=ACTION_TIMEOUT)
    pg.locator(".kf-localize button").click()
    expect(pg.locator(".kf-localize-status")).to_contain_text("frames localized",
                                                              timeout=180_000)
    pg.wait_for_timeout(1500)
    pg.screenshot(path=str(artifacts_dir / "workbench_map.png"), full_page=True)
    show_tab(pg, "Similarity to keyframes")
    set_number(pg, ".kf-sim-frame", 20)
    expect(pg.locator(".kf-sim-status")).to_contain_text("frame 20", timeout=ACTION_TIMEOUT)
    expect(pg.locator(".kf-sim-status")).to_contain_text("best keyframe", timeout=ACTION_TIMEOUT)
    pg.wait_for_timeout(1000)
    pg.screenshot(path=str(artifacts_dir / "workbench_similarity.png"), full_page=True)
    assert p.errors == [], p.errors


def test_sign_placed_by_clicking_the_keyframe_image(server, new_page, artifacts_dir):
    p = new_page()
    pg = p.page
    open_workbench(pg, server.url())
    show_tab(pg, "Annotations")
    name = f"exit-{int(time.time() * 1000) % 100000}"
    pg.locator(".kf-sign-name input").fill(name)
    pg.locator(".kf-sign-name input").press("Enter")
    canvas = pg.locator(".kf-plot-ann-keyframe canvas").first
    expect(canvas).to_be_visible(timeout=ACTION_TIMEOUT)
    pg.wait_for_timeout(800)
    box = canvas.bounding_box()
    pg.mouse.click(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    expect(pg.locator(".kf-ann-table")).to_contain_text(name, timeout=ACTION_TIMEOUT)
    sign = [s for s in Annotations(server.map_path).signs() if s["name"] == name][0]
    assert sign["keyframe"] == 0 and sign["u"] is not None
    assert 0 <= sign["u"] < 320 and 0 <= sign["v"] < 240
    pg.wait_for_timeout(800)
    pg.screenshot(path=str(artifacts_dir / "workbench_sign_placed.png"), full_page=True)
    assert p.errors == [], p.errors


def test_run_to_end_keeps_the_page_responsive_and_can_be_cancelled(server, new_page,
                                                                   artifacts_dir):
    p = new_page()
    pg = p.page
    open_workbench(pg, server.url())
    show_tab(pg, "Keyframe stepper")
    status = pg.locator(".kf-stepper-status")
    expect(status).to_contain_text("Press", timeout=ACTION_TIMEOUT)
    pg.locator(".kf-run-end button").click()
    expect(status).to_contain_text("running to the end", timeout=ACTION_TIMEOUT)
    # while it runs, the pair inspector still answers
    show_tab(pg, "Pair inspector")
    set_number(pg, ".kf-frame-b", 7)
    expect(pg.locator(".kf-similarity")).to_contain_text("B = frame 7", timeout=ACTION_TIMEOUT)
    show_tab(pg, "Keyframe stepper")
    cancel = pg.locator(".kf-cancel button")
    if cancel.is_enabled():
        cancel.click()
    expect(status).to_contain_text(re.compile(r"cancelled after \d+ keyframes|done: \d+ keyframes"),
                                   timeout=ACTION_TIMEOUT)
    expect(pg.locator(".kf-run-end button")).to_be_enabled(timeout=ACTION_TIMEOUT)
    pg.wait_for_timeout(800)
    pg.screenshot(path=str(artifacts_dir / "workbench_run_to_end.png"), full_page=True)
    assert p.errors == [], p.errors


def test_a_hostile_shared_map_runs_no_script(server, new_page, artifacts_dir):
    """A map with HTML in its name, provenance and every annotation kind (valid and malformed),
    opened by ?map= inside the served folder: no dialog, no <img>, the text shown literally."""
    folder = server.map_path.parent / f"shared-{int(time.time() * 1000) % 100000}"
    folder.mkdir()
    hostile = make_hostile_map(server.demo.map_path, folder)
    p = new_page()
    pg = p.page
    dialogs = []
    pg.on("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))
    rel = hostile.path.relative_to(server.map_path.parent)
    open_workbench(pg, server.url("?map=" + quote(str(rel), safe="")))
    expect(pg.locator(".kf-header")).to_contain_text(HOSTILE_NAME, timeout=ACTION_TIMEOUT)
    show_tab(pg, "Annotations")
    table = pg.locator(".kf-ann-table")
    expect(table).to_contain_text(f"{hostile.n_malformed} malformed annotation items skipped",
                                  timeout=ACTION_TIMEOUT)
    for payload in PAYLOADS:                      # label, sign names, notes: as text
        expect(table).to_contain_text(payload, timeout=ACTION_TIMEOUT)
    expect(table).to_contain_text(f"annotations/notes/{XSS}")       # a malformed item's folder
    # what a user types is text too
    pg.locator(".kf-note-input textarea").fill(PAYLOADS[1] + " typed")
    pg.locator(".kf-note-add button").click()
    expect(table).to_contain_text(PAYLOADS[1] + " typed", timeout=ACTION_TIMEOUT)
    show_tab(pg, "Maps")
    expect(pg.locator(".kf-map-info")).to_contain_text(PAYLOADS[1], timeout=ACTION_TIMEOUT)
    expect(pg.locator(".kf-map-info")).to_contain_text(PAYLOADS[2])
    pg.wait_for_timeout(2000)                     # time for any script to have run
    pg.screenshot(path=str(artifacts_dir / "workbench_hostile_map.png"), full_page=True)
    assert dialogs == [], dialogs
    assert pg.locator("img[src='x'], img[src='y'], svg[onload]").count() == 0
    assert p.errors == [], p.errors


def test_localization_by_status_and_the_runner_up_pair(server, new_page, artifacts_dir):
    """Issue #13: the frames of a run by status (legend of the three), and a chosen frame's
    best and runner-up keyframe side by side, each with its S, and the status line."""
    p = new_page()
    pg = p.page
    open_workbench(pg, server.url())
    show_tab(pg, "Map")
    pg.locator(".kf-localize button").click()
    expect(pg.locator(".kf-localize-status")).to_contain_text("frames localized",
                                                              timeout=180_000)
    legend = pg.locator(".kf-status-legend")
    expect(legend).to_contain_text(re.compile(r"(^|[^t] )localized \(\d+, at the pose\)"),
                                   timeout=ACTION_TIMEOUT)
    expect(legend).to_contain_text(re.compile(r"ambiguous \(\d+, hollow, at the best guess\)"))
    expect(legend).to_contain_text(re.compile(r"not localized \(\d+, at the true position\)"))
    set_number(pg, ".kf-loc-frame", 20)
    line = pg.locator(".kf-loc-status-line")
    expect(line).to_contain_text("frame 20:", timeout=ACTION_TIMEOUT)
    expect(line).to_contain_text(re.compile(r"best keyframe \d+ S = [0-9.]+"))
    best, runner_up = pg.locator(".kf-pair-best"), pg.locator(".kf-pair-runner-up")
    expect(best).to_contain_text(re.compile(r"best: keyframe \d+, S = [0-9.]+"),
                                 timeout=ACTION_TIMEOUT)
    expect(runner_up).to_contain_text(re.compile(r"runner-up: (keyframe \d+, S = [0-9.]+, "
                                                 r"ratio [0-9.]+|none \(no other place)"))
    expect(pg.locator(".kf-pair-frame")).to_contain_text("frame 20")
    # side by side: the frame, then the best, then the runner-up, on one row
    boxes = [pg.locator(f".kf-plot-pair-{r} canvas").first for r in ("frame", "best",
                                                                       "runner-up")]
    for b in boxes:
        expect(b).to_be_visible(timeout=ACTION_TIMEOUT)
    (f, b, r) = [b.bounding_box() for b in boxes]

    def shared_height(u, v):
        return min(u["y"] + u["height"], v["y"] + v["height"]) - max(u["y"], v["y"])

    # one row (each pair of images shares most of its height), left to right
    assert shared_height(f, b) > 0.8 * b["height"] and shared_height(b, r) > 0.8 * b["height"], (
        f, b, r)
    assert f["x"] + f["width"] <= b["x"] + 1 and b["x"] + b["width"] <= r["x"] + 1, (f, b, r)
    pg.locator(".kf-localization-view").scroll_into_view_if_needed()
    pg.wait_for_timeout(1500)
    pg.screenshot(path=str(artifacts_dir / "workbench_localization_status.png"), full_page=True)
    assert p.errors == [], p.errors
