"""The set-up scripts: `kf` lands on the PATH after the quick start, never over another `kf`.

`scripts/link-kf` (run by `scripts/setup-env`) is driven against temporary
folders through ``KF_BIN_DIR``, ``HOME`` and ``PATH``: no test touches
``/usr/local/bin`` or the user's home.
"""

from __future__ import annotations

import os
from pathlib import Path
import re
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[1]
LINK_KF = REPO / "scripts" / "link-kf"
#: the virtual environment running these tests (scripts/test: the checkout's .venv), whose kf
#: the link must reach
VENV = Path(sys.prefix)
SYSTEM_PATH = "/usr/bin:/bin"


def _link_kf(*args, path: str, home: Path, bin_dir: str | None = None, venv=None):
    env = {"PATH": path, "HOME": str(home), "LANG": "C.UTF-8"}
    if bin_dir is not None:
        env["KF_BIN_DIR"] = bin_dir
    if venv is not None:
        env["KF_VENV"] = str(venv)
    return subprocess.run(["bash", str(LINK_KF), *args], env=env, cwd=REPO, text=True,
                          capture_output=True, timeout=60)


def _fake_venv(root: Path) -> Path:
    """A folder shaped like a venv whose `kf` says who it is (no install needed)."""
    venv = root / "venv"
    (venv / "bin").mkdir(parents=True)
    for name, body in (("kf", 'echo "fake kf $*"'), ("python", 'exit 0')):
        exe = venv / "bin" / name
        exe.write_text(f"#!/bin/sh\n{body}\n")
        exe.chmod(0o755)
    return venv


@pytest.fixture
def home(tmp_path) -> Path:
    h = tmp_path / "home"
    h.mkdir()
    return h


def test_link_puts_the_real_kf_on_the_path(tmp_path, home):
    bin_dir = tmp_path / "bin"
    path = f"{bin_dir}:{SYSTEM_PATH}"
    res = _link_kf(path=path, home=home, bin_dir=str(bin_dir), venv=VENV)
    assert res.returncode == 0, res.stderr
    link = bin_dir / "kf"
    assert link.is_symlink() and os.readlink(link) == str(VENV.resolve() / "bin" / "kf")
    assert f"linked {link}" in res.stdout
    # the README's `kf ...` lines now work as written, from a shell with that PATH
    run = subprocess.run(["bash", "-c", "kf --version"], env={"PATH": path, "HOME": str(home)},
                         text=True, capture_output=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert run.stdout.startswith("kf ")
    # a second run finds it in place and says nothing
    again = _link_kf(path=path, home=home, bin_dir=str(bin_dir), venv=VENV)
    assert again.returncode == 0 and again.stdout == ""
    assert os.readlink(link) == str(VENV.resolve() / "bin" / "kf")


def test_foreign_kf_file_is_not_overwritten(tmp_path, home):
    venv = _fake_venv(tmp_path)
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    foreign = bin_dir / "kf"
    foreign.write_text("#!/bin/sh\necho someone else's kf\n")
    foreign.chmod(0o755)
    before = foreign.read_bytes(), foreign.stat().st_mtime_ns
    res = _link_kf(str(venv), path=f"{bin_dir}:{SYSTEM_PATH}", home=home, bin_dir=str(bin_dir))
    assert res.returncode == 0
    assert not foreign.is_symlink()
    assert (foreign.read_bytes(), foreign.stat().st_mtime_ns) == before
    assert "left alone" in res.stdout
    assert f'export PATH="{venv}/bin:$PATH"' in res.stdout     # the one line to run instead


def test_foreign_kf_link_is_not_replaced(tmp_path, home):
    venv = _fake_venv(tmp_path)
    other = _fake_venv(tmp_path / "other-checkout")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "kf").symlink_to(other / "bin" / "kf")
    res = _link_kf(str(venv), path=f"{bin_dir}:{SYSTEM_PATH}", home=home, bin_dir=str(bin_dir))
    assert res.returncode == 0
    assert os.readlink(bin_dir / "kf") == str(other / "bin" / "kf")
    assert "left alone" in res.stdout and str(other / "bin" / "kf") in res.stdout


def test_default_is_local_bin_when_it_is_on_the_path(tmp_path, home):
    # no KF_BIN_DIR; /usr/local/bin is not on this PATH, so even root falls back to ~/.local/bin
    venv = _fake_venv(tmp_path)
    local_bin = home / ".local" / "bin"                       # on the PATH, not yet created
    path = f"{local_bin}:{SYSTEM_PATH}"
    res = _link_kf(str(venv), path=path, home=home)
    assert res.returncode == 0, res.stderr
    assert os.readlink(local_bin / "kf") == str(venv / "bin" / "kf")
    run = subprocess.run(["bash", "-c", "kf info x"], env={"PATH": path}, text=True,
                         capture_output=True, timeout=30)
    assert run.stdout.strip() == "fake kf info x"


