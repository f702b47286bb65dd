"""Final values against a recipe key (``marl-gn plot --against``): values, groups, costs, files."""

import csv
import logging
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from marl_gn.analysis.against import against_curves, final_value
from marl_gn.analysis.grouping import load_runs
from marl_gn.analysis.plots import against_figure, plot_runs
from marl_gn.cli import main
from marl_gn.config import LoggerConfig, RecipeError, load_recipe, save_recipe
from marl_gn.runs import MetricLogger

FRAMES = 400


def write_run(path, *, algorithm="maddpg", agents=3, seed=0, score=0.5, last=FRAMES, cost=1.0):
    """A finished training run: normalized score ``score`` at the end, 100 frames per batch,
    warm-up 100 frames; elapsed ``cost`` s per 100 frames, updates 0.5 * ``cost`` s per batch."""
    path = Path(path)
    path.mkdir(parents=True)
    overrides = [
        f"control.algorithm={algorithm}",
        f"env.num_agents={agents}",
        f"control.total_frames={FRAMES}",
        "control.frames_per_batch=100",
        "control.warmup_frames=100",
    ]
    save_recipe(load_recipe({"seed": seed}, overrides), path / "recipe.yaml")
    with MetricLogger(path, LoggerConfig(console=False), name="demo") as logger:
        for step in range(100, last + 1, 100):
            metrics = {
                "time/elapsed_s": cost * step / 100,
                "time/update_s": 0.5 * cost,  # from the warm-up (100 frames) on
                "eval/normalized_score": score * step / FRAMES,
            }
            logger.log(metrics, step=step)
    return path


def grid(root):
    """maddpg and gn_maddpg at N = 3 (2 seeds) and N = 30 (1 seed); costs grow with N."""
    for algo, base in (("maddpg", 0.4), ("gn_maddpg", 0.6)):
        for seed in (0, 1):
            write_run(
                root / algo / f"n3_s{seed}", algorithm=algo, seed=seed, score=base + seed / 10
            )
        write_run(root / algo / "n30", algorithm=algo, agents=30, score=base / 2, cost=10.0)
    return load_runs([root])


def test_final_values_against_n_per_group(tmp_path):
    curves = against_curves(grid(tmp_path), "env.num_agents")
    by = {(c.group, c.metric): c for c in curves}
    assert set(by) == {
        (g, m)
        for g in ("gn_maddpg", "maddpg")
        for m in ("eval/normalized_score", "time/s_per_kframe", "time/update_s_per_kframe")
    }
    score = by["gn_maddpg", "eval/normalized_score"]
    assert score.steps.tolist() == [3.0, 30.0] and score.seeds.tolist() == [2, 1]
    assert np.allclose(score.mean, [0.65, 0.3])
    assert score.low[0] < 0.65 < score.high[0] and score.low[1] == score.high[1] == 0.3
    # 1 s per 100 frames in all: 10 s per 1,000; updates 0.5 s per batch of 100 frames: 5 s
    assert np.allclose(by["maddpg", "time/s_per_kframe"].mean, [10.0, 100.0])
    assert np.allclose(by["maddpg", "time/update_s_per_kframe"].mean, [5.0, 50.0])


def test_a_run_short_of_its_frames_is_left_out_with_a_warning(tmp_path, caplog):
    runs = grid(tmp_path)
    short = write_run(tmp_path / "maddpg" / "n3_short", seed=2, score=9.0, last=200)
    runs = load_runs([tmp_path])
    run = next(r for r in runs if r.path == short)
    assert all(final_value(run, m) is None for m in ("eval/normalized_score", "time/s_per_kframe"))
    with caplog.at_level(logging.WARNING, logger="marl_gn"):
        curves = against_curves(runs, "env.num_agents", metrics=["eval/normalized_score"])
    maddpg = next(c for c in curves if c.group == "maddpg")
    assert maddpg.seeds.tolist() == [2, 1] and np.allclose(maddpg.mean, [0.45, 0.2])
    assert f"{short} has no final eval/normalized_score, left out" in caplog.text


def test_group_by_and_metrics_are_honoured(tmp_path):
    runs = grid(tmp_path)
    curves = against_curves(runs, "env.num_agents", ["seed"], ["time/s_per_kframe"])
    assert [(c.group, c.seeds.tolist()) for c in curves] == [("seed=0", [2, 2]), ("seed=1", [2])]


def test_plot_runs_against_writes_figure_and_points(tmp_path):
    grid(tmp_path / "runs")
    written = plot_runs([tmp_path / "runs"], tmp_path / "out" / "n.png", against="env.num_agents")
    assert [p.name for p in written] == ["n.png", "n.svg", "curves.csv"]
    with (tmp_path / "out" / "curves.csv").open() as f:
        rows = [r for r in csv.DictReader(f) if r["metric"] == "eval/normalized_score"]
    assert [(r["group"], r["step"], r["seeds"]) for r in rows] == [
        ("gn_maddpg", "3", "2"),
        ("gn_maddpg", "30", "1"),
        ("maddpg", "3", "2"),
        ("maddpg", "30", "1"),
    ]
    fig = against_figure(against_curves(load_runs([tmp_path / "runs"]), "env.num_agents"), "N")
    axes = fig.axes
    assert [ax.get_yscale() for ax in axes] == ["linear", "log", "log"]
    assert all(ax.get_xscale() == "log" for ax in axes)  # 3 to 30 spans 10x
    plt.close(fig)


def test_against_refuses_what_it_cannot_draw(tmp_path):
    short = load_runs([write_run(tmp_path / "short" / "a", last=200)])
    with pytest.raises(RecipeError, match="--against: no training run got to its last frame"):
        against_curves(short, "env.num_agents")
    runs = grid(tmp_path / "grid")
    with pytest.raises(
        RecipeError, match="--against: 'control.algorithm' is '(gn_)?maddpg' in .*, not a number"
    ):
        against_curves(runs, "control.algorithm")
    with pytest.raises(RecipeError, match="--against: unknown recipe key 'env.nope'"):
        against_curves(runs, "env.nope")
    with pytest.raises(RecipeError, match="--metrics: no finished run has a value of 'eval/x'"):
        against_curves(runs, "env.num_agents", metrics=["eval/x"])


def test_marl_gn_plot_against(tmp_path, capsys):
    grid(tmp_path / "runs")
    out = tmp_path / "scaling.png"
    args = ["plot", str(tmp_path / "runs"), "--against", "env.num_agents", "--out", str(out)]
    assert main(args) == 0
    assert capsys.readouterr().out.split()[0] == str(out) and out.stat().st_size > 0
    assert main([*args[:2], "--against", "control.algorithm", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("marl-gn: error: --against: ") and err.count("\n") == 1
