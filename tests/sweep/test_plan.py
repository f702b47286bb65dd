"""Sweeps: seeds and grid parsing, validation before any job, and the summary of run folders."""

import csv
from datetime import datetime

import numpy as np
import pytest
import yaml

from marl_gn.analysis.stats import bootstrap_ci
from marl_gn.config import LoggerConfig, RecipeError, load_recipe, recipe_command, save_recipe
from marl_gn.runs import MetricLogger
from marl_gn.sweep.launch import hydra_overrides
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
from marl_gn.sweep.summary import final_metrics, job_status, summarize_sweep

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


def test_launcher_jobs_grid_and_seeds_reach_hydras_command_line():
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    plan = plan_sweep(
        "maddpg_spread",
        [*TINY, "control.actor_lr=0.01,0.001"],
        seeds="0-2",
        launcher="joblib",
        jobs=2,
        hydra=["hydra.launcher.verbose=1"],
    )
    assert hydra_overrides(plan) == [
        "hydra/launcher=joblib",
        "hydra/job_logging=none",
        "hydra/hydra_logging=none",
        "hydra.launcher.n_jobs=2",
        "hydra.launcher.verbose=1",
        "control.actor_lr=0.01,0.001",
        "seed=0,1,2",
    ]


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
            "maddpg_spread",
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
    plan = plan_sweep("maddpg_spread", [f"run.root={tmp_path}"], seeds="0")
    path = default_sweep_dir(plan, now=datetime(2026, 1, 2, 3, 4, 5))
    assert path == tmp_path / "sweeps" / "maddpg_spread" / "20260102-030405"
    (tmp_path / SWEEP_FILE).write_text("{}")
    with pytest.raises(RecipeError, match="already holds a sweep"):
        run_sweep(plan, tmp_path)  # before Hydra starts: nothing else is written
    assert sorted(p.name for p in tmp_path.iterdir()) == [SWEEP_FILE]


def _write_run(run_dir, recipe, overrides, metrics, status="done"):
    """A run folder as a sweep job leaves it: recipe.yaml, metrics.csv (MetricLogger), job.yaml."""
    save_recipe(load_recipe(recipe, overrides), _mkdir(run_dir) / "recipe.yaml")
    with MetricLogger(run_dir, LoggerConfig(console=False), name="test") as logger:
        for step, values in metrics:
            logger.log(values, step=step)
    (run_dir / "job.yaml").write_text(yaml.safe_dump({"status": status}))


def _mkdir(path):
    path.mkdir(parents=True, exist_ok=True)
    return path


def test_summary_aggregates_the_last_eval_metrics_over_the_seeds_done(tmp_path):
    plan = SweepPlan(
        recipe="maddpg_spread",
        recipe_path="maddpg_spread",
        command="train",
        seeds=(0, 1, 2),
        grid={"control.actor_lr": ("0.01", "0.001")},
    )
    (tmp_path / SWEEP_FILE).write_text(yaml.safe_dump(plan.to_dict()))
    rng = np.random.default_rng(0)
    final = {}  # (point, seed) -> the last eval values
    for point in plan.points:
        for seed in plan.seeds:
            ret, score = rng.normal(-20, 2), rng.uniform()
            final[point, seed] = {"eval/return": ret, "eval/normalized_score": score}
            status = "failed" if (point, seed) == (("control.actor_lr=0.001",), 1) else "done"
            _write_run(
                tmp_path / point_dirname(point, seed),
                plan.recipe,
                [*point, f"seed={seed}"],
                [
                    (100, {"eval/return": -99.0, "eval/normalized_score": -9.0}),
                    (150, {"train/loss_value": 1.0, "time/fps": 10.0}),
                    (200, {"eval/return": ret, "eval/normalized_score": score}),
                ],
                status=status,
            )
    run = tmp_path / "control.actor_lr=0.01/seed2"
    assert yaml.safe_load((run / "recipe.yaml").read_text())["seed"] == 2
    assert final_metrics(run, "train") == final[("control.actor_lr=0.01",), 2]
    assert job_status(run) == "done" and job_status(tmp_path / "nothing") == "missing"

    summary = summarize_sweep(tmp_path)
    assert summary.metric_names == ["eval/return", "eval/normalized_score"]
    failed = tmp_path / "control.actor_lr=0.001/seed1"
    assert summary.missing == [failed]
    with (tmp_path / "summary.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["control.actor_lr"] for r in rows] == ["0.01", "0.001"]
    assert [(r["seeds"], r["seeds_done"], r["seeds_missing"]) for r in rows] == [
        ("3", "3", ""),
        ("3", "2", "1"),
    ]
    for row, point, seeds in zip(rows, plan.points, [(0, 1, 2), (0, 2)], strict=True):
        for name in summary.metric_names:
            values = [final[point, s][name] for s in seeds]
            ci = bootstrap_ci(values)
            assert float(row[f"{name}_mean"]) == pytest.approx(np.mean(values), rel=1e-12)
            assert float(row[f"{name}_low"]) == pytest.approx(float(ci.low), rel=1e-12)
            assert float(row[f"{name}_high"]) == pytest.approx(float(ci.high), rel=1e-12)
            assert float(row[f"{name}_low"]) < float(row[f"{name}_high"])
    assert "train/loss_value_mean" not in rows[0] and "time/fps_mean" not in rows[0]

    md = (tmp_path / "summary.md").read_text()
    assert "| control.actor_lr | seeds done | eval/return | eval/normalized_score |" in md
    mean = np.mean([final[("control.actor_lr=0.001",), s]["eval/return"] for s in (0, 2)])
    assert f"| 0.001 | 2/3 | {mean:.4g} [" in md
    assert "- `control.actor_lr=0.001/seed1`: failed" in md


def test_summary_of_predict_runs_reads_predict_metrics_and_counts_missing_runs(tmp_path):
    plan = SweepPlan(
        recipe="predict_state_in", recipe_path="predict_state_in", command="predict", seeds=(0, 1)
    )
    (tmp_path / SWEEP_FILE).write_text(yaml.safe_dump(plan.to_dict()))
    _write_run(
        tmp_path / "seed0",
        plan.recipe,
        ["seed=0"],
        [(2, {"predict/train_loss": 3.0}), (3, {"predict/train_loss": 2.0, "predict/err_h1": 0.5})],
    )
    summary = summarize_sweep(tmp_path)  # seed1 never ran: no folder at all
    (row,) = summary.rows
    assert row.done == (0,) and row.missing == (tmp_path / "seed1",)
    assert {k: v.mean for k, v in row.metrics.items()} == {
        "predict/train_loss": 2.0,
        "predict/err_h1": 0.5,
    }
    assert row.metrics["predict/err_h1"].low == row.metrics["predict/err_h1"].high == 0.5
    assert "- `seed1`: missing" in (tmp_path / "summary.md").read_text()
