"""The numbers behind ``marl-gn plot``: groups of runs summarized over seeds.

Per group (:func:`marl_gn.analysis.grouping.group_runs`) and metric the seeds are aligned on the
evaluation steps that all of them have and summarized with
:func:`marl_gn.analysis.stats.bootstrap_ci`, as plain data (:class:`Curve`): learning curves of
training runs (:func:`learning_curves`, against frames and wall-clock time) and position error
against the horizon of prediction runs (:func:`horizon_curves`, from each run's ``errors.csv``),
written by :func:`write_curves_csv`. :mod:`marl_gn.analysis.plots` draws them.
"""

from __future__ import annotations

import csv
import logging
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from marl_gn.analysis.grouping import Run, default_group_keys, group_runs, run_label
from marl_gn.analysis.stats import bootstrap_ci
from marl_gn.config import RecipeError

DEFAULT_METRICS = ("eval/return", "eval/normalized_score", "eval/collisions")
"""Learning curves drawn by default, those that some run has."""
TIME_METRIC = "time/elapsed_s"
CURVES_FILE = "curves.csv"
CURVES_COLUMNS = ("group", "metric", "step", "time_s", "mean", "low", "high", "seeds")

log = logging.getLogger("marl_gn")


@dataclass(frozen=True)
class Curve:
    """Mean over the seeds of one group, with its 95% bootstrap band, for one metric.

    Attributes:
        group (str): The group's label.
        metric (str): The metric (``eval/return``); ``<protocol>_position_mse`` for horizon curves.
        steps (np.ndarray): ``[T]`` the x values: environment frames of the evaluations that every
            seed has, or the horizons (steps) of a prediction error.
        x_time (np.ndarray | None): ``[T]`` mean over seeds of ``time/elapsed_s`` at ``steps``;
            None for horizon curves and where a run logged no time.
        mean (np.ndarray): ``[T]`` mean over seeds.
        low (np.ndarray): ``[T]`` lower bound of the band.
        high (np.ndarray): ``[T]`` upper bound of the band.
        runs (tuple of Path): The run folders averaged, one per seed.
        seeds (np.ndarray | None): ``[T]`` the runs averaged at each point, where they differ
            from point to point (final values against a recipe key); None: all of ``runs``.
    """

    group: str
    metric: str
    steps: np.ndarray
    x_time: np.ndarray | None
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    runs: tuple[Path, ...]
    seeds: np.ndarray | None = None

    @property
    def n_seeds(self) -> int:
        """Number of runs averaged."""
        return len(self.runs)


def align_steps(series: Sequence[Sequence[tuple[int, float]]]) -> tuple[np.ndarray, np.ndarray]:
    """The steps that every series has, and each series' values there.

    Args:
        series (sequence): One ``[(step, value), ...]`` per seed.

    Returns:
        tuple: ``steps`` ``[T]`` (sorted) and ``values`` ``[S, T]``.

    Example:
        >>> seed0 = [(100, 1.0), (200, 2.0), (300, 3.0)]
        >>> seed1 = [(100, 3.0), (200, 4.0)]  # cut short
        >>> steps, values = align_steps([seed0, seed1])
        >>> steps.tolist(), values.tolist()
        ([100, 200], [[1.0, 2.0], [3.0, 4.0]])
    """
    maps = [dict(s) for s in series]
    common = sorted(set.intersection(*(set(m) for m in maps))) if maps else []
    values = np.array([[m[s] for s in common] for m in maps], dtype=float).reshape(len(maps), -1)
    return np.array(common, dtype=np.int64), values


def _series(run: Run, metric: str) -> list[tuple[int, float]]:
    """A metric of a run, finite values only, one value per step (the last logged), sorted."""
    return sorted({s: v for s, v in run.metrics.get(metric, ()) if math.isfinite(v)}.items())


def _mean_time(runs: Sequence[Run], steps: np.ndarray) -> np.ndarray | None:
    times = []
    for run in runs:
        series = _series(run, TIME_METRIC)
        if not series:
            return None
        at, value = np.array(series, dtype=float).T
        times.append(np.interp(steps, at, value))  # exact at the steps where it was logged
    return np.mean(times, axis=0)


def learning_curves(
    runs: Sequence[Run],
    keys: Sequence[str] | None = None,
    metrics: Sequence[str] | None = None,
) -> list[Curve]:
    """One :class:`Curve` per metric and group of training runs.

    Args:
        runs (sequence of Run): Training runs.
        keys (sequence of str, optional): Group-by keys (default: :func:`default_group_keys`).
        metrics (sequence of str, optional): Metrics (default: those of :data:`DEFAULT_METRICS`
            that some run has).

    Returns:
        list of Curve: Metrics in the order given, groups sorted. Runs without the metric, and
        the steps that not every seed of a group has, are left out with a warning.

    Raises:
        RecipeError: A metric asked for that no run has.
    """
    have = set().union(*(r.metrics for r in runs))
    if metrics is None:
        metrics = [m for m in DEFAULT_METRICS if m in have]
    for metric in metrics:
        if metric not in have:
            known = ", ".join(sorted(have)) or "none"
            raise RecipeError(
                f"no run has the metric {metric!r} (they have: {known})", source="--metrics"
            )
    groups = group_runs(runs, keys)
    notes: dict[tuple[str, str], list[str]] = {}  # (group, finding) -> the metrics it concerns
    curves = []
    for metric in metrics:
        for label, members in groups.items():
            curve = _learning_curve(label, metric, members, notes)
            if curve is not None:
                curves.append(curve)
    for (label, note), names in notes.items():
        log.warning("%s, %s: %s", label, ", ".join(names), note)
    return curves


