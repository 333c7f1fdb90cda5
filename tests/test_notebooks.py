"""Execute the three notebooks of ``notebooks/`` and check what each produces.

Each notebook runs with nbclient on a kernel of the project's own Python (a
kernel spec written for the test that starts ``sys.executable -m
ipykernel_launcher``, so no globally installed kernel is used), in a temporary
working folder, with ``KFMAP_NOTEBOOK_QUICK=1`` (the small settings each
notebook describes) and ``KFMAP_NOTEBOOK_OUT`` pointing into that folder.
A cell that raises fails the test with the cell and its traceback.

What runs is the committed ``.ipynb``, the file a reader opens in Jupyter;
its cells are those of the paired ``py:percent`` source (jupytext), which
``tests/test_notebooks_clean.py`` checks, so executing the ``.ipynb`` runs the
reviewed source too without needing jupytext here. The notebooks import their
shared helper ``notebooks/nbsetup.py``; Jupyter finds it because a kernel
starts in the notebook's folder, and the tests put ``notebooks/`` on
``PYTHONPATH`` since their kernel runs in a temporary folder.

Beyond "it runs", every notebook's last cell (tagged ``summary``) prints one
line ``KFMAP_SUMMARY {json}`` with the figures it computed, and the tests
assert on them (known answers from the simulator's ground truth), on the
plots it drew (HoloViews / Bokeh outputs) and on what it wrote (the map store).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import sys
import time

import pytest

nbformat = pytest.importorskip("nbformat",
                               reason="nbformat is a test dependency (pyproject [test])")
nbclient = pytest.importorskip("nbclient",
                               reason="nbclient is a test dependency (pyproject [test])")
pytest.importorskip("ipykernel", reason="ipykernel is a test dependency (pyproject [test])")

from jupyter_client.kernelspec import KernelSpecManager  # noqa: E402
from jupyter_client.manager import KernelManager  # noqa: E402

from kfcore.io import load_map  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = REPO / "notebooks"
KERNEL_NAME = "kfmap-test-venv"
SUMMARY_MARKER = "KFMAP_SUMMARY "
#: seconds a single cell may take (the map of kidnap-site is the longest)
CELL_TIMEOUT = 600
#: seconds a whole notebook may take (quick mode: 15-80 s on the 2-core machine)
TEST_TIMEOUT = 900
#: an executed notebook larger than this has a "giant output"
MAX_EXECUTED_BYTES = 25 * 1024 * 1024
#: a text output (a printed value, a table, a repr) longer than this is a "giant output"
MAX_TEXT_CHARS = 20_000
#: MIME types a HoloViews / Panel plot leaves in a cell's output
PLOT_MIMES = ("application/vnd.holoviews_exec.v0+json", "application/vnd.bokehjs_exec.v0+json")


@pytest.fixture(scope="module")
def kernel_specs(tmp_path_factory) -> Path:
    """A kernel spec folder whose only kernel is this interpreter (the project's venv)."""
    root = tmp_path_factory.mktemp("kernels")
    spec = root / KERNEL_NAME
    spec.mkdir()
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "kfmap (project venv, tests)", "language": "python",
    }))
    return root


def _execute(name: str, kernel_specs: Path, workdir: Path):
    """Run notebook ``name`` in ``workdir``; return (executed notebook, seconds)."""
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    out = workdir / "out"
    env = dict(os.environ)
    env.update({
        "KFMAP_NOTEBOOK_QUICK": "1",
        "KFMAP_NOTEBOOK_OUT": str(out),
        "KFMAP_CACHE": str(workdir / "cache"),
        "MPLBACKEND": "Agg",
        # the project, and notebooks/ for the notebooks' helper module (nbsetup)
        "PYTHONPATH": os.pathsep.join([str(REPO), str(NOTEBOOKS)]
                                      + [p for p in env.get("PYTHONPATH", "").split(os.pathsep)
                                         if p]),
        "PYDEVD_DISABLE_FILE_VALIDATION": "1",
    })
    ksm = KernelSpecManager(kernel_dirs=[str(kernel_specs)])
    km = KernelManager(kernel_name=KERNEL_NAME, kernel_spec_manager=ksm)
    client = nbclient.NotebookClient(nb, km=km, timeout=CELL_TIMEOUT, kernel_name=KERNEL_NAME,
                                     startup_timeout=180,
                                     resources={"metadata": {"path": str(workdir)}})
    t0 = time.perf_counter()
    client.execute(env=env)
    return nb, time.perf_counter() - t0


