"""Every YAML marl_gn reads refuses a key given twice, at any depth, naming it and both lines."""

import pytest
import yaml

from marl_gn.config.yaml_files import (
    DuplicateKeyError,
    RecipeLoader,
    UniqueKeyLoader,
    parse_yaml,
    read_yaml,
)
from marl_gn.errors import FileFormatError


@pytest.mark.parametrize(
    ("text", "key", "lines"),
    [
        ("seed: 1\ncontrol:\n  a: 1\nenv: {}\ncontrol:\n  b: 2\n", "control", (2, 5)),
        (
            "control:\n  eval:\n    episodes: 2\n    every: 1\n    episodes: 3\n",
            "control.eval.episodes",
            (3, 5),
        ),
        ("a:\n  b:\n    c:\n      d: 1\n      d: 2\n", "a.b.c.d", (4, 5)),
        ("tags:\n- x: 1\n- y: 1\n  y: 2\n", "tags.1.y", (3, 4)),
        ("env: {num_agents: 3, num_agents: 4}\n", "env.num_agents", (1, 1)),
        ("yes: 1\nno_key: 1\ntrue: 2\n", "true", (1, 3)),  # `yes` and `true` are one key
    ],
)
@pytest.mark.parametrize("loader", [RecipeLoader, UniqueKeyLoader])
def test_a_key_given_twice_names_the_key_and_both_lines(text, key, lines, loader):
    with pytest.raises(DuplicateKeyError) as info:
        parse_yaml(text, loader)
    assert info.value.key == key
    assert info.value.lines == lines
    assert isinstance(info.value, yaml.YAMLError)  # caught where invalid YAML is


def test_the_message_is_one_line():
    with pytest.raises(DuplicateKeyError) as info:
        parse_yaml("a: 1\nb: 2\na: 3\n")
    assert str(info.value) == "duplicate key 'a' (lines 1 and 3)"
    with pytest.raises(DuplicateKeyError, match=r"^duplicate key 'a.x' \(twice on line 1\)$"):
        parse_yaml("a: {x: 1, x: 2}\n")


def test_the_same_key_in_other_mappings_a_merge_and_keys_of_other_types_are_allowed():
    text = "a: {x: 1}\nb: {x: 2}\nbase: &base {x: 1, y: 2}\nc:\n  <<: *base\n  x: 3\n1: i\n'1': s\n"
    data = parse_yaml(text)
    assert data["c"] == {"x": 3, "y": 2} and data[1] == "i" and data["1"] == "s"


def test_aliases_of_aliases_are_checked_once_each():
    lines = ["a0: &a0 [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
    data = parse_yaml("\n".join(lines))  # 1e9 values once expanded: a walk of them never ends
    assert len(data) == 9


def test_recipes_read_1e3_as_a_float_files_marl_gn_writes_as_yaml_safe_load_does():
    assert parse_yaml("x: 1e3") == {"x": 1000.0}
    assert parse_yaml("x: 1e3", UniqueKeyLoader) == yaml.safe_load("x: 1e3") == {"x": "1e3"}


def test_read_yaml_refuses_a_duplicate_and_invalid_yaml_as_a_file_format_error(tmp_path):
    path = tmp_path / "job.yaml"
    path.write_text("status: running\nseed: 0\nstatus: done\n")
    with pytest.raises(FileFormatError) as info:
        read_yaml(path)
    expected = f"{path}: duplicate key 'status' (lines 1 and 3); write each key once"
    assert str(info.value) == expected
    path.write_text("status: [done\n")
    with pytest.raises(FileFormatError, match=r"job.yaml: .* at line 2$"):
        read_yaml(path)
    path.write_text("status: done\n")
    assert read_yaml(path) == {"status": "done"}