def _learning_curve(
    label: str, metric: str, members: Sequence[Run], notes: dict[tuple[str, str], list[str]]
) -> Curve | None:
    series = {r.path: _series(r, metric) for r in members}
    used = [r for r in members if series[r.path]]
    if len(used) < len(members):
        lacking = ", ".join(str(r.path) for r in members if not series[r.path])
        notes.setdefault((label, f"not logged by {lacking}"), []).append(metric)
    if not used:
        return None
    steps, values = align_steps([series[r.path] for r in used])
    every = set().union(*(dict(series[r.path]) for r in used))
    short = [
        f"{r.path} ({len(series[r.path])} of {len(every)} steps)"
        for r in used
        if len(series[r.path]) < len(every)
    ]
    if short:
        last = steps[-1] if steps.size else "none"
        note = (
            f"{len(used)} seeds aligned on the {steps.size} steps they all have (up to {last}); "
            f"cut short: {', '.join(short)}"
        )
        notes.setdefault((label, note), []).append(metric)
    if steps.size == 0:
        return None
    mean, low, high = bootstrap_ci(values, axis=0)
    x_time = _mean_time(used, steps)
    return Curve(label, metric, steps, x_time, mean, low, high, tuple(r.path for r in used))


def horizon_curves(
    runs: Sequence[Run],
    keys: Sequence[str] | None = None,
    *,
    baselines: Sequence[str] | None = None,
    protocols: Sequence[str] | None = None,
) -> list[Curve]:
    """Position error against the horizon, per protocol and model, from each run's ``errors.csv``.

    The learnt model of a run is labelled as its group (:func:`run_label`); the baselines the run
    reports beside it get the same label with the baseline's name, and count once per seed.

    Args:
        runs (sequence of Run): Prediction runs; those without ``errors.csv`` (action prediction)
            are left out with a warning.
        keys (sequence of str, optional): Group-by keys (default: :func:`default_group_keys`).
        baselines (sequence of str, optional): The baselines to keep (``constant_velocity``,
            ...); default all that the runs report, ``[]`` none.
        protocols (sequence of str, optional): The rollout protocols to keep; default all.

    Returns:
        list of Curve: ``metric`` is ``<protocol>_position_mse``, ``steps`` the horizons that
        every run of the line reports; sorted by protocol (file order), then label.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*torch.jit.script.* is deprecated")
        from marl_gn.prediction.report import ERRORS_CSV, read_error_rows

    keys = default_group_keys(runs) if keys is None else keys
    samples: dict[tuple[str, str], dict[Any, tuple[Path, dict]]] = {}
    found_protocols: dict[str, None] = {}
    for run in runs:
        if not (run.path / ERRORS_CSV).is_file():
            log.warning("%s: no %s (not a state-prediction run), left out", run.path, ERRORS_CSV)
            continue
        for row in read_error_rows(run.path):
            learnt = row["model"] == run.config.predict.model.name
            if not learnt and baselines is not None and row["model"] not in baselines:
                continue
            if protocols is not None and row["protocol"] not in protocols:
                continue
            found_protocols.setdefault(row["protocol"], None)
            label = run_label(run, keys, model=row["model"])
            sample = run.path if learnt else ("seed", run.config.seed)
            samples.setdefault((row["protocol"], label), {}).setdefault(sample, (run.path, row))
    order = {p: i for i, p in enumerate(found_protocols)}
    curves = []
    for (protocol, label), found in sorted(
        samples.items(), key=lambda i: (order[i[0][0]], i[0][1])
    ):
        curve = _horizon_curve(label, protocol, list(found.values()))
        if curve is not None:
            curves.append(curve)
    return curves


def _horizon_curve(label: str, protocol: str, found: Sequence[tuple[Path, dict]]) -> Curve | None:
    rows = [row for _, row in found]
    columns = set.intersection(*({k for k in r if k.startswith("h")} for r in rows))
    horizons = np.array(sorted(int(c[1:]) for c in columns), dtype=np.int64)
    values = np.array([[r[f"h{h}"] for h in horizons] for r in rows], dtype=float)
    finite = np.isfinite(values).all(axis=0)
    if not finite.all():
        log.warning("%s, %s: non-finite errors at some horizons, left out", label, protocol)
    if not finite.any():
        return None
    mean, low, high = bootstrap_ci(values[:, finite], axis=0)
    runs = tuple(path for path, _ in found)
    return Curve(label, f"{protocol}_position_mse", horizons[finite], None, mean, low, high, runs)


def write_curves_csv(curves: Sequence[Curve], path: str | Path) -> Path:
    """Write ``curves`` as ``group,metric,step,time_s,mean,low,high,seeds``, one row per point.

    ``time_s`` is empty where a curve has no time; ``step`` is the horizon for horizon curves.
    """
    path = Path(path)
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(CURVES_COLUMNS)
        for c in curves:
            times = c.x_time if c.x_time is not None else [None] * len(c.steps)
            seeds = c.seeds if c.seeds is not None else [c.n_seeds] * len(c.steps)
            for step, t, n, *band in zip(c.steps, times, seeds, c.mean, c.low, c.high, strict=True):
                time_s = "" if t is None else repr(float(t))
                bounds = [repr(float(v)) for v in band]
                x = int(step) if float(step).is_integer() else float(step)
                writer.writerow([c.group, c.metric, x, time_s, *bounds, int(n)])
    return path
