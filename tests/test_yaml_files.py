"""kfcore.yaml_files.read_yaml, the one YAML reader: plain data with the line of every key,
and a one-line refusal of what could make a small file expensive or ambiguous (issue 12, items
3 and 7)."""

from __future__ import annotations

import tracemalloc

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
import yaml

from kfcore.yaml_files import MAX_YAML_BYTES, YamlFileError, read_yaml


def alias_bomb(levels: int = 9, width: int = 9) -> str:
    """``a0: &a0 [x, ...]``, ``a1: &a1 [*a0, *a0, ...]``, ...: ``width ** levels`` items once expanded."""
    lines = ["a0: &a0 [" + ", ".join(["lol"] * width) + "]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


def _write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


def _refused(path, *needles, line=None, **kwargs) -> str:
    with pytest.raises(YamlFileError) as info:
        read_yaml(path, **kwargs)
    message = str(info.value)
    assert "\n" not in message, message
    prefix = f"{path}:{line}: " if line is not None else f"{path}"
    assert message.startswith(prefix), message
    for needle in needles:
        assert needle in message, message
    return message


# ----------------------------------------------------------------------------- plain data
def test_reads_plain_data_with_the_line_of_every_key(tmp_path):
    path = _write(tmp_path / "a.yaml", "name: x\n"            # 1
                                       "size: [320, 240]\n"   # 2
                                       "spaces:\n"            # 3
                                       "  - name: room\n"     # 4
                                       "    height: 2.5\n"    # 5
                                       "  - {name: hall}\n")  # 6
    data, lines = read_yaml(path)
    assert data == {"name": "x", "size": [320, 240],
                    "spaces": [{"name": "room", "height": 2.5}, {"name": "hall"}]}
    assert lines[("name",)] == 1 and lines[("size",)] == 2 and lines[("size", 1)] == 2
    assert lines[("spaces", 0)] == 4 and lines[("spaces", 0, "height")] == 5
    assert lines[("spaces", 1, "name")] == 6


@settings(max_examples=40)
@given(st.recursive(st.none() | st.booleans() | st.integers(-10**6, 10**6)
                    | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=8),
                    lambda inner: st.lists(inner, max_size=4)
                    | st.dictionaries(st.text(min_size=1, max_size=6), inner, max_size=4),
                    max_leaves=20))
def test_reads_what_safe_dump_writes(tmp_path_factory, value):
    """Oracle: anything PyYAML's safe_dump writes (no shared objects) reads back as yaml.safe_load does."""
    path = tmp_path_factory.mktemp("y") / "v.yaml"
    text = yaml.safe_dump(value, sort_keys=False)
    path.write_text(text, encoding="utf-8")
    data, _lines = read_yaml(path)
    assert data == yaml.safe_load(text)


def test_json_is_read_with_lines(tmp_path):
    path = _write(tmp_path / "s.json", '{\n  "a": 1,\n  "b": [1, {"c": 2}]\n}\n')
    data, lines = read_yaml(path)
    assert data == {"a": 1, "b": [1, {"c": 2}]} and lines[("b", 1, "c")] == 3


def test_empty_file_is_none(tmp_path):
    assert read_yaml(_write(tmp_path / "e.yaml", "# nothing\n")) == (None, {})


# ----------------------------------------------------------------------------- refused
@pytest.mark.bad_input
def test_alias_bomb_is_refused_at_its_first_anchor_with_memory_bounded(tmp_path):
    path = _write(tmp_path / "bomb.yaml", alias_bomb())   # 9**9 = 387 million items expanded
    tracemalloc.start()
    try:
        _refused(path, "aliases", "are not allowed here", line=1)
        _current, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 5 * 2**20, peak


@pytest.mark.bad_input
@pytest.mark.parametrize("text, line", [
    ("x: 1\ny: &a 2\n", 2),                # an anchor alone
    ("x: [1]\ny: *a\n", 2),                # an alias alone (undefined, refused all the same)
    ("- &a {k: 1}\n- *a\n", 1),
])
def test_any_anchor_or_alias_is_refused(tmp_path, text, line):
    _refused(_write(tmp_path / "a.yaml", text), "aliases", line=line)


@pytest.mark.bad_input
def test_merge_key_is_refused(tmp_path):
    _refused(_write(tmp_path / "m.yaml", "base: {a: 1}\nm:\n  <<: {a: 2}\n  b: 3\n"),
             "merge keys (<<) are not allowed", line=3)


@pytest.mark.bad_input
def test_a_10_mb_file_is_refused_without_parsing_it(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text("items:\n" + "  - 1\n" * (10 * 2**20 // 6), encoding="utf-8")
    message = _refused(path, "MiB", "at most 1 MiB")
    assert path.stat().st_size > 10 * 2**20 - 10 and "10 MiB" in message, message


@pytest.mark.bad_input
def test_a_stream_without_a_size_is_read_bounded(tmp_path):
    _refused("/dev/zero", "more than 1 MiB", max_bytes=MAX_YAML_BYTES)


@pytest.mark.bad_input
def test_the_size_limit_is_a_parameter(tmp_path):
    path = _write(tmp_path / "s.yaml", "a: " + "x" * 2000 + "\n")
    _refused(path, "at most 1 KiB", max_bytes=1024)
    assert read_yaml(path)[0] == {"a": "x" * 2000}


@pytest.mark.bad_input
@pytest.mark.parametrize("text", ["[" * 100_000 + "]" * 100_000, "a:\n" + "".join(
    f"{' ' * (2 * i)}- k{i}:\n" for i in range(1, 200)) + " " * 400 + "1\n"])
def test_deep_nesting_is_refused_not_a_recursion_error(tmp_path, text):
    _refused(_write(tmp_path / "deep.yaml", text), "nested more than 64 levels")


@pytest.mark.bad_input
def test_syntax_error_is_one_line_with_the_line(tmp_path):
    message = _refused(_write(tmp_path / "cam.yaml", "fx: 134.26\nfy: [1, 2\ncx: 3\n"),
                       "not valid YAML", "while parsing a flow sequence, from line 2", line=3)
    assert "<unicode string>" not in message and "^" not in message


@pytest.mark.bad_input
@pytest.mark.parametrize("text, line, words", [
    ("a: 1\nb: 2\na: 3\n", 3, "the key 'a' appears twice (first on line 1)"),
    ("? [1, 2]\n: 3\n", 1, "a key must be a plain name"),
    ("a: !!python/object/apply:os.system [echo hi]\n", 1, "python/object/apply:os.system is not "
                                                          "allowed here"),
    ("a: !!python/name:os.system ''\n", 1, "could not determine a constructor"),
    ("a: !custom {b: 1}\n", 1, "the YAML tag !custom is not allowed"),
    ("a: 1\n--- \nb: 2\n", 2, "a single document"),
    ("a: 1\nb: 'x\x01'\n", 2, "#x0001 is not allowed"),
    ("a: 1\n  b: 2\n", 2, "not valid YAML"),
])
def test_other_refusals_name_file_and_line(tmp_path, text, line, words):
    _refused(_write(tmp_path / "x.yaml", text), words, line=line)


@pytest.mark.bad_input
def test_file_problems_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.yaml: no such scene file"):
        read_yaml(tmp_path / "nope.yaml", what="scene file")
    (tmp_path / "folder.yaml").mkdir()
    _refused(tmp_path / "folder.yaml", "is a folder, not a camera file")
    (tmp_path / "bin.yaml").write_bytes(b"fx: \xff\xfe\n")
    _refused(tmp_path / "bin.yaml", "not a UTF-8 text file")