def _outputs(cell) -> list:
    return cell.get("outputs", []) if cell.get("cell_type") == "code" else []


def _summary(nb) -> dict:
    cells = [c for c in nb.cells if "summary" in c.get("metadata", {}).get("tags", [])]
    assert len(cells) == 1, "each notebook has exactly one cell tagged 'summary'"
    for out in _outputs(cells[0]):
        if out.get("output_type") == "stream":
            for line in out.get("text", "").splitlines():
                if line.startswith(SUMMARY_MARKER):
                    return json.loads(line[len(SUMMARY_MARKER):])
    raise AssertionError("the summary cell printed no KFMAP_SUMMARY line")


def _n_plots(nb) -> int:
    return sum(1 for c in nb.cells for o in _outputs(c)
               if any(m in o.get("data", {}) for m in PLOT_MIMES))


def _check_common(nb, workdir: Path, *, min_plots: int):
    # every code cell ran, in order
    counts = [c.get("execution_count") for c in nb.cells if c.cell_type == "code"]
    assert all(isinstance(n, int) for n in counts), counts
    assert counts == sorted(counts)
    for c in nb.cells:
        for o in _outputs(c):
            assert o.get("output_type") != "error", (c.source[:200], o)
            if o.get("output_type") == "stream" and o.get("name") == "stderr":
                assert "Traceback" not in o.get("text", ""), o.get("text")
            texts = [o.get("text", "")] + [o.get("data", {}).get("text/plain", "")]
            for text in texts:
                text = "".join(text) if isinstance(text, list) else text
                assert len(text) < MAX_TEXT_CHARS, (
                    f"a {len(text)}-character text output in cell {c.source[:120]!r}")
    assert _n_plots(nb) >= min_plots
    size = len(nbformat.writes(nb).encode())
    assert size < MAX_EXECUTED_BYTES, f"executed notebook is {size / 1e6:.1f} MB"
    executed = workdir / "executed.ipynb"
    executed.write_text(nbformat.writes(nb))
    return size


@pytest.mark.timeout(TEST_TIMEOUT)
def test_01_matching(kernel_specs, tmp_path, capsys):
    nb, seconds = _execute("01_matching.ipynb", kernel_specs, tmp_path)
    size = _check_common(nb, tmp_path, min_plots=10)
    s = _summary(nb)
    with capsys.disabled():
        print(f"\n01_matching: {seconds:.0f} s, {size / 1e6:.1f} MB executed; S = {s['S']:.1f}, "
              f"dH error {s['dH_error_deg']:.3f} deg, real: {s['real']}")
    # the pair about 1 m apart matches, and the rigid fit finds the true motion
    assert s["S"] > 0 and s["N_k"] > 0 and 0 < s["r"] <= 1
    assert abs(s["S"] - s["N_k"] * s["r"]) < 1e-6 * max(1.0, s["S"])
    assert abs(s["dH_error_deg"]) < 0.5
    assert s["dxy_error_m"] < 0.05
    assert s["ceiling_kept"] >= 6
    # the ceiling points it keeps follow the true motion, and it keeps those that do
    assert s["ceiling_precision"] >= 0.9 and s["ceiling_recall"] >= 0.9
    assert s["blocks"]["matched"] == s["N_k"]
    # the overlap sweep: S falls as B moves away from A; far away it is small
    assert s["sweep_points"] >= 10
    assert s["sweep_S_first"] > 2 * max(s["sweep_S_last"], 1e-9)
    assert s["far_frame_S"] < 0.25 * s["sweep_S_first"]
    assert len(s["block_sweep_S"]) >= 3
    # the real pair, when the images are beside the project
    if s["real"] is not None:
        assert all(s["real"]["pairs_win"].values()), s["real"]
        assert abs(s["real"]["dH_deg_pg1_pg2"] + 13.0) < 2.0


