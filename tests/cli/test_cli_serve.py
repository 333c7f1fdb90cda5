"""`kf serve`: bad input is one line and exit 2; a real server answers on 127.0.0.1; Ctrl-C: 130."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import urllib.request

import pytest
import zarr

from kfcore.cli import main


def test_missing_map(capsys):
    assert main(["serve", "/no/such/map.zarr"]) == 2
    err = capsys.readouterr().err
    assert "no such map store" in err and "Traceback" not in err


def test_foreign_store(tmp_path, capsys):
    g = zarr.open_group(str(tmp_path / "x.zarr"), mode="w")
    g.create_array("a", shape=(2,), dtype="i4")
    assert main(["serve", str(tmp_path / "x.zarr")]) == 2
    assert "kf serve: error" in capsys.readouterr().err


def test_bad_port(demo, capsys):
    assert main(["serve", str(demo.map_path), "--port", "70000"]) == 2
    assert "--port" in capsys.readouterr().err


@pytest.mark.bad_input
def test_unknown_address_is_one_line(demo, capsys):
    assert main(["serve", str(demo.map_path), "--address", "999.1.1.1", "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("kf serve: error: cannot listen on 999.1.1.1")
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.bad_input
def test_root_that_is_not_a_folder(demo, tmp_path, capsys):
    assert main(["serve", str(demo.map_path), "--root", str(tmp_path / "nothing")]) == 2
    assert "--root" in capsys.readouterr().err


@pytest.mark.bad_input
def test_map_outside_the_root(demo, tmp_path, capsys):
    assert main(["serve", str(demo.map_path), "--root", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "outside --root" in err and err.count("\n") == 1


def _fetch(url: str) -> str:
    for _ in range(100):
        try:
            with urllib.request.urlopen(url, timeout=30) as r:
                assert r.status == 200
                return r.read().decode("utf-8", "replace")
        except OSError:
            time.sleep(0.2)
    pytest.fail(f"{url} did not answer")


def test_serves_a_map_on_localhost(demo, tmp_path):
    """The page answers (also with a ?map= outside the served folder), Ctrl-C exits 130.

    Also: the served sessions log no Bokeh W-1005 (FIXED_SIZING_MODE) warning
    (each page's document is validated when its session is made).
    """
    env = dict(os.environ, KFMAP_CACHE=str(tmp_path / "cache"), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "kfcore.cli", "serve", str(demo.map_path),
                             "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            env=env, start_new_session=True, text=True)
    lines = []
    try:
        url = None
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60 and url is None:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            m = re.search(r"(http://127\.0\.0\.1:\d+/workbench)", line)
            url = m.group(1) if m else None
        assert url, "kf serve did not print its URL"
        assert "kfmap workbench" in _fetch(url)
        assert "kfmap workbench" in _fetch(url + "?map=/etc/passwd")   # a second session
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        rest = proc.stdout.read()          # what the line reader has buffered, and the rest
    log = "".join(lines) + rest
    assert proc.returncode == 130, log
    assert "kf serve: interrupted" in log
    assert f"reads and writes only inside {demo.map_path.parent}" in log
    assert "W-1005" not in log and "FIXED_SIZING_MODE" not in log, log
