"""MPE tasks as batched multi-agent TorchRL environments (mpe2, torch and VMAS backends).

See ``docs/envs.md`` for the TensorDict layout, the metrics and the differences between backends.
"""

from marl_gn.envs.base import MPEEnvBase, NonFiniteActionError
from marl_gn.envs.factory import make_env
from marl_gn.envs.metrics import episode_metrics, spread_metrics, task_metrics
from marl_gn.envs.policies import (
    SCRIPTED_REFERENCES,
    GreedySpreadPolicy,
    NearestLandmarkPolicy,
    RandomPolicy,
    SpreadPolicy,
    UnclaimedLandmarkPolicy,
    hungarian_targets,
    mean_episode_return,
    nearest_targets,
    normalized_score,
    steer,
    unclaimed_targets,
)
from marl_gn.envs.tasks import BACKENDS, TASKS, TaskSpec, get_task

__all__ = [
    "BACKENDS",
    "SCRIPTED_REFERENCES",
    "TASKS",
    "GreedySpreadPolicy",
    "MPEEnvBase",
    "NearestLandmarkPolicy",
    "NonFiniteActionError",
    "RandomPolicy",
    "SpreadPolicy",
    "TaskSpec",
    "UnclaimedLandmarkPolicy",
    "episode_metrics",
    "get_task",
    "hungarian_targets",
    "make_env",
    "mean_episode_return",
    "nearest_targets",
    "normalized_score",
    "spread_metrics",
    "steer",
    "task_metrics",
    "unclaimed_targets",
]
