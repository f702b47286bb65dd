"""Plots of many runs: mean over seeds with a 95% bootstrap confidence band, one line per group.

``marl-gn plot RUN_DIR...`` is :func:`plot_runs`: :mod:`marl_gn.analysis.curves` finds, groups and
summarizes the runs (:class:`~marl_gn.analysis.curves.Curve`), which are written to ``curves.csv``
and drawn by :func:`learning_curve_figure` (training runs: against frames and against wall-clock
time), :func:`horizon_figure` (prediction runs: position error against the horizon) and
:func:`against_figure` (final values against a recipe key, :mod:`marl_gn.analysis.against`);
with ``diagnostics`` the training runs' diagnostics instead
(:func:`~marl_gn.analysis.diagnostics.diagnostics_figure`).
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from marl_gn.analysis.against import against_curves
from marl_gn.analysis.curves import (
    CURVES_FILE,
    DEFAULT_METRICS,
    Curve,
    horizon_curves,
    learning_curves,
    write_curves_csv,
)
from marl_gn.analysis.diagnostics import diagnostics_figure
from marl_gn.analysis.grouping import load_runs
from marl_gn.config import RecipeError
from marl_gn.runs.figures import pyplot
from marl_gn.runs.metrics import read_metrics
from marl_gn.runs.run_dir import METRICS_FILE

DEFAULT_OUT = "plot.png"
"""Where :func:`plot_runs` writes the figure unless told otherwise (the current directory)."""
PREDICTION_SUFFIX = "_prediction"
LEARNING_CURVE_FILE = "learning_curve.png"
"""The learning-curve plot that ``marl-gn train`` writes into its run folder."""

log = logging.getLogger("marl_gn")


def _legend_label(curve: Curve) -> str:
    return f"{curve.group} ({curve.n_seeds} seed{'' if curve.n_seeds == 1 else 's'})"


def _draw(ax, x, curve: Curve, color: str, *, floor: float | None = None) -> None:
    mean, low, high = (curve.mean, curve.low, curve.high)
    if floor is not None:
        mean, low, high = (np.maximum(a, floor) for a in (mean, low, high))
    ax.plot(x, mean, color=color, marker=".", label=_legend_label(curve))
    ax.fill_between(x, low, high, color=color, alpha=0.2, linewidth=0)


def _colors(curves: Sequence[Curve]) -> dict[str, str]:
    palette = pyplot().rcParams["axes.prop_cycle"].by_key()["color"]
    groups = sorted({c.group for c in curves})
    return {g: palette[i % len(palette)] for i, g in enumerate(groups)}


def learning_curve_figure(curves: Sequence[Curve]):
    """One column per metric: against frames (row 1) and wall-clock time (row 2, when logged).

    Each group is a line (the mean, labelled ``group (k seeds)``) over a shaded band; a group has
    one color in every panel.

    Returns:
        matplotlib.figure.Figure: Close it with ``plt.close(fig)`` or :func:`save_figure`.
    """
    plt = pyplot()
    metrics = list(dict.fromkeys(c.metric for c in curves))
    timed = any(c.x_time is not None for c in curves)
    rows = 2 if timed else 1
    fig, axes = plt.subplots(
        rows, len(metrics), figsize=(5 * len(metrics), 3.6 * rows), squeeze=False
    )
    colors = _colors(curves)
    for col, metric in enumerate(metrics):
        for c in (c for c in curves if c.metric == metric):
            _draw(axes[0][col], c.steps, c, colors[c.group])
            if timed and c.x_time is not None:
                _draw(axes[1][col], c.x_time, c, colors[c.group])
        axes[0][col].set_xlabel("frames")
        axes[0][col].legend(fontsize=8)
        for ax in axes[:, col]:
            ax.set_title(metric, fontsize=10)
            ax.grid(alpha=0.3)
        if timed:
            axes[1][col].set_xlabel("wall-clock time (s)")
    fig.tight_layout()
    return fig


def horizon_figure(curves: Sequence[Curve]):
    """One panel per protocol: position MSE against the horizon, one line and band per model.

    Returns:
        matplotlib.figure.Figure: Log-log axes in the style of the prediction run's own plot.
    """
    with warnings.catch_warnings():  # the prediction layer imports torchrl
        warnings.filterwarnings("ignore", message=".*torch.jit.script.* is deprecated")
        from marl_gn.prediction.report import MIN_ERROR, format_horizon_axes

    plt = pyplot()
    metrics = list(dict.fromkeys(c.metric for c in curves))
    fig, axes = plt.subplots(1, len(metrics), figsize=(5 * len(metrics), 3.8), squeeze=False)
    colors = _colors(curves)
    for ax, metric in zip(axes[0], metrics, strict=True):
        horizons: set[int] = set()
        for c in (c for c in curves if c.metric == metric):
            _draw(ax, c.steps, c, colors[c.group], floor=MIN_ERROR)
            horizons.update(int(h) for h in c.steps)
        format_horizon_axes(ax, metric.removesuffix("_position_mse"))
        ax.set_xscale("log")
        ax.set_xticks(sorted(horizons), [str(h) for h in sorted(horizons)])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def against_figure(curves: Sequence[Curve], key: str):
    """One panel per metric against ``key``: per group, the means joined by a line, with 95%
    error bars, labelled with the seeds of each point (``k seeds`` where every point has k);
    ``time/`` metrics on a log axis, and ``key`` too when its values span 10x or more.

    Returns:
        matplotlib.figure.Figure: Close it with ``plt.close(fig)`` or
        :func:`save_figure`.
    """
    from matplotlib.ticker import FuncFormatter, NullFormatter

    plt = pyplot()
    metrics = list(dict.fromkeys(c.metric for c in curves))
    fig, axes = plt.subplots(1, len(metrics), figsize=(5 * len(metrics), 3.8), squeeze=False)
    colors = _colors(curves)
    xs = np.concatenate([c.steps for c in curves])
    for ax, metric in zip(axes[0], metrics, strict=True):
        for c in (c for c in curves if c.metric == metric):
            err = np.stack([c.mean - c.low, c.high - c.mean])
            counts = sorted(set(c.seeds.tolist())) if c.seeds is not None else [c.n_seeds]
            seeds = (
                f"{counts[0]} seed{'s' if counts[0] > 1 else ''}"
                if len(counts) == 1
                else "seeds " + "/".join(str(n) for n in c.seeds)
            )
            ax.errorbar(
                c.steps, c.mean, yerr=err, color=colors[c.group], marker="o", capsize=3,
                label=f"{c.group} ({seeds})",
            )  # fmt: skip
        if xs.min() > 0 and xs.max() >= 10 * xs.min():
            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())
        ticks = sorted(set(xs.tolist()))
        ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
        if metric.startswith("time/"):
            ax.set_yscale("log")
            plain = FuncFormatter(lambda v, _: f"{v:g}")
            ys = np.concatenate([c.mean for c in curves if c.metric == metric])
            ax.yaxis.set_major_formatter(plain)  # within a decade: label the minor ticks too
            ax.yaxis.set_minor_formatter(plain if ys.max() < 10 * ys.min() else NullFormatter())
        ax.set_xlabel(key)
        ax.set_title(metric, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def save_figure(fig, path: str | Path) -> tuple[Path, Path]:
    """Save ``fig`` as PNG at ``path`` and as SVG beside it, then close it.

    Returns:
        tuple of Path: The PNG and the SVG.
    """
    png = Path(path).with_suffix(".png")
    svg = png.with_suffix(".svg")
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=120)
    fig.savefig(svg)
    pyplot().close(fig)
    return png, svg


def plot_runs(
    paths: Sequence[str | Path],
    out: str | Path = DEFAULT_OUT,
    *,
    group_by: Sequence[str] | None = None,
    metrics: Sequence[str] | None = None,
    baselines: Sequence[str] | None = None,
    protocols: Sequence[str] | None = None,
    against: str | None = None,
    diagnostics: bool = False,
) -> list[Path]:
    """Find, group and plot runs: what ``marl-gn plot`` does.

    Training runs give the learning-curve figure at ``out`` (PNG, and SVG beside it), or with
    ``against`` their final values against that recipe key
    (:func:`against_figure`); prediction runs give the horizon figure,
    at ``out`` too when there are no training runs, else at ``<out stem>_prediction.png``. Every
    curve goes to ``curves.csv`` beside ``out``.

    Args:
        paths (sequence of str or Path): Run folders or folders holding them.
        out (str or Path, default ``plot.png``): The PNG (a path without suffix gets ``.png``).
        group_by (sequence of str, optional): Dotted recipe keys of the group label.
        metrics (sequence of str, optional): Learning-curve metrics (training runs).
        baselines (sequence of str, optional): Prediction baselines to draw (default all).
        protocols (sequence of str, optional): Rollout protocols to draw (default all).
        against (str, optional): A numeric dotted recipe key (``env.num_agents``): training runs
            are drawn as final values against it, one point per value.
        diagnostics (bool, default False): Draw the training runs' diagnostics at ``out``
            instead (:func:`~marl_gn.analysis.diagnostics.diagnostics_figure`; no
            ``curves.csv``): every run's logged values, not a mean over seeds.

    Returns:
        list of Path: The files written.

    Raises:
        RecipeError: No run folder, an unreadable recipe or metrics file, an unknown key, a
            metric that no run has, or nothing to plot.
    """
    out = Path(out)
    if out.suffix not in ("", ".png"):
        raise RecipeError(f"must be a .png file, got {out.name!r}", source="--out")
    out = out.with_suffix(".png")
    runs = load_runs(paths)
    train = [r for r in runs if r.kind == "train"]
    predict = [r for r in runs if r.kind == "predict"]
    if diagnostics:
        if not train:
            raise RecipeError("draws training runs, and none was given", source="--diagnostics")
        if against is not None or metrics is not None:
            raise RecipeError(
                "draws its own panels; drop --against and --metrics", source="--diagnostics"
            )
        return list(save_figure(diagnostics_figure(train), out))
    if metrics is not None and not train:
        raise RecipeError(
            "selects learning curves of training runs, and none was given", source="--metrics"
        )
    curves: list[Curve] = []
    written: list[Path] = []
    if against is not None and not train:
        raise RecipeError("draws training runs, and none was given", source="--against")
    if train and against is not None:
        found = against_curves(train, against, group_by, metrics)
        written += save_figure(against_figure(found, against), out)
        curves += found
    elif train:
        found = learning_curves(train, group_by, metrics)
        if found:
            written += save_figure(learning_curve_figure(found), out)
            curves += found
        else:
            log.warning(
                "no evaluation metric (%s) in the training runs yet", ", ".join(DEFAULT_METRICS)
            )
    if predict:
        found = horizon_curves(predict, group_by, baselines=baselines, protocols=protocols)
        if found:
            where = out.with_name(out.stem + PREDICTION_SUFFIX + ".png") if written else out
            written += save_figure(horizon_figure(found), where)
            curves += found
    if not curves:
        raise RecipeError(
            "nothing to plot: no evaluation metrics or errors.csv in the runs",
            source="marl-gn plot",
        )
    written.append(write_curves_csv(curves, out.parent / CURVES_FILE))
    return written


def plot_learning_curve(run_dir: str | Path) -> Path | None:
    """Plot one run's ``eval/return`` (and normalized score) against frames into its folder.

    Returns:
        Path | None: ``run_dir/learning_curve.png``, or ``None`` when nothing was evaluated yet.
    """
    run_dir = Path(run_dir)
    if not (run_dir / METRICS_FILE).is_file():  # stopped in an earlier stage of the recipe
        return None
    metrics = read_metrics(run_dir)
    curves = [m for m in ("eval/return", "eval/normalized_score") if m in metrics]
    if not curves:
        return None
    plt = pyplot()
    fig, axes = plt.subplots(1, len(curves), figsize=(5 * len(curves), 3.5), squeeze=False)
    for ax, name in zip(axes[0], curves, strict=True):
        steps, values = zip(*metrics[name], strict=True)
        ax.plot(steps, values, marker=".")
        ax.set_xlabel("frames")
        ax.set_title(name)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path = run_dir / LEARNING_CURVE_FILE
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
