"""Run plumbing shared by every command: run folders, the metric logger, seeding, videos."""

from marl_gn.tools.metrics import MetricLogger, check_metric_name, read_metrics
from marl_gn.tools.run_dir import create_run_dir, run_dir_for, setup_logging
from marl_gn.tools.seeding import seed_everything, setup_runtime
from marl_gn.tools.video import write_video
from marl_gn.tools.wandb_mode import resolve_wandb_mode

__all__ = [
    "MetricLogger",
    "check_metric_name",
    "create_run_dir",
    "read_metrics",
    "resolve_wandb_mode",
    "run_dir_for",
    "seed_everything",
    "setup_logging",
    "setup_runtime",
    "write_video",
]
