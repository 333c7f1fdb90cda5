"""The committed notebooks carry no outputs ("outputs stripped in git").

Also: they are exactly what ``notebooks/_build_notebooks.py`` generates (so a
change goes through the generator and stays reviewable), and
``scripts/strip-notebooks`` strips an executed notebook back to that state and
reports a dirty one with ``--check``.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
import subprocess
import sys

import pytest

nbformat = pytest.importorskip("nbformat",
                               reason="nbformat is a test dependency (pyproject [test])")

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = REPO / "notebooks"
STRIP = REPO / "scripts" / "strip-notebooks"
EXPECTED = ["01_matching.ipynb", "02_keyframes_and_map.ipynb",
            "03_localization_and_kidnap.ipynb"]


def _generator():
    spec = importlib.util.spec_from_file_location("_build_notebooks",
                                                  NOTEBOOKS / "_build_notebooks.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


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
    # a title first, and markdown between the steps
    assert nb.cells[0].cell_type == "markdown" and nb.cells[0].source.startswith("# ")
    assert sum(c.cell_type == "markdown" for c in nb.cells) >= 5


def test_committed_notebooks_are_what_the_generator_writes():
    gen = _generator()
    built = gen.build_all()
    assert sorted(built) == EXPECTED
    for name, nb in built.items():
        assert (NOTEBOOKS / name).read_text() == gen.render(nb), (
            f"{name} differs from notebooks/_build_notebooks.py: run it to regenerate")
    # regenerating is stable (fixed cell ids)
    assert gen.render(gen.build(EXPECTED[0])) == gen.render(gen.build(EXPECTED[0]))


def _executed_copy(tmp_path: Path) -> Path:
    """A copy of notebook 01 with fake outputs, counts and run metadata, as Jupyter leaves it."""
    nb = nbformat.read(NOTEBOOKS / EXPECTED[0], as_version=4)
    for n, cell in enumerate(c for c in nb.cells if c.cell_type == "code"):
        cell.execution_count = n + 1
        cell.outputs = [nbformat.v4.new_output("stream", name="stdout", text=f"out {n}\n")]
        cell.metadata["execution"] = {"iopub.execute_input": "2026-01-01T00:00:00Z"}
    nb.metadata["widgets"] = {"state": {}}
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
    source = "\n".join(c.source for c in nbformat.read(NOTEBOOKS / name, as_version=4).cells)
    assert "from workbench import plots" in source
    assert "from workbench.views import" in source
    assert 'hv.extension("bokeh")' in source
