"""How fast the served pair inspector answers a parameter change, measured in a real browser.

Starts ``panel serve apps/workbench.py`` on 127.0.0.1 (the built-in ``tiny``
demo, 320x240 frames, built into the cache on first use), opens it in
Debian's chromium through Playwright, then repeatedly changes a matching
parameter (the subblock size) and measures, inside the page, the time from
the widget's ``change`` event to the moment the text of S changes (a
MutationObserver timestamp, so Playwright's polling is not counted). Between
changes it waits for the page to settle, as a user would. Prints the median
(and spread) over the repeats; ``--json`` prints one JSON object.

    .venv/bin/python bench/bench_workbench.py [--repeats 15] [--json]

Keys of the JSON object: ``answer_ms_median``, ``answer_ms_p90``,
``answer_ms_min``, ``answer_ms_max``, ``match_ms_median`` (the server-side
:func:`kfcore.match` time shown in the page), ``repeats``, ``size``,
``target_ms`` (300), ``load_s`` (first page load).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import re
import statistics
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "browser"))

from server_util import CHROMIUM, CHROMIUM_ARGS, start_server, stop_server  # noqa: E402

# Finds the shadow root holding the S text, observes it, and timestamps the
# block-size box's Enter key press; everything in page time (performance.now()).
INSTALL_JS = r"""
() => {
  function find(root, css) {
    const el = root.querySelector(css);
    if (el) return [el, root];
    for (const n of root.querySelectorAll('*')) {
      if (n.shadowRoot) { const r = find(n.shadowRoot, css); if (r) return r; }
    }
    return null;
  }
  const s = find(document, '.kf-S');
  const host = find(document, '.kf-param-block-shape');
  const sel = host && host[0].shadowRoot ? find(host[0].shadowRoot, 'input') : null;
  if (!s || !sel) return false;
  window.__kf = {root: s[1], last: s[0].textContent, start: 0, changed: 0};
  const obs = new MutationObserver(() => {
    const el = window.__kf.root.querySelector('.kf-S');
    if (el && el.textContent !== window.__kf.last) {
      window.__kf.last = el.textContent;
      window.__kf.changed = performance.now();
    }
  });
  obs.observe(s[1], {subtree: true, childList: true, characterData: true});
  // the block size is a text box "(rows, columns)": the change is sent when Enter is pressed
  sel[0].addEventListener('keydown', (e) => {
    if (e.key === 'Enter') window.__kf.start = performance.now(); }, {capture: true});
  return true;
}
"""


def run(repeats: int, settle_s: float) -> dict:
    from playwright.sync_api import expect, sync_playwright

    from workbench.demo_data import cache_root, ensure_demo

    cache = Path(os.environ.get("KFMAP_CACHE", cache_root()))
    demo = ensure_demo("tiny", cache=cache, progress=lambda *a: None)
    log = Path(tempfile.mkdtemp(prefix="kf-bench-")) / "serve.log"
    proc, base = start_server(demo.map_path, cache, log)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1500, "height": 1100})
            t0 = time.perf_counter()
            page.goto(f"{base}/workbench")
            expect(page.locator(".kf-similarity .kf-S")).to_contain_text("S =", timeout=120_000)
            load_s = time.perf_counter() - t0
            page.wait_for_timeout(int(settle_s * 1000))
            if not page.evaluate(INSTALL_JS):
                raise RuntimeError("could not find the S text or the block-size widget")
            box = page.locator(".kf-param-block-shape input").first
            values = ["(12, 12)", "(16, 16)"]
            answers, matches = [], []
            for i in range(repeats):
                page.evaluate("() => { window.__kf.changed = 0; window.__kf.start = 0; }")
                box.fill(values[i % 2])
                box.press("Enter")
                page.wait_for_function(
                    "() => window.__kf.changed > 0 && window.__kf.start > 0", timeout=60_000,
                    polling=20)
                start, changed = page.evaluate("() => [window.__kf.start, window.__kf.changed]")
                answers.append(changed - start)
                text = page.locator(".kf-similarity div").first.inner_text()
                m = re.search(r"match (\d+) ms", text)
                if m:
                    matches.append(float(m.group(1)))
                page.wait_for_timeout(int(settle_s * 1000))   # figures drawn, page idle
            browser.close()
    finally:
        stop_server(proc)
    answers.sort()
    return {
        "answer_ms_median": statistics.median(answers),
        "answer_ms_p90": answers[min(len(answers) - 1, int(round(0.9 * (len(answers) - 1))))],
        "answer_ms_min": answers[0], "answer_ms_max": answers[-1],
        "match_ms_median": statistics.median(matches) if matches else None,
        "repeats": repeats, "size": "320x240", "target_ms": 300, "load_s": load_s,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--settle", type=float, default=2.0,
                    help="seconds to wait between changes (the page settles)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    if not CHROMIUM.exists():
        print(f"bench_workbench: {CHROMIUM} is missing (apt-get install chromium)",
              file=sys.stderr)
        return 2
    res = run(args.repeats, args.settle)
    if args.json:
        print(json.dumps(res))
    else:
        print(f"pair inspector, 320x240, block-size change -> new S in the page: median "
              f"{res['answer_ms_median']:.0f} ms (p90 {res['answer_ms_p90']:.0f}, min "
              f"{res['answer_ms_min']:.0f}, max {res['answer_ms_max']:.0f}; target "
              f"{res['target_ms']} ms) over {res['repeats']} changes; server-side match "
              f"{res['match_ms_median']} ms median; first load {res['load_s']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
