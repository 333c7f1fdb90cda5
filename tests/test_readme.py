"""The README's Python snippets run as written (on the `tiny` preset, in a scratch folder)."""

from __future__ import annotations

import os
from pathlib import Path
import re

import pytest

from kfcore.cli import main

REPO = Path(__file__).resolve().parents[1]


def _python_blocks() -> list[str]:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_the_readme_has_python_snippets():
    assert len(_python_blocks()) >= 2


def test_readme_python_snippets_run(tmp_path, monkeypatch):
    # the snippets read "site/frames" and write "site.zarr": the tiny preset stands in for a site
    assert main(["simulate", "tiny", "--out", str(tmp_path / "site"), "--quiet"]) == 0
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for i, block in enumerate(_python_blocks()):
        try:
            exec(compile(block, f"README.md python block {i + 1}", "exec"), namespace)
        except Exception as exc:  # the block and the error, not a bare traceback
            pytest.fail(f"README python block {i + 1} failed: {type(exc).__name__}: {exc}\n{block}")
    assert (tmp_path / "site.zarr").is_dir()
    assert os.getcwd() == str(tmp_path)
