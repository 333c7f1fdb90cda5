"""Bad scene files get one clear error naming the key path and the line."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest
import yaml

from kfcore import sim
from kfcore.cli import main as kf_main
from kfcore.sim import SceneError

GOOD = textwrap.dedent("""\
    name: two-rooms
    ceiling_height: 2.6
    camera:
      height: 0.15
      fov_deg: 100
    spaces:
      - name: a
        rect: [0, 0, 4, 3]
        ceiling: {texture: brick}
        walls: {texture: coffee}
      - name: b
        kind: corridor
        rect: [4, 1, 8, 2.5]
        ceiling: {texture: gravel}
        walls: {texture: grass}
    doorways:
      - {between: [a, b], at: [4, 1.75], width: 0.9}
    runs:
      study:
        fps: 3
        start: [1, 1.5, 0]
        path:
          - goto: [3, 1.5]
          - goto: [6, 1.75]
    """)


def _write(tmp_path, text, name="scene.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _error(tmp_path, text):
    with pytest.raises(SceneError) as exc:
        sim.load_scene(_write(tmp_path, text))
    return str(exc.value)


def test_the_good_file_loads(tmp_path):
    scene = sim.load_scene(_write(tmp_path, GOOD))
    assert [s.name for s in scene.spaces] == ["a", "b"]
    assert len(sim.simulate(scene)) > 10


def test_missing_key_is_named_with_its_line(tmp_path):
    msg = _error(tmp_path, GOOD.replace("    walls: {texture: coffee}\n", ""))
    assert "spaces[0]" in msg and "missing key 'walls'" in msg and "scene.yaml:7" in msg
    msg = _error(tmp_path, GOOD.replace("ceiling_height: 2.6\n", ""))
    assert "missing key 'ceiling_height'" in msg


def test_overlapping_rooms(tmp_path):
    msg = _error(tmp_path, GOOD.replace("rect: [4, 1, 8, 2.5]", "rect: [3.5, 1, 8, 2.5]"))
    assert "spaces[1]" in msg and "overlaps space 'a'" in msg and "scene.yaml:11" in msg


def test_waypoint_outside_the_building(tmp_path):
    msg = _error(tmp_path, GOOD.replace("goto: [6, 1.75]", "goto: [6, 4.0]"))
    assert "runs.study.path[1].goto" in msg and "outside the building" in msg
    assert "scene.yaml:24" in msg


def test_path_through_a_wall(tmp_path):
    msg = _error(tmp_path, GOOD.replace("goto: [3, 1.5]", "goto: [3, 2.4]").replace(
        "goto: [6, 1.75]", "goto: [6, 2.4]"))
    assert "runs.study.path[1]" in msg and "through the wall between 'a' and 'b'" in msg


def test_unknown_texture(tmp_path):
    msg = _error(tmp_path, GOOD.replace("{texture: gravel}", "{texture: marble}"))
    assert "spaces[1].ceiling.texture" in msg and "unknown texture 'marble'" in msg
    assert "brick" in msg and "scene.yaml:14" in msg


def test_camera_looking_at_nothing(tmp_path):
    msg = _error(tmp_path, GOOD.replace("  height: 0.15", "  height: 2.7"))
    assert "camera looks at nothing" in msg and "ceiling" in msg
    msg = _error(tmp_path, GOOD.replace("    walls: {texture: grass}", "    walls: {texture: grass}\n"
                                                                      "    ceiling_height: 0.1"))
    assert "spaces[1].ceiling_height" in msg and "camera looks at nothing" in msg
    # a doorway that is not on a shared wall would open onto the outside
    msg = _error(tmp_path, GOOD.replace("at: [4, 1.75]", "at: [2, 0]"))
    assert "doorways[0].at" in msg and "camera looks at nothing" in msg


def test_other_mistakes_are_named(tmp_path):
    cases = {
        "rect: [0, 0, 4, 3]": ("rect: [4, 0, 0, 3]", "spaces[0].rect"),
        "width: 0.9}": ("width: 9}", "doorways[0].width"),
        "fps: 3": ("fps: -3", "runs.study.fps"),
        "- goto: [3, 1.5]": ("- jump: [3, 1.5]", "runs.study.path[0]"),
        "name: a\n": ("name: b\n", "duplicate space name"),
        "start: [1, 1.5, 0]": ("start: [1, 1.5]", "runs.study.start"),
    }
    for old, (new, expected) in cases.items():
        assert old in GOOD
        msg = _error(tmp_path, GOOD.replace(old, new, 1))
        assert expected in msg, msg
    assert "not valid YAML" in _error(tmp_path, GOOD.replace("  study:", "  study: [")[:-10])
    assert "empty" in _error(tmp_path, "")
    assert "unknown key 'colour'" in _error(tmp_path, GOOD.replace("name: two-rooms", "name: x\ncolour: red"))


def test_json_scene_errors_have_lines_too(tmp_path):
    data = yaml.safe_load(GOOD)
    data["spaces"][1]["walls"]["texture"] = "wallpaper"
    p = _write(tmp_path, json.dumps(data, indent=2), "scene.json")
    with pytest.raises(SceneError) as exc:
        sim.load_scene(p)
    line = json.dumps(data, indent=2).splitlines().index('        "texture": "wallpaper"') + 1
    assert f"scene.json:{line}" in str(exc.value) and "spaces[1].walls.texture" in str(exc.value)
    data["spaces"][1]["walls"]["texture"] = "grass"
    assert len(sim.load_scene(_write(tmp_path, json.dumps(data), "ok.json")).spaces) == 2


def test_dict_scenes_name_the_key_without_a_line(scene_data):
    del scene_data["spaces"][0]["ceiling"]
    with pytest.raises(SceneError, match=r"^<dict>: spaces\[0\]: missing key 'ceiling'$"):
        sim.load_scene(scene_data)


def test_cli_bad_scene_is_one_line_and_exit_2(tmp_path, capsys):
    p = _write(tmp_path, GOOD.replace("{texture: gravel}", "{texture: marble}"))
    rc = kf_main(["simulate", str(p), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1
    assert "unknown texture 'marble'" in err and "scene.yaml:14" in err
    assert not (tmp_path / "out").exists()


def test_cli_as_a_process(tmp_path):
    p = _write(tmp_path, GOOD.replace("goto: [6, 1.75]", "goto: [60, 1.75]"))
    proc = subprocess.run([sys.executable, "-m", "kfcore.cli", "simulate", str(p), "--out",
                           str(tmp_path / "o")], capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "outside the building" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "kfcore.cli", "simulate", "--list"],
                          capture_output=True, text=True)
    assert proc.returncode == 0
    assert [line.split()[0] for line in proc.stdout.splitlines()] == sim.list_presets()


def test_the_documented_example_loads_and_runs():
    """The example of docs/scene-schema.md is a valid scene with both runs."""
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "scene-schema.md").read_text()
    example = doc.split("## Example", 1)[1].split("```yaml", 1)[1].split("```", 1)[0]
    scene = sim.load_scene(yaml.safe_load(example))
    assert {s.name for s in scene.spaces} == {"office", "hall"}
    run = sim.simulate(scene, "localize")
    assert (run.groundtruth["kidnapped"] == 1).sum() == 1
    assert run.render(len(run) - 1).std() > 10