@pytest.mark.timeout(TEST_TIMEOUT)
def test_02_keyframes_and_map(kernel_specs, tmp_path, capsys):
    nb, seconds = _execute("02_keyframes_and_map.ipynb", kernel_specs, tmp_path)
    size = _check_common(nb, tmp_path, min_plots=8)
    s = _summary(nb)
    with capsys.disabled():
        print(f"\n02_keyframes_and_map: {seconds:.0f} s, {size / 1e6:.1f} MB executed; "
              f"{s['keyframes']} keyframes of {s['frames']} frames, keyframe error max "
              f"{s['keyframe_error_max_m']:.3f} m")
    assert s["preset"] == "tiny"
    assert 2 <= s["keyframes"] < s["frames"] / 4
    assert s["windows"] == s["keyframes"]
    assert s["keyframe_error_max_m"] < 0.15
    assert s["zarr_images_shape"] == [s["keyframes"], 240, 320]
    assert s["xarray_dims"] == {"keyframe": s["keyframes"], "row": 240, "col": 320,
                                "pose_component": 3, "pose_component_2": 3}
    assert s["mosaic_shape"][0] > 240 and s["mosaic_shape"][1] > 320
    # the store it wrote is a map kfcore reads back, in the notebook's output folder
    map_path = Path(s["map_path"])
    assert map_path.is_relative_to(tmp_path / "out")
    kmap = load_map(map_path)
    assert len(kmap) == s["keyframes"]


@pytest.mark.timeout(TEST_TIMEOUT)
def test_03_localization_and_kidnap(kernel_specs, tmp_path, capsys):
    nb, seconds = _execute("03_localization_and_kidnap.ipynb", kernel_specs, tmp_path)
    size = _check_common(nb, tmp_path, min_plots=8)
    s = _summary(nb)
    with capsys.disabled():
        print(f"\n03_localization_and_kidnap: {seconds:.0f} s, {size / 1e6:.1f} MB executed; "
              f"{s['keyframes']} keyframes, {s['frames_localized']} frames; timings "
              f"{ {k: round(v, 1) for k, v in s['seconds'].items()} }")
        for name, m in s["methods"].items():
            print(f"  {name:<30} localized {100 * m['share_localized']:5.1f} %  RMSE "
                  f"{m['rmse_m']:.3f} m  wrong room {m['wrong_room']}  kidnaps "
                  f"{m['kidnaps_recovered']}/{m['kidnaps']}")
    assert s["preset"] == "kidnap-site" and s["quick"] is True
    assert s["landings"] == 8
    methods = s["methods"]
    assert len(methods) == 3
    method = methods["method (content similarity)"]
    assert all(m["kidnaps"] == 8 for m in methods.values())
    # every frame after a landing is found again, and the map is accurate
    assert method["kidnaps_recovered"] == 8
    assert method["share_localized"] >= 0.9
    assert method["rmse_m"] < 0.2
    assert method["wrong_room"] == 0
    # after every landing the winning keyframe (compared with all) is one that sees the
    # place, not a look-alike in another room (a keyframe footprint is ~5.8 x 4.4 m)
    assert len(s["landing_best_keyframe_distance_m"]) == 8
    assert max(s["landing_best_keyframe_distance_m"]) < 3.0
    # frames that match nothing are not localized (no pose), and a frame of another
    # building scores far below this building's frames
    odd = s["odd_frames_localized"]
    assert odd["covered lens (black)"] is False and odd["sensor noise"] is False
    assert all(v < 0.5 * s["median_S"] for k, v in s["odd_frames_S"].items()
               if k.startswith("another building"))
