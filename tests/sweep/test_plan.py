"""Sweep plans: seeds and grid parsing, validation of every point before any job runs."""

from datetime import datetime

import pytest

from marl_gn.config import RecipeError, load_recipe, recipe_command
from marl_gn.sweep.plan import (
    SWEEP_FILE,
    SweepPlan,
    default_sweep_dir,
    parse_grid,
    parse_seeds,
    plan_sweep,
    point_dirname,
)
from marl_gn.sweep.run import run_sweep

TINY = ["env.num_envs=2", "control.frames_per_batch=50", "control.batch_size=32"]


@pytest.mark.parametrize(
    ("text", "seeds"),
    [("0-4", (0, 1, 2, 3, 4)), ("0,2,5", (0, 2, 5)), ("3", (3,)), ("1-2, 7", (1, 2, 7))],
)
def test_seeds_ranges_lists_and_single(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text", ["4-0", "a", "", "-1", "1-", "0,0-2", "1.5"])
def test_bad_seeds_name_the_option(text):
    with pytest.raises(RecipeError, match="^--seeds: "):
        parse_seeds(text)


def test_grid_sweeps_are_split_from_fixed_overrides_in_hydra_grammar():
    grid, fixed = parse_grid(
        [
            "control.actor_lr=1e-3,1e-2",
            "env.num_envs=2",
            "env.num_agents=range(3,6)",
            "control.algorithm=choice(ddpg,maddpg)",
            "logger.wandb.tags=[a,b]",  # a list value, not a sweep
        ]
    )
    assert grid == {
        "control.actor_lr": ("0.001", "0.01"),
        "env.num_agents": ("3", "4", "5"),
        "control.algorithm": ("ddpg", "maddpg"),
    }
    assert fixed == ("env.num_envs=2", "logger.wandb.tags=[a,b]")


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("seed=1,2", r"seed: is set by the sweep \(use --seeds\)"),
        ("run.dir=x", "run.dir: is set by the sweep"),
        ("hydra.launcher.n_jobs=2", "Hydra settings go in --hydra"),
        ("+env.num_agents=3,4", r"no \+, ~ or @ forms"),
        ("control.actor_lr=interval(0,1)", "only lists of values"),
        ("env.num_agents=[3", "not a Hydra override"),
    ],
)
def test_grid_errors_name_the_override(override, message):
    with pytest.raises(RecipeError, match=message):
        parse_grid([override])


def test_a_key_given_twice_is_an_error():
    with pytest.raises(RecipeError, match="env.num_agents: is given twice"):
        parse_grid(["env.num_agents=3,4", "env.num_agents=5"])


def test_points_are_the_cartesian_product_in_sweep_order():
    plan = SweepPlan(
        recipe="r",
        recipe_path="r.yaml",
        command="train",
        seeds=(0, 1, 2),
        grid={"a.x": ("1", "2"), "b": ("p", "q", "r")},
    )
    assert plan.points[:4] == [
        ("a.x=1", "b=p"),
        ("a.x=1", "b=q"),
        ("a.x=1", "b=r"),
        ("a.x=2", "b=p"),
    ]
    assert len(plan.points) == 6 and plan.num_jobs == 18
    assert SweepPlan.from_dict({**plan.to_dict(), "created": "now"}) == plan
    assert SweepPlan(recipe="r", recipe_path="r", command="train", seeds=(0,)).points == [()]


def test_run_folders_follow_hydras_override_dirname():
    assert point_dirname(("b=p", "a.x=1"), 3) == "a.x=1,b=p/seed3"
    assert point_dirname((), 0) == "seed0"


def test_plan_reads_the_command_and_default_seed():
    assert recipe_command(load_recipe("quickstart")) == "train"
    assert recipe_command(load_recipe("predict_state_in")) == "predict"
    plan = plan_sweep("predict_state_in", ["predict.model.hidden_size=4,8"])
    assert plan.command == "predict" and plan.seeds == (0,)
    assert plan.grid == {"predict.model.hidden_size": ("4", "8")}


@pytest.mark.parametrize(
    ("recipe", "overrides", "message"),
    [
        (
            "quickstart",
            ["control.algorithm=ddpg,iddpg"],
            "control.algorithm: invalid value 'iddpg'",
        ),
        ("quickstart", ["control.actor_lrr=0.1,0.2"], "control.actor_lrr: unknown key"),
        (
            "spread_maddpg",
            ["env.num_envs=2", "control.frames_per_batch=50,30"],
            "^sweep point control.frames_per_batch=30: control.frames_per_batch: must be a mult",
        ),
        (
            "predict_state_in",
            ["env.max_steps=6", "predict.window=1", "predict.horizon=5,50"],
            "^sweep point predict.horizon=50: predict.horizon: episodes of env.max_steps=6",
        ),
    ],
)
def test_every_point_is_validated_before_any_job(recipe, overrides, message):
    with pytest.raises(RecipeError, match=message):
        plan_sweep(recipe, overrides, seeds="0-1")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"launcher": "ray"}, "invalid launcher 'ray'"),
        ({"jobs": 2}, "--jobs: must be >= 1 and needs --launcher joblib"),
        ({"hydra": ["env.num_agents=3"]}, "expected a Hydra setting"),
    ],
)
def test_launcher_options_are_checked(kwargs, message):
    with pytest.raises(RecipeError, match=message):
        plan_sweep("quickstart", [], **kwargs)


def test_default_folder_and_a_folder_that_holds_a_sweep(tmp_path):
    plan = plan_sweep("spread_maddpg", [f"run.root={tmp_path}"], seeds="0")
    path = default_sweep_dir(plan, now=datetime(2026, 1, 2, 3, 4, 5))
    assert path == tmp_path / "sweeps" / "spread_maddpg" / "20260102-030405"
    (tmp_path / SWEEP_FILE).write_text("{}")
    with pytest.raises(RecipeError, match="already holds a sweep"):
        run_sweep(plan, tmp_path)  # before Hydra starts: nothing else is written
    assert sorted(p.name for p in tmp_path.iterdir()) == [SWEEP_FILE]


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("logger.wandb.group=../../../x,y", "would make a run folder outside the sweep's"),
        ("name=a/b,c", "would make a run folder outside the sweep's"),
        ("seed_like=..,a", "would make a run folder outside the sweep's"),
        ("env.num_agents=range(5,3)", "sweeps no value: the grid would have no point"),
    ],
)
def test_sweep_values_that_escape_the_folder_or_sweep_nothing_are_refused(override, message):
    with pytest.raises(RecipeError, match=message):
        parse_grid([override])
