"""The DDPG family (DDPG, MADDPG, GN-MADDPG) as one TorchRL algorithm with three critic views.

* :func:`build_algorithm` / :class:`MultiAgentDDPG`: actors, critics, targets and losses of every
  group, from the recipe's ``control`` section.
* :func:`train`: the training loop (``marl-gn train``) in named steps (build, restore, loop,
  finish); :func:`update_step`: one update.
* :class:`Evaluator`: deterministic evaluation with the normalized score (``marl-gn evaluate``).
* :mod:`~marl_gn.control.diagnostics`: gradient norms, action saturation and spread, exploration
  scale, the critics' Q against the Monte-Carlo return (why a run stalls; ``docs/metrics.md``).
* :class:`EpisodeRecorder`: frames of evaluation episodes, for videos (``evaluate --video``).
* :func:`load_checkpoint` / :func:`save_checkpoint`: atomic, ``weights_only`` training checkpoints.
* :class:`NStepReturns`: n-step returns (TorchRL ``MultiStep``) and scaled rewards of a collected
  batch, for the critic target; :func:`build_schedulers`: learning-rate schedules.

See ``docs/control.md``.
"""

from marl_gn.control.algorithm import MultiAgentDDPG, build_algorithm, group_dims
from marl_gn.control.builders import build_env, build_optimizers, build_replay_buffer
from marl_gn.control.checkpoint import CHECKPOINT_FILE, load_checkpoint, save_checkpoint
from marl_gn.control.evaluation import Evaluator
from marl_gn.control.recording import EpisodeRecorder
from marl_gn.control.returns import NStepReturns
from marl_gn.control.schedules import build_schedulers
from marl_gn.control.trainer import Training, TrainResult, build_training, train
from marl_gn.control.update import NonFiniteLossError, update_step

__all__ = [
    "CHECKPOINT_FILE",
    "EpisodeRecorder",
    "Evaluator",
    "MultiAgentDDPG",
    "NStepReturns",
    "NonFiniteLossError",
    "TrainResult",
    "Training",
    "build_algorithm",
    "build_env",
    "build_optimizers",
    "build_replay_buffer",
    "build_schedulers",
    "build_training",
    "group_dims",
    "load_checkpoint",
    "save_checkpoint",
    "train",
    "update_step",
]
