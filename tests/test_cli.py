"""The real ``marl-gn`` command, run in a subprocess."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from marl_gn.config import load_recipe

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = Path(sys.executable).with_name("marl-gn")
COMMAND = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "marl_gn.cli"]


def marl_gn(*args, cwd=ROOT, env=None):
    return subprocess.run(
        [*COMMAND, *args], capture_output=True, text=True, cwd=cwd, timeout=120, env=env
    )


def test_help_lists_only_working_subcommands():
    out = marl_gn("--help")
    assert out.returncode == 0
    commands = ("show", "recipes", "predict", "train", "evaluate", "sweep", "plot", "dashboard")
    for present in commands:  # a long name has its help on the next line
        assert re.search(rf"^    {present}(\s|$)", out.stdout, re.MULTILINE), present


def test_show_prints_the_resolved_recipe_which_loads_back(tmp_path):
    out = marl_gn("show", "quickstart", "env.num_agents=10", "logger.wandb.tags=[a,b]")
    assert out.returncode == 0, out.stderr
    data = yaml.safe_load(out.stdout)
    assert data["env"]["num_agents"] == 10 and data["logger"]["wandb"]["tags"] == ["a", "b"]
    saved = tmp_path / "shown.yaml"
    saved.write_text(out.stdout)
    expected = load_recipe("quickstart", ["env.num_agents=10", "logger.wandb.tags=[a,b]"])
    assert load_recipe(saved) == expected


def test_recipes_lists_the_shipped_recipes_one_line_each_with_its_summary(tmp_path):
    from marl_gn.config import available_recipes, load_recipe

    out = marl_gn("recipes", cwd=tmp_path)  # the package's recipes, from any folder
    assert out.returncode == 0, out.stderr
    lines = {line.split()[0]: line for line in out.stdout.splitlines()[1:]}
    assert set(lines) == set(available_recipes())
    for name, line in lines.items():
        summary = load_recipe(name, command=None).summary
        assert summary and line.endswith(summary), name  # every shipped recipe says what it is for
    assert lines["spread_n30"].split()[1:5] == ["train", "simple_spread", "gn_maddpg", "30"]
    assert lines["predict_state_in"].split()[1:4] == ["predict", "simple_spread", "in"]


def test_a_users_recipe_folder_is_found_by_name_and_its_summary_is_not_inherited(tmp_path):
    from marl_gn.config import RECIPES_ENV

    own = tmp_path / "mine"
    own.mkdir()
    (own / "my_spread.yaml").write_text("extends: quickstart\nenv: {num_agents: 4}\n")
    env = {**os.environ, RECIPES_ENV: str(own)}
    out = marl_gn("recipes", cwd=tmp_path, env=env)
    assert out.returncode == 0, out.stderr
    mine = next(line for line in out.stdout.splitlines() if line.startswith("my_spread"))
    assert mine.split()[4] == "4" and mine.endswith("(no summary)")
    shown = marl_gn("show", "my_spread", cwd=tmp_path, env=env)
    assert shown.returncode == 0 and "num_agents: 4" in shown.stdout


@pytest.fixture
def bad_recipes(tmp_path):
    files = {
        "unknown.yaml": "env:\n  num_agnts: 3\n",
        "wrong_type.yaml": "seed: three\n",
        "invalid.yaml": "env:\n  backend: gym\n",
        "twice.yaml": "seed: 1\ncontrol:\n  actor_lr: 0.01\nenv: {}\ncontrol:\n  critic_lr: 0.1\n",
    }
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    return tmp_path


@pytest.mark.parametrize(
    ("file", "overrides", "expected"),
    [
        ("unknown.yaml", [], "env.num_agnts: unknown key (allowed: task, num_agents,"),
        ("wrong_type.yaml", [], "seed: expected int, got 'three' (str)"),
        ("invalid.yaml", [], "env.backend: invalid value 'gym' (allowed: pettingzoo, vmas, torch)"),
        ("twice.yaml", [], "duplicate key 'control' (lines 2 and 5); write each key once"),
        (None, ["env.num_agnts=3"], "override 'env.num_agnts=3': env.num_agnts: unknown key"),
        (None, ["seed=x"], "override 'seed=x': seed: expected int, got 'x' (str)"),
        (None, ["env.max_steps=0"], "override 'env.max_steps=0': env.max_steps: invalid value 0"),
        (None, ["control.total_frames=100.5"], "got 100.5 (float); write 100 or 101"),
        (None, ["logger.backends=[csv]"], "invalid value 'csv' (allowed: wandb, tensorboard)"),
        (None, ["seed"], "override 'seed': expected key=value"),
    ],
)
def test_recipe_errors_print_one_line_and_exit_2(bad_recipes, file, overrides, expected):
    recipe = str(bad_recipes / file) if file else "quickstart"
    out = marl_gn("show", recipe, *overrides)
    assert out.returncode == 2
    assert out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert lines[0].startswith("marl-gn: error: ")
    assert expected in lines[0]
    if file:
        assert str(bad_recipes / file) in lines[0]
    assert "Traceback" not in out.stderr


def test_missing_recipe_is_a_one_line_error():
    out = marl_gn("show", "no_such_recipe")
    assert out.returncode == 2
    line = out.stderr.strip()
    assert line.startswith("marl-gn: error: no_such_recipe: recipe not found (available: ")
    assert "quickstart" in line and "\n" not in line


def test_debug_shows_the_traceback():
    out = marl_gn("--debug", "show", "quickstart", "seed=x")
    assert out.returncode != 0
    assert "Traceback" in out.stderr and "RecipeError" in out.stderr


def test_recipe_found_from_another_working_directory(tmp_path):
    out = marl_gn("show", "quickstart", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert yaml.safe_load(out.stdout)["name"] == "quickstart"


def test_make_train_runs_the_train_command_on_the_recipe():
    out = subprocess.run(
        ["make", "-n", "train", "RECIPE=marl_gn/recipes/spread_ddpg.yaml"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert out.returncode == 0, out.stderr
    assert "marl-gn train marl_gn/recipes/spread_ddpg.yaml" in out.stdout


def test_overrides_may_follow_the_options():
    from marl_gn.cli import build_parser

    args = build_parser().parse_args(["train", "quickstart", "--no-progress", "seed=1", "a.b=2"])
    assert args.recipe == "quickstart" and args.overrides == ["seed=1", "a.b=2"]
    assert args.no_progress
    args = build_parser().parse_args(["predict", "predict_state_gn", "seed=1"])
    assert args.overrides == ["seed=1"]


def test_warnings_of_other_packages_go_to_the_log_file_not_stderr(tmp_path):
    import logging
    import warnings

    import marl_gn.cli
    from marl_gn.cli import third_party_warnings_to_log
    from marl_gn.runs import setup_logging

    setup_logging(tmp_path / "log.txt")
    shown = []  # what would reach stderr
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = lambda message, *args, **kwargs: shown.append(str(message))
        with third_party_warnings_to_log():
            warnings.warn_explicit(  # as torch.jit.script warns while torchrl imports
                "`torch.jit.script` is deprecated", FutureWarning, "/site-packages/torch/x.py", 1
            )
            warnings.warn_explicit("marl_gn's own", UserWarning, marl_gn.cli.__file__, 1)
    assert shown == ["marl_gn's own"]
    for handler in logging.getLogger("marl_gn").handlers:
        handler.flush()
    assert "FutureWarning: `torch.jit.script` is deprecated" in (tmp_path / "log.txt").read_text()


def test_commands_md_is_generated_from_the_parser_in_plain_text():
    from marl_gn.cli_reference import reference

    text = reference()
    assert (ROOT / "docs" / "commands.md").read_text() == text, "run make docs"
    for name in ("train", "evaluate", "export", "recipes", "sweep"):
        assert f"## `marl-gn {name}`" in text
    inside = re.sub(r"^```.*$", "", text, flags=re.M)  # the help, without the code fences
    assert "``" not in inside and ":func:" not in inside  # no reStructuredText left
