"""Run folders found, read and grouped: the runs behind ``marl-gn plot`` and its curves.

Run folders are found at any depth (:func:`find_run_dirs`), read (:func:`load_run`: recipe and
metrics) and grouped by a label made of recipe keys (:func:`group_runs`; by default the
algorithm, or the predictor of a prediction run, plus the task and N where they differ).
:mod:`marl_gn.analysis.curves` summarizes each group over its seeds.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from marl_gn.config import RecipeConfig, RecipeError, load_recipe, recipe_to_dict
from marl_gn.runs.metrics import read_metrics
from marl_gn.runs.run_dir import METRICS_FILE, RECIPE_FILE

MODEL_KEY = "predict.model.name"
ALGORITHM_KEY = "control.algorithm"
VARYING_KEYS = ("env.task", "env.num_agents")
_SHORT_NAMES = {"env.num_agents": "N"}
_BARE_KEYS = {ALGORITHM_KEY, MODEL_KEY, "env.task", "name"}

log = logging.getLogger("marl_gn")


@dataclass(frozen=True)
class Run:
    """One run folder, read.

    Attributes:
        path (Path): The run folder.
        config (RecipeConfig): Its ``recipe.yaml``.
        metrics (dict): Its ``metrics.csv``, as :func:`marl_gn.runs.read_metrics` returns it.
        kind (str): ``"predict"`` when it logged ``predict/...`` metrics, else ``"train"``.
    """

    path: Path
    config: RecipeConfig
    metrics: dict[str, list[tuple[int, float]]]
    kind: str


def is_run_dir(path: Path) -> bool:
    """Whether ``path`` is a run folder: it holds ``recipe.yaml`` and ``metrics.csv``."""
    return (path / RECIPE_FILE).is_file() and (path / METRICS_FILE).is_file()


def find_run_dirs(paths: Sequence[str | Path]) -> list[Path]:
    """The run folders given, or found at any depth under the folders given.

    Args:
        paths (sequence of str or Path): Run folders, or folders holding run folders.

    Returns:
        list of Path: Sorted within each given path, without duplicates; the inside of a run
        folder is not searched.

    Raises:
        RecipeError: A path that does not exist, or no run folder at all.
    """
    found: dict[Path, None] = {}
    for given in map(Path, paths):
        if not given.is_dir():
            raise RecipeError("not a folder", source=str(given))
        if is_run_dir(given):
            found.setdefault(given, None)
            continue
        here = []
        for root, dirs, _ in os.walk(given):
            if is_run_dir(Path(root)):
                here.append(Path(root))
                dirs.clear()
            else:
                dirs[:] = [d for d in dirs if not d.startswith(".")]
        for path in sorted(here):
            found.setdefault(path, None)
    if not found:
        names = ", ".join(str(p) for p in paths)
        raise RecipeError(
            f"no run folder ({RECIPE_FILE} and {METRICS_FILE}) in {names}", source="marl-gn plot"
        )
    return list(found)


def load_run(path: str | Path) -> Run:
    """Read one run folder (recipe and metrics).

    Raises:
        RecipeError: The recipe does not load.
        FileFormatError: ``metrics.csv`` is not a metrics file (:func:`marl_gn.runs.read_metrics`).
    """
    path = Path(path)
    config = load_recipe(path / RECIPE_FILE)
    metrics = read_metrics(path)  # a row cut by a kill is left out, with a warning
    kind = "predict" if any(m.startswith("predict/") for m in metrics) else "train"
    return Run(path, config, metrics, kind)


def load_runs(paths: Sequence[str | Path]) -> list[Run]:
    """:func:`load_run` of every run folder that :func:`find_run_dirs` finds."""
    return [load_run(p) for p in find_run_dirs(paths)]


def recipe_value(config: RecipeConfig, key: str) -> Any:
    """The value of a dotted recipe key.

    Raises:
        RecipeError: No such key (names ``--group-by``).

    Example:
        >>> from marl_gn.config import load_recipe
        >>> recipe_value(load_recipe({}, ["env.num_agents=10"]), "env.num_agents")
        10
    """
    value: Any = recipe_to_dict(config)
    for part in key.split("."):
        if not isinstance(value, Mapping) or part not in value:
            raise RecipeError(f"unknown recipe key {key!r}", source="--group-by")
        value = value[part]
    return value


def format_label(parts: Sequence[tuple[str, Any]]) -> str:
    """A group label from ``(dotted key, value)`` pairs.

    Example:
        >>> format_label([("control.algorithm", "maddpg"), ("env.num_agents", 10), ("seed", 1)])
        'maddpg, N=10, seed=1'
    """
    out = []
    for key, value in parts:
        if key in _BARE_KEYS:
            out.append(str(value))
        else:
            out.append(f"{_SHORT_NAMES.get(key, key.rsplit('.', 1)[-1])}={value}")
    return ", ".join(out)


def default_group_keys(runs: Sequence[Run]) -> list[str]:
    """The algorithm (the predictor for prediction runs), then the task and N where they differ."""
    keys = [MODEL_KEY if runs and all(r.kind == "predict" for r in runs) else ALGORITHM_KEY]
    for key in VARYING_KEYS:
        if len({str(recipe_value(r.config, key)) for r in runs}) > 1:
            keys.append(key)
    return keys


def run_label(run: Run, keys: Sequence[str], *, model: str | None = None) -> str:
    """The label of ``run``'s group; a prediction run's label starts with its model.

    Args:
        run (Run): The run.
        keys (sequence of str): Dotted recipe keys.
        model (str, optional): Put this model in place of the run's own (for the baselines that
            a prediction run reports beside its model).
    """
    parts = [(k, recipe_value(run.config, k)) for k in keys]
    if run.kind == "predict":
        name = model if model is not None else run.config.predict.model.name
        parts = [(MODEL_KEY, name), *[p for p in parts if p[0] != MODEL_KEY]]
    return format_label(parts)


def group_runs(runs: Sequence[Run], keys: Sequence[str] | None = None) -> dict[str, list[Run]]:
    """Runs by group label (sorted); ``keys`` None for :func:`default_group_keys`."""
    keys = default_group_keys(runs) if keys is None else keys
    groups: dict[str, list[Run]] = {}
    for run in runs:
        groups.setdefault(run_label(run, keys), []).append(run)
    return dict(sorted(groups.items()))
