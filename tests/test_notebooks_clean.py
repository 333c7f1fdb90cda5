"""The committed notebooks carry no outputs, and each is in sync with its ``.py`` source.

Each notebook of ``notebooks/`` is a pair (jupytext): ``NN_name.py`` in the
``py:percent`` format is the source a review reads and a linter checks, and
``NN_name.ipynb`` is the same cells as a notebook, committed without outputs
("outputs stripped in git"). Checked here:

* the ``.ipynb`` has no outputs, execution counts or run metadata;
* its cells (types, sources, tags) are those of ``jupytext.read`` of its
  ``.py``, and both declare the pairing ``ipynb,py:percent``;
* the ``.py`` sources compile, and use kfcore only through public names
  (``from kfcore import X``, ``from kfcore.<part> import X`` with ``X`` in that
  part's ``__all__``);
* ``scripts/strip-notebooks`` strips an executed notebook back to the
  committed state and reports a dirty one with ``--check``.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import os
from pathlib import Path
import subprocess
import sys
import warnings

import pandas as pd
import pytest

nbformat = pytest.importorskip("nbformat",
                               reason="nbformat is a test dependency (pyproject [test])")
try:
    import jupytext
except ImportError:  # the sync checks are skipped; the others do not need it
    jupytext = None
needs_jupytext = pytest.mark.skipif(jupytext is None,
                                    reason="jupytext is a test dependency (pyproject [test])")

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = REPO / "notebooks"
STRIP = REPO / "scripts" / "strip-notebooks"
EXPECTED = ["01_matching.ipynb", "02_keyframes_and_map.ipynb",
            "03_localization_and_kidnap.ipynb"]
PAIRING = "ipynb,py:percent"
#: the helper module the notebooks import (not a notebook)
HELPER = NOTEBOOKS / "nbsetup.py"


def _source_of(name: str) -> Path:
    return NOTEBOOKS / name.replace(".ipynb", ".py")


def _cells(nb) -> list[tuple[str, str, list]]:
    return [(c.cell_type, c.source, list(c.get("metadata", {}).get("tags", [])))
            for c in nb.cells]


def test_the_notebooks_are_the_expected_pairs():
    assert sorted(p.name for p in NOTEBOOKS.glob("*.ipynb")) == EXPECTED
    sources = sorted(p.name for p in NOTEBOOKS.glob("*.py") if p != HELPER)
    assert sources == [_source_of(n).name for n in EXPECTED]
    assert not (NOTEBOOKS / "_build_notebooks.py").exists(), "the generator is replaced by jupytext"


@pytest.mark.parametrize("name", EXPECTED)
def test_committed_notebook_has_no_outputs(name):
    path = NOTEBOOKS / name
    assert path.is_file(), f"{path} is missing"
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, "a notebook without code cells"
    for cell in code:
        assert cell.outputs == [], f"{name}: a cell has outputs: {cell.source[:80]!r}"
        assert cell.execution_count is None, f"{name}: a cell has an execution count"
        assert not {"execution", "ExecuteTime"} & set(cell.metadata)
    assert "widgets" not in nb.metadata
    assert set(nb.metadata.get("language_info", {})) <= {"name"}, "run scripts/strip-notebooks"
    # a title first, and markdown between the steps
    assert nb.cells[0].cell_type == "markdown" and nb.cells[0].source.startswith("# ")
    assert sum(c.cell_type == "markdown" for c in nb.cells) >= 5
    # exactly one summary cell, the last one (tests/test_notebooks.py reads it)
    tagged = [i for i, c in enumerate(nb.cells) if "summary" in c.metadata.get("tags", [])]
    assert tagged == [len(nb.cells) - 1]


def _out_of_sync(notebook: Path, source: Path) -> str | None:
    """Why ``notebook`` is not the notebook jupytext reads from ``source`` (None: in sync)."""
    from_py = jupytext.read(source)
    committed = nbformat.read(notebook, as_version=4)
    hint = (f"{notebook.name} differs from {source.name}: "
            f"run `jupytext --sync notebooks/{source.name}`")
    if len(committed.cells) != len(from_py.cells):
        return f"{hint} ({len(committed.cells)} cells, not {len(from_py.cells)})"
    for n, (ours, theirs) in enumerate(zip(_cells(committed), _cells(from_py))):
        if ours != theirs:
            return f"{hint} (cell {n}: {ours[1][:60]!r})"
    if committed.metadata["kernelspec"] != from_py.metadata["kernelspec"]:
        return f"{hint} (kernelspec)"
    return None


@needs_jupytext
@pytest.mark.parametrize("name", EXPECTED)
def test_committed_notebook_is_in_sync_with_its_py_source(name):
    source = _source_of(name)
    assert source.is_file(), f"{source} is missing"
    problem = _out_of_sync(NOTEBOOKS / name, source)
    assert problem is None, problem
    # both files declare the pairing, and the kernel of the venv ("python3")
    assert jupytext.read(source).metadata["jupytext"]["formats"] == PAIRING
    committed = nbformat.read(NOTEBOOKS / name, as_version=4)
    assert committed.metadata.get("jupytext", {}).get("formats") == PAIRING
    assert committed.metadata["kernelspec"]["name"] == "python3"
    # cell ids are fixed in the committed file (jupytext --sync keeps them), and unique
    ids = [c.id for c in committed.cells]
    assert len(set(ids)) == len(ids)


@needs_jupytext
def test_sync_check_finds_an_edited_source(tmp_path):
    notebook, source = NOTEBOOKS / EXPECTED[0], _source_of(EXPECTED[0])
    edited = tmp_path / source.name
    text = source.read_text()
    edited.write_text(text.replace("S = N_k", "S = N_k (edited)", 1))
    assert "cell 0" in _out_of_sync(notebook, edited)
    edited.write_text(text + "\n# %%\nprint('a new cell')\n")
    assert "cells, not" in _out_of_sync(notebook, edited)
    edited.write_text(text.replace('# %% tags=["summary"]', "# %%"))
    assert _out_of_sync(notebook, edited) is not None  # the tag is part of the cell
    edited.write_text(text)
    assert _out_of_sync(notebook, edited) is None


@pytest.mark.parametrize("path", [_source_of(n) for n in EXPECTED] + [HELPER],
                         ids=lambda p: p.name)
def test_py_sources_are_valid_python(path):
    compile(path.read_text(), str(path), "exec")


def _kfcore_imports(tree: ast.AST):
    """``(module, [names])`` of every ``from kfcore... import`` / ``import kfcore...``."""
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "kfcore":
            yield node.module, [a.name for a in node.names], node.lineno
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "kfcore":
                    yield alias.name, [], node.lineno


@pytest.mark.parametrize("path", [_source_of(n) for n in EXPECTED] + [HELPER],
                         ids=lambda p: p.name)
def test_notebooks_use_kfcore_through_public_names(path):
    """``from kfcore import X`` or ``from kfcore.<part> import X``, X in the part's ``__all__``."""
    for module, names, line in _kfcore_imports(ast.parse(path.read_text())):
        where = f"{path.name}:{line}: {module}"
        assert module.count(".") <= 1, f"{where} is a private module path: import from its package"
        public = set(importlib.import_module(module).__all__)
        for name in names:
            # ``from kfcore import sim``: a subpackage, used through its own ``__all__``
            subpackage = module == "kfcore" and (REPO / "kfcore" / name / "__init__.py").is_file()
            assert name in public or subpackage, f"{where} does not export {name!r} in __all__"


