"""GN prediction tasks: next state from (state, action), expert action from state.

Data are generated locally (:mod:`~marl_gn.prediction.data`), models are the graph library's
(:mod:`~marl_gn.prediction.models`), rollouts follow three protocols
(:mod:`~marl_gn.prediction.rollout`), and :func:`~marl_gn.prediction.train.train_predictor` runs a
recipe's ``predict`` section end to end (``marl-gn predict``), writing the checkpoint that
``marl-gn predict --resume`` continues from (:mod:`~marl_gn.prediction.checkpoint`). See
``docs/prediction.md``.
"""

from marl_gn.graph.checkpoint import load_predictor, save_predictor
from marl_gn.io import atomic_save
from marl_gn.prediction.data import Trajectories, collect_trajectories, make_data_policy
from marl_gn.prediction.models import PREDICTOR_MODELS, Predictor, model_kwargs, state_step
from marl_gn.prediction.physics import SpreadPhysics, mpe_spread_step
from marl_gn.prediction.rollout import (
    BASELINES,
    PROTOCOLS,
    constant_state,
    constant_velocity,
    exact_physics,
    position_errors,
    rollout,
    state_errors,
)

__all__ = [
    "BASELINES",
    "PREDICTOR_MODELS",
    "PROTOCOLS",
    "Predictor",
    "SpreadPhysics",
    "Trajectories",
    "atomic_save",
    "collect_trajectories",
    "constant_state",
    "constant_velocity",
    "exact_physics",
    "load_predictor",
    "make_data_policy",
    "model_kwargs",
    "mpe_spread_step",
    "position_errors",
    "rollout",
    "save_predictor",
    "state_errors",
    "state_step",
]
