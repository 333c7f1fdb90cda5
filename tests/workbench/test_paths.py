"""Paths named by a served page stay inside the served folder (workbench.state.paths.confine).

``confine`` is checked against a brute-force reference on a temporary tree with
symbolic links leading in, out, out and back in, dangling, looping and up
(``..``): the reference walks the path one component at a time with
``os.readlink`` (never ``os.path.realpath``), and every existing place an
accepted path reaches must be one of the real (non-link) entries of the tree.
"""

from __future__ import annotations

import os
from pathlib import Path, PurePosixPath
from unittest import mock

from hypothesis import given, settings, strategies as st
import pytest

from workbench.state import OUTSIDE, MapState, confine

LINKS = {  # name in the root -> target ({root}, {out} filled in)
    "in_link": "a/b", "abs_in": "{root}/a", "out_link": "{out}", "out_file": "{out}/secret",
    "out_dangling": "{out}/nothing", "in_dangling": "a/missing", "chain": "out_link/sub",
    "up": "..", "loop1": "loop2", "loop2": "loop1", "back_out": "out_link/back",
    "a/b/to_root": "../..", "a/self": ".",
}


def make_tree(base: Path) -> tuple[Path, Path]:
    """``(root, outside)``: a served folder full of links, and a folder beside it."""
    root, out = base / "served", base / "elsewhere"
    (root / "a" / "b").mkdir(parents=True)
    (root / "a" / "f").write_text("inside")
    (root / "maps" / "site.zarr").mkdir(parents=True)
    (root / "maps" / "site.zarr" / "zarr.json").write_text("{}")
    (out / "sub").mkdir(parents=True)
    (out / "secret").write_text("outside")
    os.symlink(str(root / "a"), out / "back")                   # outside, leading back in
    for name, target in LINKS.items():
        os.symlink(target.format(root=root, out=out), root / name)
    return root, out


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    return make_tree(tmp_path_factory.mktemp("confine"))


# -- the reference ------------------------------------------------------------------------
def walk(path: str) -> str | None:
    """Where ``path`` (absolute) leads, one component at a time; None on a link loop."""
    done: list[str] = []
    todo = path.split("/")
    hops = 0
    while todo:
        part = todo.pop(0)
        if part in ("", "."):
            continue
        if part == "..":
            if done:
                done.pop()
            continue
        here = "/" + "/".join(done + [part])
        if os.path.islink(here):
            hops += 1
            if hops > 40:
                return None
            target = os.readlink(here)
            if target.startswith("/"):
                done = []
            todo = target.split("/") + todo
        else:
            done.append(part)
    return "/" + "/".join(done)


def reference(root: Path, text: str, home: str):
    """``("inside", path)``, ``("loop", None)`` or the kind of refusal, by brute force."""
    text = text.strip()
    if not text:
        return ("empty", None)
    if any(ord(c) < 32 or ord(c) == 127 for c in text):
        return ("control", None)
    if ".." in text.split("/"):
        return ("dotdot", None)
    if text == "~" or text.startswith("~/"):
        text = home + text[1:]
    real_root = walk(str(root))
    target = walk(text if text.startswith("/") else real_root + "/" + text)
    if target is None:
        return ("loop", None)
    r, t = PurePosixPath(real_root).parts, PurePosixPath(target).parts
    return ("inside", target) if t[:len(r)] == r else ("outside", None)


def outcome(root, text):
    try:
        return ("inside", str(confine(root, text)))
    except ValueError as exc:
        msg = str(exc)
        assert "\n" not in msg
        kinds = {OUTSIDE: "outside", "give a path inside the served folder": "empty"}
        if msg in kinds:
            return (kinds[msg], None)
        if "control characters" in msg:
            return ("control", None)
        assert msg.startswith("'..' is not allowed"), msg
        return ("dotdot", None)


def real_entries(root: Path) -> set[str]:
    """The real (non-link) files and folders of the tree under ``root``, and ``root``."""
    found = {str(root)}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            p = os.path.join(folder, name)
            if not os.path.islink(p):
                found.add(p)
    return found


NAMES = ["a", "b", "f", "maps", "site.zarr", "zarr.json", "new.zarr", "x y", "secret", "sub",
         "back", "nothing", *sorted(n for n in LINKS if "/" not in n), "to_root", "self",
         ".", "..", "", "~", "~other"]
PREFIXES = ["", "/", "{root}/", "{out}/", "~/", "./", "  ", "/tmp/", "~"]
SUFFIXES = ["", "/", " ", "\x00", "\n", "/."]


@st.composite
def user_texts(draw):
    if draw(st.integers(0, 9)) == 0:
        return draw(st.text(max_size=30))
    parts = draw(st.lists(st.sampled_from(NAMES), max_size=5))
    return draw(st.sampled_from(PREFIXES)) + "/".join(parts) + draw(st.sampled_from(SUFFIXES))


