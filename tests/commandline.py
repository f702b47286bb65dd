"""The ``marl-gn`` command line of this environment, and tiny overrides, for the tests."""

import sys
from pathlib import Path

SCRIPT = Path(sys.executable).with_name("marl-gn")
COMMAND = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "marl_gn.cli"]

TINY = [
    "env.num_envs=2",
    "control.total_frames=200",
    "control.frames_per_batch=50",
    "control.warmup_frames=100",
    "control.batch_size=32",
    "control.replay.size=1000",
    "control.network.num_cells=16",
    "control.eval.every_frames=100",
    "control.eval.episodes=2",
    "control.eval.final_episodes=0",
    "control.checkpoint.every_frames=100",
    "control.log_every_frames=50",
    "logger.console=false",
]
"""Overrides that make any control recipe train 200 frames (3 updates) in seconds (with no final
evaluation: the tests that check it turn it on)."""


def overridden(*lists):
    """Overrides joined with each key once, a later list's value replacing an earlier one's
    (``marl-gn`` refuses a key given twice)."""
    merged: dict[str, str] = {}
    for overrides in lists:
        for override in overrides:
            merged[override.partition("=")[0]] = override
    return list(merged.values())
