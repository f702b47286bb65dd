from pathlib import Path

import pytest

from marl_gn.config import RecipeConfig, RecipeError, load_recipe, save_recipe


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.fixture
def recipes(tmp_path):
    write(tmp_path / "base.yaml", "seed: 1\nenv:\n  num_agents: 3\n  max_steps: 30\n")
    write(tmp_path / "child.yaml", "extends: base\nenv:\n  num_agents: 10\n")
    return tmp_path


def test_defaults_are_the_schema_defaults():
    assert load_recipe({}) == RecipeConfig()


def test_extends_merges_sections_key_by_key(recipes):
    cfg = load_recipe(recipes / "child.yaml")
    assert (cfg.seed, cfg.env.num_agents, cfg.env.max_steps) == (1, 10, 30)
    assert cfg.name == "child"


def test_extends_a_list_later_wins(tmp_path):
    write(tmp_path / "a.yaml", "seed: 1\ndevice: cuda\n")
    write(tmp_path / "b.yaml", "seed: 2\n")
    cfg = load_recipe(write(tmp_path / "c.yaml", "extends: [a, b.yaml]\n"))
    assert (cfg.seed, cfg.device) == (2, "cuda")


def test_extends_cycle_is_an_error(tmp_path):
    write(tmp_path / "a.yaml", "extends: b\n")
    write(tmp_path / "b.yaml", "extends: a\n")
    with pytest.raises(RecipeError, match="cycle: a.yaml -> b.yaml -> a.yaml"):
        load_recipe(tmp_path / "a.yaml")


def test_name_set_in_file_wins_over_stem(tmp_path):
    assert load_recipe(write(tmp_path / "x.yaml", "name: other\n")).name == "other"


def test_nested_overrides_and_types(recipes):
    cfg = load_recipe(
        recipes / "child.yaml",
        ["env.num_agents=4", "deterministic=true", "env.task_kwargs.local_ratio=0.25", "seed=9"],
    )
    assert cfg.env.num_agents == 4
    assert cfg.deterministic is True
    assert cfg.env.task_kwargs == {"local_ratio": 0.25}
    assert cfg.seed == 9


def test_list_overrides_whole_and_by_index():
    cfg = load_recipe({}, ["logger.wandb.tags=[a, b, c]", "logger.wandb.tags.1=z"])
    assert cfg.logger.wandb.tags == ["a", "z", "c"]
    cfg = load_recipe({}, ["logger.backends=[wandb, tensorboard]"])
    assert cfg.logger.backends == ["wandb", "tensorboard"]


def test_null_override():
    assert load_recipe({"env": {"num_agents": 3}}, ["env.num_agents=null"]).env.num_agents is None


def test_int_is_accepted_for_float_but_not_bool_for_int():
    with pytest.raises(RecipeError, match="seed: expected int, got True"):
        load_recipe({"seed": True})


def test_interpolation_is_resolved():
    cfg = load_recipe({"env": {"num_agents": 5, "num_envs": "${env.num_agents}"}})
    assert cfg.env.num_envs == 5


def test_saved_recipe_loads_back_equal(tmp_path, recipes):
    cfg = load_recipe(recipes / "child.yaml", ["logger.wandb.tags=[x]", "env.task_kwargs.a=1"])
    path = save_recipe(cfg, tmp_path / "saved.yaml")
    assert load_recipe(path) == cfg


@pytest.mark.parametrize(
    ("data", "overrides", "expected"),
    [
        ({"sed": 1}, [], "recipe: sed: unknown key (allowed: name, summary, seed,"),
        ({"env": {"tsk": "x"}}, [], "did you mean 'task'?"),
        ({}, ["env.num_agents=abc"], "override 'env.num_agents=abc': env.num_agents: expected int"),
        ({}, ["env.num_agents=0"], "env.num_agents: invalid value 0 (allowed: >= 1)"),
        ({}, ["env.backend=gym"], "invalid value 'gym' (allowed: pettingzoo, vmas, torch)"),
        ({}, ["device=tpu"], "invalid device 'tpu' (allowed: cpu, cuda, cuda:N, mps)"),
        ({}, ["seed"], "override 'seed': expected key=value"),
        ({}, ["logger.wandb.tags.3=x"], "invalid list index (list has 0 items)"),
        ({"env": 3}, [], "env: expected a mapping of settings, got 3 (int)"),
        ({"name": "a b"}, [], "invalid name 'a b'"),
        ({"logger": {"backends": "wandb"}}, [], "expected list of one of 'wandb', 'tensorboard'"),
    ],
)
def test_errors_name_source_key_and_allowed(data, overrides, expected):
    with pytest.raises(RecipeError) as info:
        load_recipe(data, overrides)
    message = str(info.value)
    assert expected in message
    assert "\n" not in message


