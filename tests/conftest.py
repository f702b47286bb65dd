"""Test-wide settings: headless rendering, no network for W&B, a clean working directory."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("WANDB_SILENT", "true")
os.environ.pop("WANDB_API_KEY", None)

import torch

# The models under test are tiny: one intra-op thread is faster than two, and keeps a loaded
# 2-core machine from thrashing (OpenMP threads spin while they wait for each other).
torch.set_num_threads(1)


import logging  # noqa: E402
import subprocess  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
from commandline import COMMAND  # noqa: E402


@pytest.fixture(autouse=True)
def _reset_marl_gn_log():
    """Each test starts with the ``marl_gn`` logger as a fresh process has it."""
    yield
    log = logging.getLogger("marl_gn")
    for handler in list(log.handlers):
        log.removeHandler(handler)
        handler.close()


@pytest.fixture
def marl_gn():
    """Run the real ``marl-gn`` command; returns the ``CompletedProcess``."""

    def run(*args, cwd=ROOT, timeout=180, env=None):
        return subprocess.run(
            [*COMMAND, *args], capture_output=True, text=True, cwd=cwd, timeout=timeout, env=env
        )

    return run
