"""`kf build --working-width` (issue 10, part 4), as `kf pairs` has it."""

from __future__ import annotations

import pytest

from kfcore import sim
from kfcore.cli import main
from kfcore.io import load_map


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("ww") / "study"
    run = sim.simulate("tiny")
    sim.write_run(run, out, progress=False)
    return out


def test_the_working_width_reaches_the_map(study, tmp_path, capsys):
    assert main(["build", str(study), "--out", str(tmp_path / "m.zarr"), "--no-progress",
                 "--working-width", "160"]) == 0
    kmap = load_map(tmp_path / "m.zarr")
    assert kmap.params["match"]["working_width"] == 160
    assert "--working-width 160" in kmap.provenance["command"]
    assert main(["build", str(study), "--out", str(tmp_path / "d.zarr"), "--no-progress"]) == 0
    default = load_map(tmp_path / "d.zarr")
    assert default.params["match"]["working_width"] == 640
    assert "--working-width" not in default.provenance["command"]
    capsys.readouterr()


@pytest.mark.bad_input
def test_a_bad_working_width_writes_nothing(study, tmp_path, capsys):
    assert main(["build", str(study), "--out", str(tmp_path / "m.zarr"),
                 "--working-width", "8"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--working-width" in err[0]
    assert not list(tmp_path.iterdir())
