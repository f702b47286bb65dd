"""One job of a sweep: the recipe's command, run in this process into its own run folder.

A job does what ``marl-gn train`` or ``marl-gn predict`` does with the same recipe and
overrides, through the same entry points (:func:`marl_gn.pipeline.train_recipe`,
:func:`marl_gn.prediction.train_predictor`), and writes what the command would print to
``stdout.txt`` in the run folder.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from pathlib import Path

from marl_gn.analysis.plots import plot_learning_curve
from marl_gn.config import load_recipe
from marl_gn.pipeline.stages import train_recipe
from marl_gn.prediction.train import train_predictor
from marl_gn.runs.run_dir import create_run_dir
from marl_gn.sweep.plan import SweepPlan

STDOUT_FILE = "stdout.txt"
"""In each run folder: what the command printed."""
EXIT_INTERRUPTED = 130


def run_job(plan: SweepPlan, overrides: Sequence[str], run_dir: str | Path) -> int:
    """Run the plan's command for one point and seed into ``run_dir``.

    Args:
        plan (SweepPlan): The sweep.
        overrides (sequence of str): The point's overrides and its ``seed=S``.
        run_dir (str | Path): The job's run folder (set as ``run.dir``).

    Returns:
        int: 0 when the run finished, 130 when it was interrupted (after its checkpoint).

    Raises:
        RecipeError: The recipe does not load with these overrides.
        Exception: Whatever the run raised; the sweep records it as a failed job.
    """
    run_dir = Path(run_dir)
    cfg = load_recipe(
        plan.recipe_path, [*plan.overrides, *overrides, f"run.dir={run_dir}"], command=plan.command
    )
    create_run_dir(cfg)
    with (run_dir / STDOUT_FILE).open("a") as out, contextlib.redirect_stdout(out):
        if plan.command == "predict":
            print("\n".join(train_predictor(cfg, run_dir, progress=False).report()))
            return 0
        result = train_recipe(cfg, run_dir)
        plot = plot_learning_curve(run_dir)
        print("\n".join(result.report()))
        if plot is not None:
            print(f"plot:    {plot}")
        return EXIT_INTERRUPTED if result.interrupted else 0
