"""Task metrics computed from simulator positions, the same code for every backend.

Each step the environment writes ``("metrics", name)`` of shape ``[*B]``; :func:`episode_metrics`
turns a rollout ``[*B, T]`` into per-episode numbers. Definitions (``d`` is Euclidean distance):

* ``collisions`` (simple_spread): agent pairs ``i < j`` with ``d(i, j) < size_i + size_j``.
* ``min_dist_sum`` (simple_spread): ``sum_l min_i d(agent_i, landmark_l)``; mpe2's global reward
  is its negative.
* ``landmarks_covered`` (simple_spread): landmarks whose nearest agent is closer than
  :data:`COVER_RADIUS` (0.1).
* ``catches`` (simple_tag): colliding (predator, prey) pairs.
* ``goal_dist`` (simple_speaker_listener): listener to goal landmark.
* ``good_goal_dist`` / ``agent_goal_dist`` (simple_adversary / simple_push): nearest good agent to
  the goal landmark; ``adversary_goal_dist``: nearest adversary to the goal landmark.

Example:
    >>> import torch
    >>> agents = torch.tensor([[[0.0, 0.0], [0.2, 0.0]]])
    >>> landmarks = torch.tensor([[[0.05, 0.0], [1.0, 0.0]]])
    >>> m = spread_metrics(agents, landmarks, torch.tensor([0.15, 0.15]))
    >>> m["collisions"], m["landmarks_covered"]
    (tensor([1.]), tensor([1.]))
    >>> round(m["min_dist_sum"].item(), 4)
    0.85
"""

from __future__ import annotations

import torch
from torch import Tensor

from marl_gn import keys

COVER_RADIUS = 0.1
COUNT_METRICS = ("collisions", "catches")


def _pair_dist(a: Tensor, b: Tensor) -> Tensor:
    """Distances ``[*B, Na, Nb]`` between point sets ``[*B, Na, 2]`` and ``[*B, Nb, 2]``."""
    return (a.unsqueeze(-2) - b.unsqueeze(-3)).square().sum(-1).sqrt()


def spread_metrics(agent_pos: Tensor, landmark_pos: Tensor, agent_size: Tensor) -> dict:
    """Cooperative Navigation metrics.

    Args:
        agent_pos (Tensor): Agent positions.
        landmark_pos (Tensor): Landmark positions.
        agent_size (Tensor): Agent radii.

    Returns:
        dict[str, Tensor]: ``collisions``, ``min_dist_sum``, ``landmarks_covered``.

    Shapes:
        - agent_pos: ``[*B, N, 2]``; landmark_pos: ``[*B, L, 2]``; agent_size: ``[N]``
        - each output: ``[*B]`` float32
    """
    n = agent_pos.shape[-2]
    d_aa = _pair_dist(agent_pos, agent_pos)
    upper = torch.ones(n, n, dtype=torch.bool, device=agent_pos.device).triu(1)
    hit = (d_aa < agent_size[:, None] + agent_size[None, :]) & upper
    nearest = _pair_dist(landmark_pos, agent_pos).min(-1).values
    return {
        "collisions": hit.flatten(-2).sum(-1).float(),
        "min_dist_sum": nearest.sum(-1).float(),
        "landmarks_covered": (nearest < COVER_RADIUS).sum(-1).float(),
    }


def _goal_pos(landmark_pos: Tensor, goal_index: Tensor) -> Tensor:
    idx = goal_index.clamp(min=0)[..., None, None].expand(*goal_index.shape, 1, 2)
    return landmark_pos.gather(-2, idx).squeeze(-2)


def task_metrics(
    task: str,
    agent_pos: Tensor,
    landmark_pos: Tensor,
    goal_index: Tensor,
    agent_size: Tensor,
    adversary: Tensor,
) -> dict:
    """The metrics of ``task`` for one step.

    Args:
        task (str): Task name (``marl_gn.envs.tasks.TASKS``).
        agent_pos (Tensor): All agents' positions, simulator order.
        landmark_pos (Tensor): Landmark positions.
        goal_index (Tensor): Index of the goal landmark (``-1`` where the task has none).
        agent_size (Tensor): Agent radii.
        adversary (Tensor): Which agents are adversaries (bool).

    Returns:
        dict[str, Tensor]: Metric name to value, see the module docstring.

    Shapes:
        - agent_pos: ``[*B, A, 2]``; landmark_pos: ``[*B, L, 2]``; goal_index: ``[*B]``
        - agent_size, adversary: ``[A]``
        - each output: ``[*B]`` float32
    """
    if task == "simple_spread":
        return spread_metrics(agent_pos, landmark_pos, agent_size)
    if task == "simple_tag":
        d = _pair_dist(agent_pos[..., adversary, :], agent_pos[..., ~adversary, :])
        reach = agent_size[adversary][:, None] + agent_size[~adversary][None, :]
        return {"catches": (d < reach).flatten(-2).sum(-1).float()}
    goal_d = (agent_pos - _goal_pos(landmark_pos, goal_index).unsqueeze(-2)).norm(dim=-1)
    if task == "simple_speaker_listener":
        return {"goal_dist": goal_d[..., 1].float()}
    good = "good_goal_dist" if task == "simple_adversary" else "agent_goal_dist"
    return {
        good: goal_d[..., ~adversary].min(-1).values.float(),
        "adversary_goal_dist": goal_d[..., adversary].min(-1).values.float(),
    }


def episode_metrics(rollout) -> dict:
    """Per-episode metrics from a rollout of one episode per environment.

    Count metrics (``collisions``, ``catches``) are summed over the steps, the others averaged;
    ``<name>_final`` is the value at the last step.

    Args:
        rollout (TensorDictBase): Output of ``env.rollout(...)``, with ``("next", "metrics")``.

    Returns:
        dict[str, Tensor]: ``[*B]`` values.

    Shapes:
        - rollout: ``[*B, T]``
    """
    step = rollout.get((keys.NEXT, keys.METRICS))
    out = {}
    for name, value in step.items():
        out[name] = value.sum(-1) if name in COUNT_METRICS else value.mean(-1)
        out[f"{name}_final"] = value[..., -1]
    return out
