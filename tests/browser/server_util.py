"""Start and stop `panel serve apps/workbench.py` on a free 127.0.0.1 port.

Shared by the browser tests (tests/browser/conftest.py) and
bench/bench_workbench.py. The server runs in its own process group, and
:func:`stop_server` ends that group (SIGTERM, then SIGKILL).
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]

def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_http(url: str, proc: subprocess.Popen, log: Path, timeout: float = 120.0) -> None:
    """Wait until the page answers. Each request may take the rest of the time: the server
    builds a whole page per request, and on a loaded machine that takes more than a few
    seconds; a request given up early leaves the server building it while the next queues
    behind, so a short per-request timeout never gets an answer."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            raise RuntimeError(f"panel serve exited with {proc.returncode}:\n{log.read_text()}")
        left = max(5.0, timeout - (time.monotonic() - t0))
        try:
            with urllib.request.urlopen(url, timeout=left) as r:
                if r.status == 200:
                    return
        except (urllib.error.URLError, ConnectionError, TimeoutError, OSError):
            pass
        time.sleep(0.3)
    raise RuntimeError(f"panel serve did not answer {url} within {timeout:.0f} s:\n"
                       f"{log.read_text()}")


class Server:
    """A running `panel serve` and what it serves."""

    def __init__(self, base: str, map_path: Path, demo, log: Path):
        self.base = base
        self.map_path = map_path
        self.demo = demo
        self.log = log

    def url(self, query: str = "") -> str:
        return f"{self.base}/workbench{query}"


def start_server(map_path: Path, cache: Path, log: Path) -> tuple[subprocess.Popen, str]:
    port = _free_port()
    env = dict(os.environ, KFMAP_CACHE=str(cache), PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "panel", "serve", str(REPO / "apps" / "workbench.py"),
           "--address", "127.0.0.1", "--port", str(port),
           f"--allow-websocket-origin=127.0.0.1:{port}", "--args", str(map_path)]
    out = open(log, "wb")
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=out, stderr=subprocess.STDOUT,
                            start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    try:
        _wait_http(f"{base}/workbench", proc, log)
    except BaseException:
        stop_server(proc)
        raise
    return proc, base


def stop_server(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(timeout=10)


