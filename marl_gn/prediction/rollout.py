"""Rolling a one-step model forward: teacher-forced, the paper's protocol, and fully recursive.

A *step function* maps ``(state, action, hidden) -> (next_state, hidden)`` on node states
``[*B, N, 4]``; learnt predictors, the baselines below and the exact physics all are one. From
true states ``s_0 .. s_H`` and actions ``a_0 .. a_{H-1}``, :func:`rollout` predicts
``s_1 .. s_H`` under one of three protocols:

- ``one_step``: the input at every step is the true state (teacher forcing); the hidden graph of
  a recurrent model is still carried along.
- ``given_velocity``: the paper's protocol (section 5.2): true velocities are given at every step,
  positions come from the model's previous prediction.
- ``recursive``: everything comes from the previous prediction.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from torch import Tensor

from marl_gn import keys
from marl_gn.prediction.physics import SpreadPhysics, mpe_spread_step

StepFn = Callable[[Tensor, Tensor, Any], tuple[Tensor, Any]]
PROTOCOLS = ("one_step", "given_velocity", "recursive")
HORIZONS = (1, 5, 20, 100)


def rollout(step_fn: StepFn, states: Tensor, actions: Tensor, *, protocol: str) -> Tensor:
    """Predict ``s_1 .. s_H`` from ``s_0`` (and more, by protocol) and the actions.

    Args:
        step_fn (callable): ``(state, action, hidden) -> (next_state, hidden)``.
        states (Tensor): true states ``s_0 .. s_H``.
        actions (Tensor): actions ``a_0 .. a_{H-1}``.
        protocol (str): ``one_step``, ``given_velocity`` or ``recursive``.

    Returns:
        Predicted states; index 0 is the true ``s_0``, index ``h`` the prediction of ``s_h``.

    Shapes:
        - states: ``[E, H + 1, N, 4]``; actions: ``[E, H, N, A]``; output: ``[E, H + 1, N, 4]``

    Example:
        >>> s = torch.zeros(2, 4, 3, 4)
        >>> a = torch.zeros(2, 3, 3, 5)
        >>> rollout(constant_state, s, a, protocol="recursive").shape
        torch.Size([2, 4, 3, 4])
    """
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}")
    horizon = actions.shape[1]
    if states.shape[1] != horizon + 1:
        raise ValueError(f"states must hold H + 1 = {horizon + 1} steps, got {states.shape[1]}")
    predicted, current, hidden = [states[:, 0]], states[:, 0], None
    for t in range(horizon):  # a loop over time: each step needs the previous prediction
        if protocol == "one_step":
            current = states[:, t]
        elif protocol == "given_velocity":
            true_vel = states[:, t, :, keys.VEL_SLICE]
            current = torch.cat([true_vel, current[..., keys.POS_SLICE]], dim=-1)
        current, hidden = step_fn(current, actions[:, t], hidden)
        predicted.append(current)
    return torch.stack(predicted, dim=1)


def position_errors(predicted: Tensor, states: Tensor) -> Tensor:
    """Mean squared position error at each horizon ``h = 1 .. H``, ``[H]``.

    Averaged over episodes, agents and the two coordinates.
    """
    diff = predicted[:, 1:, :, keys.POS_SLICE] - states[:, 1:, :, keys.POS_SLICE]
    return diff.pow(2).mean(dim=(0, 2, 3))


def state_errors(predicted: Tensor, states: Tensor) -> Tensor:
    """Mean squared error of the whole state ``[vx, vy, x, y]`` at each horizon, ``[H]``."""
    return (predicted[:, 1:] - states[:, 1:]).pow(2).mean(dim=(0, 2, 3))


def constant_state(state: Tensor, action: Tensor, hidden: Any = None) -> tuple[Tensor, Any]:
    """Baseline: nothing moves, ``s_{t+1} = s_t``."""
    return state, hidden


def constant_velocity(
    state: Tensor, action: Tensor, hidden: Any = None, dt: float = SpreadPhysics.dt
) -> tuple[Tensor, Any]:
    """Baseline: velocities stay, positions move with them, ``x_{t+1} = x_t + v_t dt``."""
    vel, pos = state[..., keys.VEL_SLICE], state[..., keys.POS_SLICE]
    return torch.cat([vel, pos + vel * dt], dim=-1), hidden


def exact_physics(state: Tensor, action: Tensor, hidden: Any = None) -> tuple[Tensor, Any]:
    """The simulator itself (:func:`~marl_gn.prediction.physics.mpe_spread_step`)."""
    return mpe_spread_step(state, action), hidden


BASELINES: dict[str, StepFn] = {
    "constant_state": constant_state,
    "constant_velocity": constant_velocity,
}
