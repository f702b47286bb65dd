"""Run plumbing that every command uses, below the learning layers.

* :mod:`~marl_gn.runs.run_dir`: the run folder (recipe, log file, timestamped names);
* :mod:`~marl_gn.runs.metrics`: the metric logger (CSV always, W&B and TensorBoard optional);
* :mod:`~marl_gn.runs.wandb_mode`: whether W&B runs online or offline;
* :mod:`~marl_gn.runs.seeding`: one seed for Python, NumPy and torch, and the runtime settings;
* :mod:`~marl_gn.runs.allocator`: the C allocator's thresholds of a training process;
* :mod:`~marl_gn.runs.signals`: stopping a loop cleanly on SIGINT/SIGTERM;
* :mod:`~marl_gn.runs.video`, :mod:`~marl_gn.runs.figures`: writing videos and figures.
"""

from marl_gn.runs.metrics import MetricLogger, check_metric_name, read_metrics
from marl_gn.runs.run_dir import create_run_dir, run_dir_for, setup_logging, timestamped_dir
from marl_gn.runs.seeding import (
    mark_absent_modules,
    preserved_random_state,
    seed_everything,
    setup_runtime,
)
from marl_gn.runs.signals import StopOnSignal
from marl_gn.runs.video import write_video
from marl_gn.runs.wandb_mode import resolve_wandb_mode

__all__ = [
    "MetricLogger",
    "StopOnSignal",
    "check_metric_name",
    "create_run_dir",
    "mark_absent_modules",
    "preserved_random_state",
    "read_metrics",
    "resolve_wandb_mode",
    "run_dir_for",
    "seed_everything",
    "setup_logging",
    "setup_runtime",
    "timestamped_dir",
    "write_video",
]
