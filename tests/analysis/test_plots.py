"""Plots of many runs: finding, grouping, aligning seeds, bands, figures and files."""

import csv
import logging
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
import torch

from marl_gn.analysis.curves import horizon_curves, learning_curves, write_curves_csv
from marl_gn.analysis.grouping import find_run_dirs, load_runs
from marl_gn.analysis.plots import horizon_figure, learning_curve_figure, plot_runs
from marl_gn.config import LoggerConfig, RecipeError, load_recipe, save_recipe
from marl_gn.prediction.report import error_rows
from marl_gn.runs import MetricLogger

STEPS = (100, 200, 300, 400)


def write_run(path, *, algorithm="maddpg", seed=0, returns=(1.0, 2.0, 3.0, 4.0), agents=3):
    """A training run folder: eval/return at STEPS[:len(returns)], time at every 50 frames."""
    path = Path(path)
    path.mkdir(parents=True)
    overrides = [f"control.algorithm={algorithm}", f"env.num_agents={agents}"]
    cfg = load_recipe({"name": "demo", "seed": seed}, overrides)
    save_recipe(cfg, path / "recipe.yaml")
    with MetricLogger(path, LoggerConfig(console=False), name="demo") as logger:
        for step in range(50, STEPS[len(returns) - 1] + 1, 50):
            metrics = {"time/elapsed_s": step / 10 + seed, "train/loss_value": 0.5}
            if step in STEPS[: len(returns)]:
                metrics["eval/return"] = returns[STEPS.index(step)]
                metrics["eval/collisions"] = 2.0 * seed
            logger.log(metrics, step=step)
    return path


def write_prediction_run(path, *, model="gn", seed=0, scale=1.0):
    """A prediction run folder with an errors.csv of the learnt model and one baseline."""
    path = Path(path)
    path.mkdir(parents=True)
    cfg = load_recipe({"name": "pred", "seed": seed}, [f"predict.model.name={model}"])
    save_recipe(cfg, path / "recipe.yaml")
    with MetricLogger(path, LoggerConfig(console=False), name="pred") as logger:
        logger.log({"predict/train_loss": 0.1}, step=1)
    learnt = scale * (seed + 1) * torch.arange(1.0, 6.0)
    errors = {
        model: {"recursive_position_mse": learnt, "given_velocity_position_mse": learnt / 10},
        "constant_velocity": {
            "recursive_position_mse": torch.full((5,), 7.0),
            "given_velocity_position_mse": torch.zeros(5),
        },
    }
    rows = error_rows(errors, horizon=5)
    with (path / "errors.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def csv_values(run_dir, metric):
    """``{step: value}`` of a metric, read from metrics.csv with the csv module."""
    with (Path(run_dir) / "metrics.csv").open(newline="") as f:
        return {
            int(r["step"]): float(r["value"]) for r in csv.DictReader(f) if r["metric"] == metric
        }


def test_run_folders_are_found_at_any_depth(tmp_path):
    a = write_run(tmp_path / "sweep" / "maddpg" / "seed0")
    b = write_run(tmp_path / "sweep" / "deep" / "er" / "seed1", seed=1)
    (tmp_path / "sweep" / "no_metrics").mkdir()
    (tmp_path / "sweep" / "no_metrics" / "recipe.yaml").write_text("seed: 1\n")
    assert find_run_dirs([tmp_path / "sweep"]) == [b, a]
    assert find_run_dirs([a, tmp_path / "sweep"]) == [a, b]  # no duplicates
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecipeError, match="no run folder"):
        find_run_dirs([tmp_path / "empty"])
    with pytest.raises(RecipeError, match="missing: not a folder"):
        find_run_dirs([tmp_path / "missing"])


def test_mean_and_time_equal_those_computed_from_the_csvs(tmp_path):
    returns = [(1.0, 2.0, 3.0, 4.0), (3.0, 1.0, 0.0, 8.0), (2.0, 6.0, 3.0, 5.0)]
    dirs = [write_run(tmp_path / f"s{i}", seed=i, returns=r) for i, r in enumerate(returns)]
    curve = learning_curves(load_runs([tmp_path]), metrics=["eval/return"])[0]
    expected = np.mean([list(csv_values(d, "eval/return").values()) for d in dirs], axis=0)
    times = [csv_values(d, "time/elapsed_s") for d in dirs]
    assert curve.group == "maddpg" and curve.n_seeds == 3
    np.testing.assert_array_equal(curve.steps, STEPS)
    np.testing.assert_allclose(curve.mean, expected)
    np.testing.assert_allclose(curve.x_time, [np.mean([t[s] for t in times]) for s in STEPS])

    written = write_curves_csv([curve], tmp_path / "curves.csv")
    with written.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["group", "metric", "step", "time_s", "mean", "low", "high", "seeds"]
    np.testing.assert_allclose([float(r["mean"]) for r in rows], expected)
    assert [int(r["step"]) for r in rows] == list(STEPS) and {r["seeds"] for r in rows} == {"3"}


