"""`kf serve`: bad input is one line and exit 2; a real server answers on 127.0.0.1."""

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


def test_serves_a_map_on_localhost(demo, tmp_path):
    env = dict(os.environ, KFMAP_CACHE=str(tmp_path / "cache"), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "kfcore.cli", "serve", str(demo.map_path),
                             "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            env=env, start_new_session=True, text=True)
    try:
        url = None
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60 and url is None:
            line = proc.stdout.readline()
            if not line:
                break
            m = re.search(r"(http://127\.0\.0\.1:\d+/workbench)", line)
            url = m.group(1) if m else None
        assert url, "kf serve did not print its URL"
        for _ in range(100):
            try:
                with urllib.request.urlopen(url, timeout=30) as r:
                    assert r.status == 200
                    assert b"kfmap workbench" in r.read()
                break
            except OSError:
                time.sleep(0.2)
        else:
            pytest.fail(f"{url} did not answer")
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode in (0, 130, -signal.SIGINT)
