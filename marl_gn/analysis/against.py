"""Final values of runs against a recipe key: ``marl-gn plot RUN_DIR... --against env.num_agents``.

Each training run gives one value per metric: the last logged value of an evaluation metric at
the run's last frame (``control.total_frames``; for ``eval/<name>`` the final evaluation's
``final/<name>``, on ``control.eval.final_episodes`` episodes, where the run has it), or one of
the training costs
:data:`DERIVED_METRICS` computes from its ``time/`` metrics. Runs are grouped as for learning
curves (:func:`marl_gn.analysis.grouping.group_runs`, the key itself left out of the label), and
every value of the key gets the mean over its seeds with a 95% bootstrap interval: a
:class:`~marl_gn.analysis.curves.Curve` whose ``steps`` are the key's values and ``seeds`` the
seeds of each point. :func:`marl_gn.analysis.plots.against_figure` draws them.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence

import numpy as np

from marl_gn.analysis.curves import TIME_METRIC, Curve
from marl_gn.analysis.grouping import Run, default_group_keys, group_runs, recipe_value
from marl_gn.analysis.stats import bootstrap_ci
from marl_gn.config import RecipeError
from marl_gn.runs.metrics import FINAL_EVALUATION

UPDATE_TIME_METRIC = "time/update_s"
"""Seconds of the last collected batch's replay write and updates, logged with every training
log."""


def _seconds_per_kframe(run: Run) -> float | None:
    elapsed = run.metrics.get(TIME_METRIC)
    if not elapsed:
        return None
    step, value = elapsed[-1]
    return 1000.0 * value / step if step > 0 else None


def _update_seconds_per_kframe(run: Run) -> float | None:
    c = run.config.control
    logged = [v for s, v in run.metrics.get(UPDATE_TIME_METRIC, ()) if s >= c.warmup_frames]
    if not logged:
        return None
    return 1000.0 * float(np.mean(logged)) / c.frames_per_batch


DERIVED_METRICS: dict[str, Callable[[Run], float | None]] = {
    "time/s_per_kframe": _seconds_per_kframe,
    "time/update_s_per_kframe": _update_seconds_per_kframe,
}
"""Costs computed from a run's ``time/`` metrics: wall-clock seconds per 1,000 frames of the whole
run (collection, updates, evaluation), and of its learning step alone (the mean of the logged
batches' replay write and updates from the warm-up on, over ``control.frames_per_batch``)."""
DEFAULT_AGAINST_METRICS = ("eval/normalized_score", *DERIVED_METRICS)
"""What ``--against`` draws by default, those that some run has."""

log = logging.getLogger("marl_gn")


def final_value(run: Run, metric: str) -> float | None:
    """A run's value of ``metric``: a derived cost, or the metric's last value; for
    ``eval/<name>`` the final evaluation's ``final/<name>`` where the run logged one.

    Only a run that got to its last frame (``control.total_frames``) has values, and a logged
    metric only where its last value is there and finite; None otherwise.

    Example:
        >>> from pathlib import Path
        >>> from marl_gn.config import load_recipe
        >>> cfg = load_recipe({}, ["control.total_frames=200", "control.warmup_frames=100",
        ...                        "control.frames_per_batch=100"])
        >>> metrics = {"eval/return": [(100, -20.0), (200, -10.0)],
        ...            "time/elapsed_s": [(100, 1.0), (200, 4.0)],
        ...            "time/update_s": [(100, 0.5), (200, 0.5)]}
        >>> run = Run(Path("r"), cfg, metrics, "train")
        >>> final_value(run, "eval/return"), final_value(run, "time/s_per_kframe")
        (-10.0, 20.0)
        >>> final_value(run, "time/update_s_per_kframe")  # 0.5 s per batch of 100 frames
        5.0
        >>> run.metrics["final/return"] = [(200, -12.0)]  # the final evaluation, more episodes
        >>> final_value(run, "eval/return")
        -12.0
    """
    if metric in DERIVED_METRICS:
        elapsed = run.metrics.get(TIME_METRIC, ())
        finished = elapsed and max(s for s, _ in elapsed) >= run.config.control.total_frames
        return DERIVED_METRICS[metric](run) if finished else None
    final = FINAL_EVALUATION + metric.removeprefix("eval/")
    series = run.metrics.get(final) if metric.startswith("eval/") else None
    series = series or run.metrics.get(metric)
    if not series:
        return None
    step, value = max(series, key=lambda sv: sv[0])
    if step < run.config.control.total_frames or not math.isfinite(value):
        return None
    return value


def _x_value(run: Run, key: str) -> float:
    try:
        value = recipe_value(run.config, key)
    except RecipeError:
        raise RecipeError(f"unknown recipe key {key!r}", source="--against") from None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise RecipeError(f"{key!r} is {value!r} in {run.path}, not a number", source="--against")
    return float(value)


def against_curves(
    runs: Sequence[Run],
    key: str,
    keys: Sequence[str] | None = None,
    metrics: Sequence[str] | None = None,
) -> list[Curve]:
    """One :class:`~marl_gn.analysis.curves.Curve` per metric and group: final values against
    ``key``.

    Args:
        runs (sequence of Run): Training runs.
        key (str): A numeric dotted recipe key, the x axis (``env.num_agents``).
        keys (sequence of str, optional): Group-by keys (default: :func:`default_group_keys`
            without ``key``).
        metrics (sequence of str, optional): Logged metrics or :data:`DERIVED_METRICS` (default:
            those of :data:`DEFAULT_AGAINST_METRICS` that some run has).

    Returns:
        list of Curve: ``steps`` the key's values (sorted), ``seeds`` the runs of each point,
        ``runs`` every run used. A run without a value (stopped early, not logged) is left out
        with a warning.

    Raises:
        RecipeError: ``key`` unknown or not a number, no finished run, or a metric asked for
            that no finished run has.
    """
    for run in runs:
        _x_value(run, key)
    if keys is None:
        keys = [k for k in default_group_keys(runs) if k != key]
    if metrics is None:
        metrics = [
            m for m in DEFAULT_AGAINST_METRICS if any(final_value(r, m) is not None for r in runs)
        ]
        if not metrics:
            raise RecipeError(
                "no training run got to its last frame (control.total_frames): nothing to draw",
                source="--against",
            )
    curves = []
    for metric in metrics:
        if not any(final_value(r, metric) is not None for r in runs):
            raise RecipeError(f"no finished run has a value of {metric!r}", source="--metrics")
        for label, members in group_runs(runs, keys).items():
            curve = _curve(label, metric, key, members)
            if curve is not None:
                curves.append(curve)
    return curves


def _curve(label: str, metric: str, key: str, members: Sequence[Run]) -> Curve | None:
    points: dict[float, list[tuple[Run, float]]] = {}
    for run in members:
        value = final_value(run, metric)
        if value is None:
            log.warning("%s: %s has no final %s, left out", label, run.path, metric)
            continue
        points.setdefault(_x_value(run, key), []).append((run, value))
    if not points:
        return None
    xs = sorted(points)
    bands = [bootstrap_ci([v for _, v in points[x]]) for x in xs]
    mean, low, high = (
        np.array([float(getattr(b, f)) for b in bands]) for f in ("mean", "low", "high")
    )
    used = tuple(run.path for x in xs for run, _ in points[x])
    seeds = np.array([len(points[x]) for x in xs], dtype=np.int64)
    return Curve(label, metric, np.array(xs), None, mean, low, high, used, seeds)