def test_figure_lines_are_the_means_over_seeds(tmp_path):
    for i, r in enumerate([(1.0, 2.0, 3.0, 4.0), (3.0, 1.0, 0.0, 8.0)]):
        write_run(tmp_path / f"s{i}", seed=i, returns=r)
    curves = learning_curves(load_runs([tmp_path]))
    assert [c.metric for c in curves] == ["eval/return", "eval/collisions"]
    fig = learning_curve_figure(curves)
    axes = np.array(fig.axes).reshape(2, 2)
    for col, curve in enumerate(curves):
        (frames,) = [ln for ln in axes[0, col].get_lines() if ln.get_label() == "maddpg (2 seeds)"]
        (clock,) = axes[1, col].get_lines()
        np.testing.assert_allclose(frames.get_xdata(), curve.steps)
        np.testing.assert_allclose(frames.get_ydata(), curve.mean)
        np.testing.assert_allclose(clock.get_xdata(), curve.x_time)
        np.testing.assert_allclose(clock.get_ydata(), curve.mean)
        band = axes[0, col].collections[0].get_paths()[0].vertices[:, 1]
        assert band.min() == pytest.approx(curve.low.min())
        assert band.max() == pytest.approx(curve.high.max())
    assert axes[0, 0].get_xlabel() == "frames" and "wall-clock" in axes[1, 0].get_xlabel()
    plt.close(fig)
    np.testing.assert_allclose(curves[0].mean, [2.0, 1.5, 1.5, 6.0])


def test_band_holds_the_mean_and_widens_with_spread(tmp_path):
    for i, delta in enumerate((-1.0, 0.0, 1.0)):
        write_run(tmp_path / f"ddpg{i}", algorithm="ddpg", seed=i, returns=[5 + 0.1 * delta] * 4)
        write_run(tmp_path / f"maddpg{i}", seed=i, returns=[5 + 3.0 * delta] * 4)
    write_run(tmp_path / "gn", algorithm="gn_maddpg", returns=[5.0] * 4)
    narrow, single, wide = learning_curves(load_runs([tmp_path]), metrics=["eval/return"])
    assert (narrow.group, single.group, wide.group) == ("ddpg", "gn_maddpg", "maddpg")
    for c in (narrow, wide):
        np.testing.assert_allclose(c.mean, 5.0)
        assert (c.low < c.mean).all() and (c.mean < c.high).all()
    assert ((wide.high - wide.low) > 10 * (narrow.high - narrow.low)).all()
    np.testing.assert_array_equal(single.low, single.high)  # one seed: no band


def test_seeds_cut_short_are_aligned_on_the_common_steps(tmp_path, caplog):
    logging.getLogger("marl_gn").addHandler(caplog.handler)
    write_run(tmp_path / "s0", seed=0, returns=(1.0, 2.0, 3.0, 4.0))
    short = write_run(tmp_path / "s1", seed=1, returns=(3.0, 4.0))
    with caplog.at_level(logging.WARNING, logger="marl_gn"):
        (curve,) = learning_curves(load_runs([tmp_path]), metrics=["eval/return"])
    np.testing.assert_array_equal(curve.steps, [100, 200])
    np.testing.assert_allclose(curve.mean, [2.0, 3.0])
    np.testing.assert_allclose(curve.x_time, [10.5, 20.5])
    assert f"cut short: {short} (2 of 4 steps)" in caplog.text


