"""``kf demo`` on a preset without a study run (three-robots): one line naming the runs, exit 2."""

from __future__ import annotations

import pytest

from kfcore.cli import main


@pytest.mark.bad_input
def test_a_preset_of_several_robots_is_refused_with_the_way_to_map_it(tmp_path, capsys,
                                                                     monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "demo"
    assert main(["demo", "--preset", "three-robots", "--out", str(out), "--no-progress"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    line = lines[0]
    assert line.startswith("kf demo: error: --preset three-robots has no 'study' run"), line
    assert "robot1, robot2, robot3, localize" in line
    assert "kf build-many" in line and "kf merge" in line
    assert not out.exists() and list(tmp_path.iterdir()) == []