def test_helper_reads_the_settings(tmp_path):
    spec = importlib.util.spec_from_file_location("nbsetup", HELPER)
    nbsetup = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(nbsetup)
    out = tmp_path / "nested" / "out"
    with warnings.catch_warnings(), pd.option_context("display.precision", 6):
        settings = nbsetup.read_notebook_settings({"KFMAP_NOTEBOOK_QUICK": "1",
                                                   "KFMAP_NOTEBOOK_OUT": str(out)})
        assert pd.get_option("display.precision") == 3
    assert settings == (True, out) and out.is_dir()
    with warnings.catch_warnings(), pd.option_context("display.precision", 6):
        quick, made = nbsetup.read_notebook_settings({"KFMAP_NOTEBOOK_QUICK": "0"})
    assert quick is False and made.is_dir()
    os.rmdir(made)


def _executed_copy(tmp_path: Path) -> Path:
    """A copy of notebook 01 with fake outputs, counts and run metadata, as Jupyter leaves it."""
    nb = nbformat.read(NOTEBOOKS / EXPECTED[0], as_version=4)
    for n, cell in enumerate(c for c in nb.cells if c.cell_type == "code"):
        cell.execution_count = n + 1
        cell.outputs = [nbformat.v4.new_output("stream", name="stdout", text=f"out {n}\n")]
        cell.metadata["execution"] = {"iopub.execute_input": "2026-01-01T00:00:00Z"}
    nb.metadata["widgets"] = {"state": {}}
    nb.metadata["language_info"].update({"version": "3.11.2", "mimetype": "text/x-python",
                                         "codemirror_mode": {"name": "ipython", "version": 3}})
    path = tmp_path / "executed.ipynb"
    nbformat.write(nb, path)
    return path


def test_strip_script_strips_an_executed_notebook(tmp_path):
    path = _executed_copy(tmp_path)
    check = subprocess.run([sys.executable, str(STRIP), "--check", str(path)],
                           capture_output=True, text=True)
    assert check.returncode == 1 and "has outputs" in check.stderr
    run = subprocess.run([sys.executable, str(STRIP), str(path)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert "stripped" in run.stdout
    # back to the committed notebook, byte for byte
    assert path.read_text() == (NOTEBOOKS / EXPECTED[0]).read_text()
    again = subprocess.run([sys.executable, str(STRIP), "--check", str(path)],
                           capture_output=True, text=True)
    assert again.returncode == 0


def test_strip_script_clear_errors(tmp_path):
    missing = subprocess.run([sys.executable, str(STRIP), str(tmp_path / "nope.ipynb")],
                             capture_output=True, text=True)
    assert missing.returncode == 2 and "no such notebook" in missing.stderr
    bad = tmp_path / "bad.ipynb"
    bad.write_text("this is not json")
    res = subprocess.run([sys.executable, str(STRIP), str(bad)], capture_output=True, text=True)
    assert res.returncode == 2 and "cannot read" in res.stderr
    assert "Traceback" not in res.stderr


def test_default_run_checks_the_project_notebooks():
    res = subprocess.run([sys.executable, str(STRIP), "--check"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


@pytest.mark.parametrize("name", EXPECTED)
def test_notebooks_show_the_workbench_plots_and_views(name):
    """The notebooks draw with the app's plot builders and show its view objects."""
    source = _source_of(name).read_text()
    assert "from workbench import plots" in source
    assert "from workbench.views import" in source
    assert 'hv.extension("bokeh")' in source
    assert "from nbsetup import read_notebook_settings" in source
