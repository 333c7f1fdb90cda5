"""The main job ends by serving the workbench on the demo map (README quick start)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import urllib.request


def test_demo_quick_then_serves_the_workbench_on_its_map(tmp_path):
    out = tmp_path / "demo"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "kfcore.cli", "demo", "--quick", "--out", str(out), "--serve",
         "--port", "0", "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
        start_new_session=True)
    lines = []
    url = None
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            found = re.search(r"http://127\.0\.0\.1:\d+/workbench", line)
            if found:
                url = found.group(0)
                break
        assert url, "".join(lines)
        assert (out / "map.zarr").is_dir() and (out / "report.html").is_file()
        for _ in range(60):
            try:
                with urllib.request.urlopen(url, timeout=10) as answer:
                    status, page = answer.status, answer.read().decode("utf-8", "replace")
                break
            except OSError:
                time.sleep(0.5)
        else:
            raise AssertionError(f"{url} never answered")
        assert status == 200 and "kfmap" in page.lower()
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    assert proc.returncode in (0, -signal.SIGINT, 130), "".join(lines)
