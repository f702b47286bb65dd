"""The memory of ``marl-gn predict``, estimated from its recipe before anything is built.

What :func:`~marl_gn.prediction.train.train_predictor` holds, counted as
:mod:`marl_gn.control.memory` counts a training run's (float32 numbers, about):

- the training trajectories: ``predict.episodes_per_refresh`` episodes of ``env.max_steps``
  steps, each step the rollout's TensorDict and the dense ``state``, ``action``, ``next_state``
  and ``observation`` of every agent (the observation grows with ``N``);
- the held-out trajectories: ``predict.eval_episodes`` episodes of ``predict.horizon`` steps;
- the two batches of environments that collect them;
- one gradient step: ``predict.batch_size`` windows of ``predict.window`` graphs, every edge of
  each (``N (N - 1)``, a full graph) holding the edge update's input, hidden layer and message
  for every message-passing step (the backward pass keeps them all);
- the evaluation's rollouts: one step of every held-out episode's graph at a time.

:func:`check_prediction_memory` refuses a recipe whose estimate exceeds the memory available.

Example:
    >>> from marl_gn.config import load_recipe
    >>> cfg = load_recipe("predict_state_gn")
    >>> [p.what for p in prediction_parts(cfg)][:2]
    ['the training trajectories', 'the held-out trajectories']
"""

from __future__ import annotations

from marl_gn import keys
from marl_gn.config import RecipeConfig
from marl_gn.control.memory import (
    F32,
    MemoryPart,
    env_bytes,
    env_sizes,
    refuse_if_too_big,
    transition_bytes,
)
from marl_gn.modules.graphs import EDGE_FEATURES

__all__ = ["check_prediction_memory", "prediction_parts"]


def _edge_bytes(cfg: RecipeConfig) -> int:
    """Bytes of one edge of one message-passing step of the graph models (0 for ``mlp``)."""
    m = cfg.predict.model
    if m.name == "mlp":
        return 0
    return F32 * (7 * m.hidden_size + (EDGE_FEATURES if m.edge_features else 0))


def prediction_parts(cfg: RecipeConfig) -> list[MemoryPart]:
    """The parts of a prediction run's memory (see the module's docstring).

    Args:
        cfg (RecipeConfig): A recipe of ``marl-gn predict``.

    Returns:
        list[MemoryPart]: The parts, for :func:`~marl_gn.control.memory.refuse_if_too_big`.
    """
    p, s = cfg.predict, env_sizes(cfg)
    n = s.agents
    _, obs, act = s.groups[keys.AGENTS]
    step = F32 * n * (2 * keys.NODE_STATE_DIM + act + obs) + transition_bytes(cfg, s)
    edges = n * (n - 1)
    agents = f"{n} agents observing {obs} numbers each"
    return [
        MemoryPart(
            "the training trajectories",
            p.episodes_per_refresh * cfg.env.max_steps * step,
            f"{p.episodes_per_refresh} episodes of {cfg.env.max_steps} steps of {agents}",
            ("predict.episodes_per_refresh", "env.num_agents", "env.max_steps"),
        ),
        MemoryPart(
            "the held-out trajectories",
            p.eval_episodes * p.horizon * step,
            f"{p.eval_episodes} episodes of {p.horizon} steps",
            ("predict.eval_episodes", "env.num_agents", "predict.horizon"),
        ),
        MemoryPart(
            "the environments",
            env_bytes(cfg, s, p.episodes_per_refresh) + env_bytes(cfg, s, p.eval_episodes),
            f"{p.episodes_per_refresh} and {p.eval_episodes} of {agents}",
            ("env.num_agents", "predict.eval_episodes"),
        ),
        MemoryPart(
            "one gradient step's graph edges",
            p.batch_size * p.window * p.model.message_passing_steps * edges * _edge_bytes(cfg),
            f"{p.batch_size} windows of {p.window} graphs of {edges} edges",
            ("predict.batch_size", "predict.window", "env.num_agents"),
        ),
        MemoryPart(
            "the evaluation's graph edges",
            p.eval_episodes * edges * _edge_bytes(cfg),
            f"{p.eval_episodes} graphs of {edges} edges",
            ("predict.eval_episodes", "env.num_agents"),
        ),
    ]


def check_prediction_memory(cfg: RecipeConfig) -> int:
    """Refuse a prediction run that cannot fit in the memory available (of the CPU, where
    prediction runs); returns the estimate in bytes. Nothing is built: call it before the run
    folder is made.

    Raises:
        ResourceError: One line with the estimate, its parts, the memory available and the
            settings to lower.
    """
    return refuse_if_too_big("prediction", prediction_parts(cfg), "cpu")  # where it all runs
