"""The summary of a sweep folder: final metrics per point, mean and interval over seeds."""

import csv

import numpy as np
import pytest
import yaml

from marl_gn.analysis.stats import bootstrap_ci
from marl_gn.config import LoggerConfig, load_recipe, save_recipe
from marl_gn.runs import MetricLogger
from marl_gn.sweep.plan import (
    SWEEP_FILE,
    SweepPlan,
    point_dirname,
)
from marl_gn.sweep.summary import final_metrics, job_status, summarize_sweep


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
        recipe="spread_maddpg",
        recipe_path="spread_maddpg",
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


def test_a_final_evaluation_stands_for_the_last_periodic_one(tmp_path):
    metrics = [
        (200, {"eval/return": -20.0, "eval/normalized_score": 0.5, "eval/collisions": 3.0}),
        (200, {"final/return": -18.0, "final/normalized_score": 0.6}),  # more episodes
    ]
    _write_run(tmp_path / "run", "spread_maddpg", [], metrics)
    assert final_metrics(tmp_path / "run", "train") == {
        "eval/return": -18.0,
        "eval/normalized_score": 0.6,
        "eval/collisions": 3.0,  # not in the final evaluation: the last periodic value
    }