def test_error_names_the_file_that_set_the_key(recipes):
    write(recipes / "bad.yaml", "extends: child\nenv:\n  max_steps: -1\n")
    with pytest.raises(RecipeError) as info:
        load_recipe(recipes / "bad.yaml")
    assert str(info.value).startswith(f"{(recipes / 'bad.yaml').resolve()}: env.max_steps:")


def test_error_in_a_base_names_the_base(recipes):
    write(recipes / "base.yaml", "seed: -3\n")
    with pytest.raises(RecipeError, match=r"base\.yaml: seed: invalid value -3"):
        load_recipe(recipes / "child.yaml")


def test_invalid_yaml_names_the_line(tmp_path):
    path = write(tmp_path / "broken.yaml", "seed: 1\nenv: [\n")
    with pytest.raises(RecipeError, match=r"broken\.yaml: .* at line \d"):
        load_recipe(path)


def test_not_a_mapping(tmp_path):
    with pytest.raises(RecipeError, match="a recipe must be a mapping, got list"):
        load_recipe(write(tmp_path / "l.yaml", "- 1\n"))


def test_missing_recipe_lists_available():
    with pytest.raises(RecipeError, match=r"recipe not found \(available: .*quickstart"):
        load_recipe("no_such_recipe")


def test_shipped_recipes_by_name():
    assert load_recipe("quickstart").env.num_agents == 3


@pytest.mark.parametrize("text", ["1e-3", "1E-3", "+2e5", "1.5e-2", "0.001"])
def test_scientific_notation_is_a_float_in_files_and_overrides(tmp_path, text):
    from marl_gn.config.loader import parse_yaml

    assert isinstance(parse_yaml(text), float)
    path = write(tmp_path / "lr.yaml", f"predict:\n  lr: {text}\n")
    assert load_recipe(path).predict.lr == float(text)
    assert load_recipe({}, [f"predict.lr={text}"]).predict.lr == float(text)


def test_integers_and_strings_stay_what_they_are():
    from marl_gn.config.loader import parse_yaml

    assert parse_yaml("1000") == 1000 and parse_yaml("e5") == "e5" and parse_yaml("1e") == "1e"


def test_a_recipe_copied_out_of_the_repository_still_extends_the_shipped_ones(tmp_path):
    shipped = Path(__file__).resolve().parents[2] / "marl_gn" / "recipes" / "quickstart.yaml"
    copy = write(tmp_path / "mine.yaml", shipped.read_text())  # `extends: spread_tuned`
    cfg = load_recipe(copy, ["seed=5"])
    assert cfg.name == "mine" and cfg.seed == 5
    assert cfg.control.algorithm == load_recipe("quickstart").control.algorithm
    # a recipe beside it still wins over a shipped one of the same name
    write(tmp_path / "spread_tuned.yaml", "seed: 9\n")
    assert load_recipe(copy).seed == 9


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("extends: 3\n", "extends: expected a recipe name or a list of them, got 3"),
        ("extends: {a: 1}\n", "extends: expected a recipe name or a list of them"),
    ],
)
def test_extends_of_another_type_is_a_recipe_error(tmp_path, text, message):
    with pytest.raises(RecipeError, match=message):
        load_recipe(write(tmp_path / "r.yaml", text))


def test_a_recipe_that_is_not_utf8_text_is_a_recipe_error(tmp_path):
    path = tmp_path / "r.yaml"
    path.write_bytes(b"seed: 1\n\xff\xfe\n")
    with pytest.raises(RecipeError, match=r"r.yaml: not UTF-8 text \(byte 8\)"):
        load_recipe(path)


def test_nested_yaml_aliases_are_refused_before_they_expand(tmp_path):
    lines = ["a0: &a0 [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]"]
    lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
    text = "env:\n  task_kwargs:\n" + "".join(f"    {line}\n" for line in lines)
    path = write(tmp_path / "lol.yaml", text)  # 1e9 values once expanded
    assert path.stat().st_size < 2048
    with pytest.raises(RecipeError, match="aliases expand to more than 100,000 values"):
        load_recipe(path)  # counted on the shared nodes, never expanded
    small = write(tmp_path / "ok.yaml", "env:\n  task_kwargs:\n    a: &a [1, 2]\n    b: *a\n")
    assert load_recipe(small).env.task_kwargs == {"a": [1, 2], "b": [1, 2]}