@settings(max_examples=600)
@given(text=user_texts(), home_inside=st.booleans())
def test_confine_agrees_with_the_brute_force_reference(tree, text, home_inside):
    root, out = tree
    text = text.format(root=root, out=out) if "{" in text and "}" in text else text
    home = str(root / "a") if home_inside else str(out)
    with mock.patch.dict(os.environ, {"HOME": home}):
        got = outcome(root, text)
        want = reference(root, text, home)
    if want[0] == "loop":
        # a link loop reaches nothing: refused, or a path inside that cannot be opened
        assert got[0] == "outside" or (got[0] == "inside" and not os.path.exists(got[1])), got
        return
    assert got == want, (text, got, want)
    if got[0] == "inside" and os.path.lexists(got[1]):
        assert got[1] in real_entries(root), (text, got)


@pytest.mark.parametrize("text", [
    "{out}/secret", "{out}/nothing", "{out}", "/", "/etc/shadow", "/no/such/file",
    "out_link", "out_file", "out_dangling", "out_dangling/new.zarr", "chain", "chain/new.zarr",
    "up", "up/elsewhere/secret", "a/b/to_root/up/elsewhere", "~/x.zarr",
])
@pytest.mark.bad_input
def test_outside_is_one_message_that_says_nothing_about_existence(tree, text):
    root, out = tree
    text = text.format(out=out)
    with mock.patch.dict(os.environ, {"HOME": str(out)}):
        with pytest.raises(ValueError) as exc:
            confine(root, text)
    assert str(exc.value) == OUTSIDE


@pytest.mark.parametrize("text,message", [
    ("", "give a path"), ("   ", "give a path"), ("a\x00b", "control characters"),
    ("map.zarr\n", None), ("a/\nb", "control characters"), ("../elsewhere/secret", "'..'"),
    ("a/../a/f", "'..'"), ("maps/..", "'..'"),
])
@pytest.mark.bad_input
def test_bad_texts_are_refused_with_one_line(tree, text, message):
    root, _out = tree
    if message is None:                      # a trailing newline is surrounding blank: fine
        assert confine(root, text) == root / "map.zarr"
        return
    with pytest.raises(ValueError, match=message.replace("(", r"\(")) as exc:
        confine(root, text)
    assert "\n" not in str(exc.value)


def test_inside_paths_resolve_inside(tree):
    root, out = tree
    assert confine(root, "maps/site.zarr") == root / "maps" / "site.zarr"
    assert confine(root, f"{root}/maps/site.zarr") == root / "maps" / "site.zarr"
    assert confine(root, "in_link") == root / "a" / "b"
    assert confine(root, "abs_in/f") == root / "a" / "f"
    assert confine(root, "back_out") == root / "a"         # out and back in: where it lands
    assert confine(root, "new/folder/map.zarr") == root / "new" / "folder" / "map.zarr"
    assert confine(root, ".") == root
    with mock.patch.dict(os.environ, {"HOME": str(root / "a")}):
        assert confine(root, "~/f") == root / "a" / "f"
    assert confine(root, "~other/x") == root / "~other" / "x"  # no look-up of other users


# -- MapState with a root: open, save as, build -------------------------------------------
@pytest.fixture
def served(session, demo, tmp_path):
    """A MapState whose root is a fresh folder (the session's map opens: the server chose it)."""
    root = tmp_path / "served"
    root.mkdir()
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "secret.txt").write_text("no")
    m = MapState(session, root=str(root))
    assert m.kmap is not None and m.path == str(demo.map_path)
    return m, root, outside


@pytest.mark.bad_input
@pytest.mark.parametrize("action", ["open", "save_as", "build_out", "build_from"])
def test_outside_paths_are_refused_alike(served, demo, action):
    m, root, outside = served
    before = m.kmap
    texts = [str(outside / "secret.txt"), str(outside / "nothing.zarr"), "/etc/shadow",
             "/no/such/dir/map.zarr"]
    messages = []
    for text in texts:
        if action == "open":
            assert not m.open(text)
        elif action == "save_as":
            assert not m.save_as(text)
        elif action == "build_out":
            assert not m.build(demo.study, text)
        else:
            assert not m.build(text, root / "built.zarr")
        assert not m.ok and m.kmap is before and not m.building
        messages.append(m.message.replace(text, "PATH"))
    assert len(set(messages)) == 1 and messages[0].endswith(OUTSIDE), messages
    assert sorted(p.name for p in outside.iterdir()) == ["secret.txt"]   # nothing written
    assert list(root.iterdir()) == []
    assert not Path("/no/such").exists()


def test_inside_paths_work_relative_to_the_root(served):
    m, root, _outside = served
    assert m.save_as("maps/copy.zarr"), m.message      # parent folders inside are fine
    assert m.path == str(root / "maps" / "copy.zarr")
    assert m.open(str(root / "maps" / "copy.zarr")) and m.ok
    assert not m.open("../outside/secret.txt") and "'..'" in m.message
