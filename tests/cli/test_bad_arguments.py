"""The bad-value catalogue of the `kf` flags (issue 12, items 5 and 6).

Every flag that takes a value, of every command of these modules, has at
least one case here (``test_every_value_flag_has_a_case`` walks the parser, so
a new flag without one fails). Each case runs the command with valid inputs
except that one value, in an empty working folder, and asserts: exit status 2,
exactly one line on stderr naming the flag, and no file made or changed (a
``.tmp`` leftover counts) there or in the inputs.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
import shutil

import pytest

from kfcore.cli import build_parser, main

#: Commands whose flags another module's tests own (kf serve: tests/cli/test_cli_serve.py).
NOT_HERE = {"serve"}


@dataclass(frozen=True)
class Case:
    """One bad value: ``command``'s valid base call plus ``args`` (the last value of a flag wins)."""

    command: str
    flag: str
    args: tuple
    make: tuple = ()          # names made in the working folder first; "name/" is a folder

    @property
    def id(self) -> str:
        return f"{self.command} {' '.join(self.args)}"


#: A call of each command that would run: the case's arguments are appended to it.
BASE = {
    "build": ["build", "{study}", "--out", "new.zarr", "--no-progress"],
    "localize": ["localize", "{map}", "{loc}", "--out", "traj.tum", "--no-progress"],
    "eval": ["eval", "{estimate}", "{groundtruth}"],
    "demo": ["demo", "--quick", "--out", "demo", "--no-progress"],
    "match": ["match", "{a}", "{b}"],
    "pairs": ["pairs", "{few}", "--quiet"],
    "mosaic": ["mosaic", "{map}", "--out", "mosaic.png"],
    "simulate": ["simulate", "tiny", "--out", "sim", "--quiet"],
    "calibrate": ["calibrate", "{study}", "--out", "camera-tilted.yaml"],
    "places": ["places", "{map}"],
    "merge": ["merge", "{map}", "{map}", "--out", "merged.zarr"],
    "build-many": ["build-many", "{study}", "--out", "many"],
}

CAMERA_CASES = [("--camera", "nope.yaml"), ("--fx", "0"), ("--fx", "nan"), ("--fy", "-2"),
                ("--cx", "nan"), ("--cx", "x"), ("--cy", "inf"), ("--width", "0"),
                ("--width", "1.5"), ("--height", "-3"), ("--ceiling-height", "0"),
                ("--fov", "0"), ("--fov", "180")]
MATCH_CASES = [("--camera", "nope.yaml"), ("--features", "surf"), ("--radius", "x"),
               ("--radius", "-1"), ("--working-width", "8"), ("--working-width", "wide")]


def _cases(command, pairs, **kw):
    return [Case(command, flag, (flag, value), **kw) for flag, value in pairs]


