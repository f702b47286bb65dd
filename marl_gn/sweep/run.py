"""Running a planned sweep: write the plan, launch the jobs through Hydra, write the summary."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

import yaml

from marl_gn.config import RecipeError
from marl_gn.sweep.launch import launch
from marl_gn.sweep.plan import SWEEP_FILE, SweepPlan, default_sweep_dir
from marl_gn.sweep.summary import SweepSummary, summarize_sweep


def run_sweep(
    plan: SweepPlan, sweep_dir: str | Path | None = None, *, progress: bool = True
) -> SweepSummary:
    """Run every job of ``plan`` through its Hydra launcher, then write the summary.

    Args:
        plan (SweepPlan): From :func:`~marl_gn.sweep.plan.plan_sweep`.
        sweep_dir (str or Path, optional): The sweep folder; default
            :func:`~marl_gn.sweep.plan.default_sweep_dir`.
        progress (bool, default True): Print a line when each job starts and ends.

    Returns:
        SweepSummary: Also written to ``summary.csv`` and ``summary.md`` (on Ctrl-C too, for the
        jobs that finished).

    Raises:
        RecipeError: ``sweep_dir`` already holds a sweep.
        RuntimeError: Hydra could not launch the jobs (its message is printed above).
    """
    sweep_dir = Path(sweep_dir) if sweep_dir is not None else default_sweep_dir(plan)
    if (sweep_dir / SWEEP_FILE).exists():
        raise RecipeError(
            "already holds a sweep; choose another --dir, or rebuild its summary with --summarize",
            source=str(sweep_dir),
        )
    sweep_dir.mkdir(parents=True, exist_ok=True)
    data = {
        **plan.to_dict(),
        "progress": progress,
        "created": datetime.now().isoformat(timespec="seconds"),
    }
    (sweep_dir / SWEEP_FILE).write_text(yaml.safe_dump(data, sort_keys=False))
    try:
        launch(plan, sweep_dir.resolve())
    finally:
        summary = summarize_sweep(sweep_dir)
    return summary
