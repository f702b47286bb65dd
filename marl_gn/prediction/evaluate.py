"""Evaluation of predictors on held-out episodes: one-step error, rollouts, action agreement."""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from marl_gn.prediction.data import Trajectories
from marl_gn.prediction.models import Predictor
from marl_gn.prediction.rollout import (
    BASELINES,
    PROTOCOLS,
    StepFn,
    exact_physics,
    position_errors,
    rollout,
    state_errors,
)

MOVE_DIMS = slice(1, 5)  # mpe2 actions [no-op, left, right, down, up]


def rollout_all(step_fn: StepFn, data: Trajectories, horizon: int) -> dict[str, Tensor]:
    """Predicted states under every protocol, ``{protocol: [E, H + 1, N, 4]}``."""
    states = data.states_through_time()[:, : horizon + 1]
    actions = data.action[:, :horizon]
    with torch.no_grad():
        return {p: rollout(step_fn, states, actions, protocol=p) for p in PROTOCOLS}


def state_metrics(predictions: dict[str, Tensor], data: Trajectories, horizon: int) -> dict:
    """Errors of one model's rollouts.

    Returns:
        ``one_step_mse`` (whole state, teacher forced, mean over steps), ``one_step_position_mse``
        and ``{protocol}_position_mse``: a ``[H]`` tensor of position MSE at each horizon.
    """
    states = data.states_through_time()[:, : horizon + 1]
    out: dict[str, Any] = {
        "one_step_mse": float(state_errors(predictions["one_step"], states).mean()),
        "one_step_position_mse": float(position_errors(predictions["one_step"], states).mean()),
    }
    for protocol, predicted in predictions.items():
        out[f"{protocol}_position_mse"] = position_errors(predicted, states)
    return out


def reference_models(backend: str) -> dict[str, StepFn]:
    """The baselines to report beside a learnt model; the exact physics for mpe2 data (the
    pettingzoo backend, or the torch backend, which has mpe2's physics)."""
    refs = dict(BASELINES)
    if backend in ("pettingzoo", "torch"):
        refs["exact_physics"] = exact_physics
    return refs


def action_metrics(predictor: Predictor, inputs: Tensor, expert_action: Tensor) -> dict[str, float]:
    """Error of predicted actions against the expert's, teacher forced through each episode.

    Returns:
        ``action_mse``; ``mean_action_mse``, the error of always predicting the expert's mean
        action (the best constant); and ``direction_agreement``, the fraction of agent-steps where
        the largest movement component (left, right, down, up) of the prediction is the expert's.

    Shapes:
        - inputs: ``[E, T, N, F]``; expert_action: ``[E, T, N, 5]``
    """
    outs, hidden = [], None
    with torch.no_grad():
        for t in range(inputs.shape[1]):
            out, hidden = predictor(inputs[:, t], hidden)
            outs.append(out)
    predicted = torch.stack(outs, dim=1)
    agree = predicted[..., MOVE_DIMS].argmax(-1) == expert_action[..., MOVE_DIMS].argmax(-1)
    return {
        "action_mse": float((predicted - expert_action).pow(2).mean()),
        "mean_action_mse": float(expert_action.var(dim=(0, 1, 2), unbiased=False).mean()),
        "direction_agreement": float(agree.float().mean()),
    }