CATALOGUE = [
    # kf build
    Case("build", "--out", ("--out", "file.txt"), make=("file.txt",)),
    Case("build", "--out", ("--out", "taken"), make=("taken/",)),
    *_cases("build", CAMERA_CASES),
    *_cases("build", [("--window", "0"), ("--window", "x"), ("--ratio", "0"), ("--ratio", "1.5"),
                      ("--workers", "-1"), ("--workers", "0"), ("--workers", "257"),
                      ("--origin", "1,2"), ("--origin", "1,2,nan"), ("--features", "surf"),
                      ("--n-features", "0"), ("--working-width", "0"),
                      ("--working-width", "x")]),
    Case("build", "--odometry", ("--odometry", "nope.tum")),
    Case("build", "--odometry", ("--odometry", "empty.tum"), make=("empty.tum",)),
    Case("build", "--odometry", ("--odometry", "adir"), make=("adir/",)),
    # kf localize
    Case("localize", "--out", ("--out", "taken"), make=("taken/",)),
    Case("localize", "--out", ("--out", "nodir/traj.tum")),
    Case("localize", "--csv", ("--csv", "taken"), make=("taken/",)),
    Case("localize", "--csv", ("--csv", "nodir/per-frame.csv")),
    Case("localize", "--csv", ("--csv", "traj.tum")),          # the same file as --out
    *_cases("localize", CAMERA_CASES),
    *_cases("localize", [("--min-similarity", "-1"), ("--min-similarity", "nan"),
                         ("--shortlist", "-1"), ("--max-searches", "-1"), ("--workers", "0"),
                         ("--frames", "nope.csv"), ("--fps", "0"), ("--fps", "-3"),
                         ("--fps", "inf")]),
    *_cases("localize", [("--retrieval", "tree")]),
    *_cases("demo", [("--retrieval", "tree")]),
    # kf places
    *_cases("places", [("--from", "rooms"), ("--max-ncut", "0"), ("--max-ncut", "nan"),
                       ("--max-ncut", "3"), ("--min-place-keyframes", "0"),
                       ("--min-place-keyframes", "1.5")]),
    # kf eval
    *_cases("eval", [("--frames", "nope.csv"), ("--scene", "nope.yaml"), ("--max-diff", "-1"),
                     ("--max-diff", "nan"), ("--kidnap-tolerance", "-1")]),
    # kf demo
    Case("demo", "--out", ("--out", "file.txt"), make=("file.txt",)),
    Case("demo", "--out", ("--out", "file.txt/demo"), make=("file.txt",)),
    *_cases("demo", [("--preset", "nosuch"), ("--workers", "-1"), ("--size", "320"),
                     ("--size", "0x0"), ("--size", "99999x240"), ("--seed", "-1"),
                     ("--shortlist", "-1"), ("--max-searches", "-1"),
                     ("--check-shortlist", "-1"), ("--every", "0"), ("--port", "70000"),
                     ("--port", "-1")]),
    # kf match, kf pairs
    *_cases("match", MATCH_CASES),
    *_cases("match", [("--report", "report.txt"), ("--report", "nodir/report.png")]),
    Case("match", "--report", ("--report", "dir.png"), make=("dir.png/",)),
    *_cases("pairs", MATCH_CASES),
    # kf mosaic
    Case("mosaic", "--out", ("--out", "mosaic.txt")),
    Case("mosaic", "--out", ("--out", "dir.png"), make=("dir.png/",)),
    Case("mosaic", "--out", ("--out", "mosaic.png"), make=("mosaic.json/",)),
    *_cases("mosaic", [("--scale", "0"), ("--scale", "-1"), ("--scale", "nan"),
                       ("--max-side", "1"), ("--max-side", "x"), ("--segment", "-1"),
                       ("--segment", "x"), ("--segment", "99")]),
    Case("mosaic", "--segment", ("--segment", "0", "--panels")),
    # an 18.9 GiB allocation in the issue: refused from the map's extent, before allocating
    Case("mosaic", "--max-side", ("--max-side", "100000", "--scale", "1e-5")),
    # kf calibrate
    Case("calibrate", "--out", ("--out", "camera.txt")),
    Case("calibrate", "--out", ("--out", "nodir/camera.yaml")),
    Case("calibrate", "--out", ("--out", "taken.yaml"), make=("taken.yaml/",)),
    Case("calibrate", "--out", ("--camera", "mine.yaml", "--out", "mine.yaml"), make=("mine.yaml",)),
    *_cases("calibrate", [("--camera", "nope.yaml"), ("--min-motion", "0"), ("--min-motion", "nan"),
                          ("--max-pairs", "1"), ("--max-pairs", "x"), ("--frame-step", "0")]),
    # kf merge, kf build --append, kf build-many
    Case("merge", "--out", ("--out", "file.txt"), make=("file.txt",)),
    Case("merge", "--out", ("--out", "taken"), make=("taken/",)),
    *_cases("merge", [("--min-agreeing-pairs", "0"), ("--min-agreeing-pairs", "x"),
                      ("--workers", "0"), ("--scheduler", "nohost"),
                      ("--scheduler", "tcp://host:99999")]),
    Case("build", "--append", ("--append", "nope.zarr")),
    Case("build", "--append", ("--append", "file.txt"), make=("file.txt",)),
    Case("build", "--append", ("--append", "taken"), make=("taken/",)),
    Case("build-many", "--out", ("--out", "file.txt"), make=("file.txt",)),
    *_cases("build-many", CAMERA_CASES),
    *_cases("build-many", [("--min-agreeing-pairs", "0"), ("--window", "0"), ("--ratio", "0"),
                           ("--workers", "0"), ("--scheduler", "nohost"),
                           ("--features", "surf"), ("--n-features", "0")]),
    # --scheduler of kf build, kf localize, kf demo (an unreachable one: tests/cli/test_scheduler.py)
    *[case for command in ("build", "localize", "demo")
      for case in _cases(command, [("--scheduler", "nohost"), ("--scheduler", "tcp://host:99999"),
                                   ("--scheduler", "http://host:8786")])],
    # kf simulate
    Case("simulate", "--out", ("--out", "file.txt"), make=("file.txt",)),
    *_cases("simulate", [("--run", "nosuch"), ("--size", "axb"), ("--seed", "-1")]),
]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Valid inputs of every command: the tiny runs, their map, an estimate, three images."""
    d = tmp_path_factory.mktemp("inputs")
    assert main(["simulate", "tiny", "--out", str(d / "study"), "--quiet"]) == 0
    assert main(["simulate", "tiny", "--run", "localize", "--out", str(d / "loc"),
                 "--quiet"]) == 0
    assert main(["build", str(d / "study"), "--out", str(d / "map.zarr"), "--workers", "2",
                 "--no-progress"]) == 0
    shutil.copy(d / "loc" / "groundtruth.tum", d / "estimate.tum")
    (d / "few").mkdir()
    for name in ("000000.png", "000003.png", "000006.png"):
        shutil.copy(d / "study" / "frames" / name, d / "few" / name)
    return d


def _listing(folder: Path) -> dict:
    """Every entry under ``folder`` (hidden ones too) with its size and modification time."""
    return {str(p.relative_to(folder)): (p.is_dir(), p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*")}


def _argv(case: Case, inputs: Path) -> list[str]:
    names = {"study": inputs / "study", "loc": inputs / "loc", "map": inputs / "map.zarr",
             "estimate": inputs / "estimate.tum", "groundtruth": inputs / "loc" / "groundtruth.tum",
             "a": inputs / "few" / "000000.png", "b": inputs / "few" / "000003.png",
             "few": inputs / "few"}
    return [a.format(**{k: str(v) for k, v in names.items()}) for a in BASE[case.command]] \
        + list(case.args)


def _refused(argv, workdir: Path, inputs: Path, capsys, monkeypatch) -> str:
    """Run ``kf argv`` in ``workdir``: exit 2, one stderr line, nothing made or changed."""
    monkeypatch.chdir(workdir)
    before, inputs_before = _listing(workdir), _listing(inputs)
    code = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert _listing(workdir) == before, "files made or changed in the working folder"
    assert _listing(inputs) == inputs_before, "the inputs changed"
    return lines[0]


@pytest.mark.bad_input
@pytest.mark.parametrize("case", CATALOGUE, ids=lambda c: c.id)
def test_a_bad_value_is_refused_before_any_work(case, inputs, tmp_path, capsys, monkeypatch):
    for name in case.make:
        if name.endswith("/"):
            (tmp_path / name).mkdir()
            (tmp_path / name / "something.txt").write_text("mine\n")
        else:
            (tmp_path / name).write_text("mine\n")
    line = _refused(_argv(case, inputs), tmp_path, inputs, capsys, monkeypatch)
    assert line.startswith(f"kf {case.command}: error: "), line
    assert case.flag in line, line


def _value_flags():
    """``(command, flag)`` of every option that takes a value, from the real parser."""
    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in commands.choices.items():
        if name in NOT_HERE:
            continue
        for action in sub._actions:
            if action.option_strings and action.nargs != 0:
                yield name, max(action.option_strings, key=len)


def test_every_value_flag_has_a_case():
    flags = set(_value_flags())
    covered = {(c.command, c.flag) for c in CATALOGUE}
    assert not flags - covered, f"flags without a bad-value case: {sorted(flags - covered)}"
    assert not covered - flags, f"cases for flags that do not exist: {sorted(covered - flags)}"
    assert {c for c, _ in flags} >= set(BASE), "a command of BASE has no value flag left?"


# ----------------------------------------------------------------------------- inputs
@pytest.mark.bad_input
def test_an_estimate_with_duplicated_timestamps_is_refused(inputs, tmp_path, capsys,
                                                           monkeypatch):
    lines = (inputs / "estimate.tum").read_text().splitlines()
    poses = [line for line in lines if line and not line.startswith("#")]
    (tmp_path / "twice.tum").write_text("\n".join(poses[:5] + [poses[4]] + poses[5:]) + "\n")
    line = _refused(["eval", "twice.tum", str(inputs / "loc" / "groundtruth.tum")], tmp_path,
                    inputs, capsys, monkeypatch)
    assert "twice.tum" in line and "duplicated timestamp" in line and "poses 5 and 6" in line


@pytest.mark.parametrize("argv", [["--help"], ["build", "--help"], ["--version"]])
def test_help_and_version_return_0(argv, capsys):
    assert main(argv) == 0
    assert capsys.readouterr().out


@pytest.mark.bad_input
@pytest.mark.parametrize("argv, words", [
    (["build"], "the following arguments are required"),
    (["nosuch"], "invalid choice"),
    (["match", "a.png", "b.png", "--nosuch"], "unrecognized arguments"),
])
def test_usage_errors_are_one_line(argv, words, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and words in lines[0], lines
    assert not list(tmp_path.iterdir())
