"""The prediction models, chosen by name: ``gn`` (GN module of Fig. 2), ``in``, ``mlp``.

:class:`Predictor` gives the three one interface, ``out, hidden = predictor(x, hidden)``: the
recurrent GN module carries its hidden graph, the Interaction Network and the MLP return
``hidden=None``. Each is a :mod:`marl_gn.graph` model over dense ``[*B, N, F]`` node features.
:class:`Predictor` and :func:`model_kwargs` live in :mod:`marl_gn.modules.dynamics`, below both
learning layers (the control layer's value expansion trains the same models online); they are
re-exported here.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor

from marl_gn.modules.dynamics import (  # noqa: F401 (re-exported)
    EDGE_FEATURES,
    MODEL_NAMES,
    PREDICTOR_MODELS,
    Predictor,
    model_kwargs,
)
from marl_gn.prediction.rollout import StepFn


def state_step(predictor: Predictor, scale: Tensor) -> StepFn:
    """Step function of a state predictor trained on ``(s_{t+1} - s_t) / scale``.

    The model reads ``[s_t, a_t]`` per agent and predicts the scaled change of state.
    """

    def step(state: Tensor, action: Tensor, hidden: Any) -> tuple[Tensor, Any]:
        out, hidden = predictor(torch.cat([state, action], dim=-1), hidden)
        return state + out * scale, hidden

    return step


@torch.no_grad()
def embedding_statistics(predictor: Predictor, x: Tensor) -> tuple[Tensor, Tensor]:
    """Per-dimension mean and standard deviation of a recurrent model's hidden node state.

    The hidden graph is carried from zeros at the first step of each episode through all its
    steps, as the control layer carries it (:class:`~marl_gn.modules.GNEmbedding`), with the
    true inputs at every step; the statistics pool every episode, step and agent:

    .. math::
        \\mu_k = \\operatorname{mean}_{e, t, i} h^t_{e, i, k}, \\qquad
        \\sigma_k = \\big(\\operatorname{mean}_{e, t, i} (h^t_{e, i, k} - \\mu_k)^2\\big)^{1/2}

    Args:
        predictor (Predictor): A recurrent (``gn``) predictor.
        x (Tensor): Its inputs over whole episodes, ``[E, T, N, in_features]``.

    Returns:
        (Tensor, Tensor): ``mean`` and ``std`` (population, no correction), each ``[H]``.

    Example:
        >>> p = Predictor("gn", model_kwargs("gn", num_agents=3, in_features=9, out_features=4))
        >>> mean, std = embedding_statistics(p, torch.randn(2, 5, 3, 9))
        >>> mean.shape, std.shape
        (torch.Size([8]), torch.Size([8]))
    """
    if not predictor.recurrent:
        raise ValueError(f"embedding_statistics: the {predictor.name!r} model has no hidden graph")
    hidden, seen = None, []
    for t in range(x.shape[1]):
        _, hidden = predictor(x[:, t], hidden)
        seen.append(hidden)
    h = torch.stack(seen, dim=1).reshape(-1, seen[0].shape[-1])
    std, mean = torch.std_mean(h, dim=0, correction=0)
    return mean, std
