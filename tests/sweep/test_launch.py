"""The Hydra side of a sweep: the command line that Hydra's multirun gets."""

import pytest

from marl_gn.sweep.launch import hydra_overrides
from marl_gn.sweep.plan import plan_sweep

TINY = ["env.num_envs=2", "control.frames_per_batch=50", "control.batch_size=32"]


def test_launcher_jobs_grid_and_seeds_reach_hydras_command_line():
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    plan = plan_sweep(
        "spread_maddpg",
        [*TINY, "control.actor_lr=0.01,0.001"],
        seeds="0-2",
        launcher="joblib",
        jobs=2,
        hydra=["hydra.launcher.verbose=1"],
    )
    assert hydra_overrides(plan) == [
        "hydra/launcher=joblib",
        "hydra/job_logging=none",
        "hydra/hydra_logging=none",
        "hydra.launcher.n_jobs=2",
        "hydra.launcher.verbose=1",
        "control.actor_lr=0.01,0.001",
        "seed=0,1,2",
    ]
