"""The mpe2 particle physics of Cooperative Navigation, in torch: an exact next-state model.

mpe2 (``mpe2._mpe_utils.core.World.step``) moves every agent with the push of its action, a soft
contact force between colliding agents, damping, and explicit Euler integration in which the
position moves with the velocity *before* the update::

    u_i   = sensitivity * [a_i,right - a_i,left, a_i,up - a_i,down]
    f_i   = u_i + sum_j c * k * log(1 + exp(-(|p_i - p_j| - 2 r) / k)) * (p_i - p_j) / |p_i - p_j|
    p_i'  = p_i + v_i * dt
    v_i'  = v_i * (1 - damping) + f_i / m * dt

:func:`mpe_spread_step` is that step for a batch of worlds. It is the "perfect model" that checks
the rollout protocol (its recursive rollouts have no error) and a reference for learnt models.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from marl_gn import keys


@dataclass(frozen=True)
class SpreadPhysics:
    """Constants of mpe2's simple_spread world (``World`` and ``simple_spread.Scenario``)."""

    dt: float = 0.1
    damping: float = 0.25
    contact_force: float = 100.0
    contact_margin: float = 1e-3
    agent_size: float = 0.15
    mass: float = 1.0
    sensitivity: float = 5.0


def mpe_spread_step(
    state: Tensor, action: Tensor, physics: SpreadPhysics = SpreadPhysics()
) -> Tensor:
    """One mpe2 step of every agent: ``[vx, vy, x, y]`` and actions in, next state out.

    Args:
        state (Tensor): node states ``[vx, vy, x, y]``.
        action (Tensor): mpe2 continuous actions ``[no-op, left, right, down, up]``.
        physics (SpreadPhysics): the world constants.

    Returns:
        The next node states.

    Shapes:
        - state: ``[*B, N, 4]``; action: ``[*B, N, 5]``; output: ``[*B, N, 4]``

    Example:
        >>> s = torch.tensor([[[0.0, 0.0, 0.0, 0.0]]])
        >>> a = torch.tensor([[[0.0, 0.0, 1.0, 0.0, 0.0]]])  # push right
        >>> mpe_spread_step(s, a)
        tensor([[[0.5000, 0.0000, 0.0000, 0.0000]]])
    """
    vel, pos = state[..., keys.VEL_SLICE], state[..., keys.POS_SLICE]
    push = torch.stack([action[..., 2] - action[..., 1], action[..., 4] - action[..., 3]], -1)
    force = physics.sensitivity * push
    delta = pos.unsqueeze(-2) - pos.unsqueeze(-3)  # [*B, N, N, 2]: p_i - p_j
    dist = delta.norm(dim=-1, keepdim=True)
    k = physics.contact_margin
    penetration = torch.logaddexp(torch.zeros_like(dist), -(dist - 2 * physics.agent_size) / k) * k
    eye = torch.eye(pos.shape[-2], dtype=torch.bool, device=pos.device).unsqueeze(-1)
    contact = torch.where(
        eye, 0.0, physics.contact_force * delta / dist.clamp_min(1e-12) * penetration
    )
    force = force + contact.sum(-2)
    next_pos = pos + vel * physics.dt
    next_vel = vel * (1 - physics.damping) + force / physics.mass * physics.dt
    return torch.cat([next_vel, next_pos], dim=-1)