def test_a_recipe_file_too_large_is_refused_before_it_is_parsed(tmp_path, monkeypatch):
    import marl_gn.config.loader as loader

    def never(text):
        raise AssertionError("a file above the bound must not be parsed")

    monkeypatch.setattr(loader, "parse_yaml", never)
    lines = "".join(f"    k{i}: {i}\n" for i in range(12_000))  # plain keys, no alias
    path = write(tmp_path / "big.yaml", "env:\n  task_kwargs:\n" + lines)
    assert path.stat().st_size > loader.MAX_RECIPE_BYTES
    with pytest.raises(RecipeError, match=r"big.yaml: is \d+ kB, larger than a recipe may be"):
        load_recipe(path)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("name=..", "invalid name '..'"),
        ("name=.", "invalid name '.'"),
        ("name=" + "x" * 300, "a name of 300 characters"),
        ("control.actor_lr=.inf", "control.actor_lr: expected a finite number, got inf"),
        ("control.critic_lr=.nan", "control.critic_lr: expected a finite number, got nan"),
    ],
)
def test_names_that_leave_their_folder_and_non_finite_numbers_are_refused(override, message):
    with pytest.raises(RecipeError, match=message):
        load_recipe({}, [override])


def test_a_recipe_with_a_section_given_twice_is_refused_naming_the_key_file_and_lines(tmp_path):
    path = write(tmp_path / "x.yaml", "seed: 1\ncontrol:\n  total_frames: 200\ncontrol:\n  a: 1\n")
    with pytest.raises(RecipeError) as info:
        load_recipe(path)  # PyYAML alone keeps the second block and drops total_frames
    expected = f"{path.resolve()}: duplicate key 'control' (lines 2 and 4); write each key once"
    assert str(info.value) == expected


def test_a_key_given_twice_three_levels_deep_is_refused(tmp_path):
    text = "control:\n  eval:\n    episodes: 2\n    every_frames: 100\n    episodes: 3\n"
    with pytest.raises(RecipeError, match=r"'control.eval.episodes' \(lines 3 and 5\)"):
        load_recipe(write(tmp_path / "deep.yaml", text))


def test_a_key_given_twice_in_a_file_it_extends_names_that_file(tmp_path):
    write(tmp_path / "parent.yaml", "env:\n  num_agents: 3\n  num_agents: 4\n")
    child = write(tmp_path / "child.yaml", "extends: parent\nseed: 2\n")
    with pytest.raises(RecipeError) as info:
        load_recipe(child)
    assert str(info.value).startswith(f"{(tmp_path / 'parent.yaml').resolve()}: duplicate key")
    assert "'env.num_agents' (lines 2 and 3)" in str(info.value)


def test_a_saved_recipe_yaml_with_a_key_given_twice_is_refused(tmp_path):
    path = save_recipe(load_recipe({}), tmp_path / "recipe.yaml")  # what --resume reads
    path.write_text(path.read_text() + "seed: 5\n")
    with pytest.raises(RecipeError, match=r"recipe.yaml: duplicate key 'seed' \(lines 3 and \d+"):
        load_recipe(path, command="train")


def test_a_key_given_twice_in_an_override_value_is_refused():
    with pytest.raises(RecipeError) as info:
        load_recipe({}, ["env.task_kwargs={a: 1, a: 2}"])
    assert str(info.value) == (
        "override 'env.task_kwargs={a: 1, a: 2}': env.task_kwargs: duplicate key 'a'; "
        "write each key once"
    )


@pytest.mark.parametrize(
    ("text", "value"), [("1e5", 100_000), ("2e3", 2000), ("1.5e3", 1500), ("100000.0", 100_000)]
)
def test_a_whole_number_written_as_a_float_loads_as_an_int(tmp_path, text, value):
    from_file = load_recipe(write(tmp_path / "r.yaml", f"control:\n  total_frames: {text}\n"))
    from_override = load_recipe({}, [f"control.total_frames={text}"])
    for frames in (from_file.control.total_frames, from_override.control.total_frames):
        assert frames == value and type(frames) is int


def test_a_float_that_is_not_whole_is_refused_with_the_ints_to_write(tmp_path):
    with pytest.raises(RecipeError) as info:
        load_recipe(write(tmp_path / "r.yaml", "control:\n  total_frames: 100.5\n"))
    assert str(info.value) == (
        f"{(tmp_path / 'r.yaml').resolve()}: control.total_frames: expected int, got 100.5 "
        "(float); write 100 or 101"
    )
    with pytest.raises(RecipeError, match=r"invalid value -100 \(allowed: >= 1\)"):
        load_recipe({}, ["env.num_agents=-1e2"])  # converted, then held to the field's bounds


def test_a_renamed_recipes_old_name_still_loads_the_new_file():
    from marl_gn.config import available_recipes
    from marl_gn.config.loader import RENAMED

    for old, new in RENAMED.items():
        assert new in available_recipes() and old not in available_recipes()
        assert load_recipe(old) == load_recipe(new)  # the new file, under its new name