def test_default_groups_are_the_algorithms_plus_n_where_it_differs(tmp_path):
    for algo in ("ddpg", "maddpg", "gn_maddpg"):
        for seed in (0, 1):
            write_run(tmp_path / algo / str(seed), algorithm=algo, seed=seed)
    runs = load_runs([tmp_path])
    (curve_set,) = {tuple(c.group for c in learning_curves(runs, metrics=["eval/return"]))}
    assert curve_set == ("ddpg", "gn_maddpg", "maddpg")
    fig = learning_curve_figure(learning_curves(runs, metrics=["eval/return"]))
    labels = sorted(ln.get_label() for ln in fig.axes[0].get_lines())
    assert labels == ["ddpg (2 seeds)", "gn_maddpg (2 seeds)", "maddpg (2 seeds)"]
    plt.close(fig)

    write_run(tmp_path / "n10", algorithm="maddpg", agents=10)
    runs = load_runs([tmp_path])
    groups = [c.group for c in learning_curves(runs, metrics=["eval/return"])]
    assert groups == ["ddpg, N=3", "gn_maddpg, N=3", "maddpg, N=10", "maddpg, N=3"]
    by_n = learning_curves(runs, ["env.num_agents"], metrics=["eval/return"])
    assert [(c.group, c.n_seeds) for c in by_n] == [("N=10", 1), ("N=3", 6)]
    with pytest.raises(RecipeError, match="--group-by: unknown recipe key 'env.agents'"):
        learning_curves(runs, ["env.agents"])


def test_prediction_runs_give_error_against_horizon_per_model(tmp_path):
    for model, scale in (("gn", 1.0), ("mlp", 100.0)):
        for seed in (0, 1):
            write_prediction_run(tmp_path / model / str(seed), model=model, seed=seed, scale=scale)
    curves = horizon_curves(load_runs([tmp_path]))
    recursive = {c.group: c for c in curves if c.metric == "recursive_position_mse"}
    assert set(recursive) == {"gn", "mlp", "constant_velocity"}
    # errors.csv holds h1 and h5 for horizon 5; seed s has (s + 1) * scale * h
    np.testing.assert_array_equal(recursive["gn"].steps, [1, 5])
    np.testing.assert_allclose(recursive["gn"].mean, [1.5, 7.5])
    np.testing.assert_allclose(recursive["mlp"].mean, [150.0, 750.0])
    assert recursive["constant_velocity"].n_seeds == 2  # once per seed, not per run
    fig = horizon_figure(curves)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == ["recursive", "given_velocity"]
    (line,) = [ln for ln in fig.axes[0].get_lines() if ln.get_label() == "gn (2 seeds)"]
    np.testing.assert_allclose(line.get_ydata(), recursive["gn"].mean)
    assert fig.axes[0].get_yscale() == "log"
    plt.close(fig)


def test_baselines_and_protocols_can_be_chosen(tmp_path):
    for seed in (0, 1):
        write_prediction_run(tmp_path / "gn" / str(seed), model="gn", seed=seed)
    runs = load_runs([tmp_path])
    everything = {(c.group, c.metric) for c in horizon_curves(runs)}
    assert ("constant_velocity", "given_velocity_position_mse") in everything
    none = horizon_curves(runs, baselines=[], protocols=["given_velocity"])
    assert [(c.group, c.metric) for c in none] == [("gn", "given_velocity_position_mse")]
    some = horizon_curves(runs, baselines=["constant_velocity"])
    assert {c.group for c in some} == {"gn", "constant_velocity"}


def test_plot_runs_writes_png_svg_and_csv_one_figure_per_kind(tmp_path):
    write_run(tmp_path / "runs" / "train")
    write_prediction_run(tmp_path / "runs" / "pred")
    files = plot_runs([tmp_path / "runs"], tmp_path / "out" / "fig.png")
    names = [p.name for p in files]
    assert names == ["fig.png", "fig.svg", "fig_prediction.png", "fig_prediction.svg", "curves.csv"]
    assert all(p.parent == tmp_path / "out" for p in files)
    assert files[0].read_bytes().startswith(b"\x89PNG") and "<svg" in files[1].read_text()
    with files[-1].open(newline="") as f:
        metrics = {r["metric"] for r in csv.DictReader(f)}
    assert {"eval/return", "eval/collisions", "recursive_position_mse"} <= metrics
    only_pred = plot_runs([tmp_path / "runs" / "pred"], tmp_path / "p")
    assert [p.name for p in only_pred] == ["p.png", "p.svg", "curves.csv"]


def test_errors_name_the_problem(tmp_path):
    write_run(tmp_path / "runs" / "a")
    with pytest.raises(RecipeError, match="--metrics: no run has the metric 'eval/score'"):
        plot_runs([tmp_path / "runs"], tmp_path / "x.png", metrics=["eval/score"])
    with pytest.raises(RecipeError, match="--out: must be a .png file"):
        plot_runs([tmp_path / "runs"], tmp_path / "x.jpg")
    bad = write_run(tmp_path / "runs" / "b")
    (bad / "recipe.yaml").write_text("sed: 1\n")
    with pytest.raises(RecipeError, match=r"b/recipe.yaml: sed: unknown key"):
        plot_runs([tmp_path / "runs"], tmp_path / "x.png")