def test_no_folder_to_link_into_prints_the_line_to_run(tmp_path, home):
    venv = _fake_venv(tmp_path)
    res = _link_kf(str(venv), path=SYSTEM_PATH, home=home)
    assert res.returncode == 0
    assert "not on your PATH" in res.stdout
    assert f'export PATH="{venv}/bin:$PATH"' in res.stdout
    assert not (home / ".local").exists()


def test_bin_dir_none_links_nothing(tmp_path, home):
    venv = _fake_venv(tmp_path)
    local_bin = home / ".local" / "bin"
    res = _link_kf(str(venv), path=f"{local_bin}:{SYSTEM_PATH}", home=home, bin_dir="none")
    assert res.returncode == 0
    assert not local_bin.exists()
    assert "export PATH=" in res.stdout


def test_a_bin_dir_off_the_path_is_linked_and_named(tmp_path, home):
    venv = _fake_venv(tmp_path)
    bin_dir = tmp_path / "elsewhere"
    res = _link_kf(str(venv), path=SYSTEM_PATH, home=home, bin_dir=str(bin_dir))
    assert res.returncode == 0
    assert (bin_dir / "kf").is_symlink()
    assert f"{bin_dir} is not on your PATH" in res.stdout


@pytest.mark.bad_input
def test_missing_venv_is_a_one_line_error(tmp_path, home):
    res = _link_kf(str(tmp_path / "nope"), path=SYSTEM_PATH, home=home,
                   bin_dir=str(tmp_path / "bin"))
    assert res.returncode == 1
    assert len(res.stderr.strip().splitlines()) == 1 and "no virtual environment" in res.stderr
    assert not (tmp_path / "bin").exists()


def test_setup_env_links_kf_before_it_changes_the_path(tmp_path, home):
    venv = _fake_venv(tmp_path)
    stamp = venv / ".kfmap-installed"
    stamp.touch()
    future = (REPO / "pyproject.toml").stat().st_mtime + 3600   # installed: no pip run
    os.utime(stamp, (future, future))
    bin_dir = tmp_path / "bin"
    path = f"{bin_dir}:{SYSTEM_PATH}"
    env = {"PATH": path, "HOME": str(home), "KF_VENV": str(venv), "KF_BIN_DIR": str(bin_dir)}
    res = subprocess.run(["bash", "-c", 'source scripts/setup-env && echo "VENV=$VENV"'],
                         env=env, cwd=REPO, text=True, capture_output=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "installing" not in res.stdout and "creating" not in res.stdout
    assert f"linked {bin_dir / 'kf'}" in res.stdout
    assert f"VENV={venv}" in res.stdout
    run = subprocess.run(["bash", "-c", "kf demo --quick"], env={"PATH": path}, text=True,
                         capture_output=True, timeout=30)
    assert run.stdout.strip() == "fake kf demo --quick"


def test_scripts_are_executable():
    for name in ("demo", "test", "link-kf", "strip-notebooks"):
        assert os.access(REPO / "scripts" / name, os.X_OK), f"scripts/{name} is not executable"


def test_readme_quick_start_is_two_commands_and_says_where_kf_is():
    text = (REPO / "README.md").read_text(encoding="utf-8")
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```\n(.*?)```", quick, flags=re.S).group(1)
    assert block.split("\n")[:-1] == ["scripts/demo", "scripts/test"]
    assert "~/.local/bin" in quick and "/usr/local/bin" in quick and ".venv/bin/kf" in quick


def test_dead_link_of_a_deleted_checkout_is_replaced(tmp_path, home):
    venv = _fake_venv(tmp_path)
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "kf").symlink_to(tmp_path / "deleted-clone" / ".venv" / "bin" / "kf")
    res = _link_kf(str(venv), path=f"{bin_dir}:{SYSTEM_PATH}", home=home, bin_dir=str(bin_dir))
    assert res.returncode == 0
    assert os.readlink(bin_dir / "kf") == str(venv / "bin" / "kf")
    assert "replaced the dead link" in res.stdout


def test_dead_link_into_an_existing_folder_is_left_alone(tmp_path, home):
    # its folder still exists: maybe a kf about to be reinstalled there; not ours to touch
    venv = _fake_venv(tmp_path)
    other_bin = tmp_path / "other" / "bin"
    other_bin.mkdir(parents=True)
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "kf").symlink_to(other_bin / "kf")
    res = _link_kf(str(venv), path=f"{bin_dir}:{SYSTEM_PATH}", home=home, bin_dir=str(bin_dir))
    assert os.readlink(bin_dir / "kf") == str(other_bin / "kf")
    assert "left alone" in res.stdout
