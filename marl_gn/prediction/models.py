"""The prediction models, chosen by name: ``gn`` (GN module of Fig. 2), ``in``, ``mlp``.

:class:`Predictor` gives the three one interface, ``out, hidden = predictor(x, hidden)``: the
recurrent GN module carries its hidden graph, the Interaction Network and the MLP return
``hidden=None``. Each is a :mod:`marl_gn.graph` model over dense ``[*B, N, F]`` node features.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import Tensor, nn

from marl_gn import keys
from marl_gn.graph import edge_features, fully_connected
from marl_gn.graph.checkpoint import GRAPH_MODELS, build_model
from marl_gn.prediction.rollout import StepFn

PREDICTOR_MODELS = GRAPH_MODELS
"""The prediction models by name: the graph layer's models (one list, in ``marl_gn.graph``)."""
MODEL_NAMES = tuple(PREDICTOR_MODELS)
EDGE_FEATURES = 3  # relative position (2) and distance of sender to receiver


def model_kwargs(
    name: str,
    *,
    num_agents: int,
    in_features: int,
    out_features: int,
    hidden_size: int = 8,
    num_layers: int = 2,
    message_passing_steps: int = 1,
    aggregation: str = "sum",
    edge_features: bool = False,
) -> dict[str, Any]:
    """Constructor arguments of model ``name`` for a prediction task (plain values, storable).

    ``edge_features`` gives the graph models edge attributes ``(p_s - p_r, |p_s - p_r|)`` of size
    3, computed by :class:`Predictor` from the positions ``x[..., 2:4]`` of its input.

    Example:
        >>> model_kwargs("mlp", num_agents=3, in_features=9, out_features=4)["num_nodes"]
        3
    """
    if edge_features and name == "mlp":
        raise ValueError("edge_features: the MLP baseline has no edges")
    edges = {"edge_in_features": EDGE_FEATURES} if edge_features else {}
    mlp = {"hidden_features": hidden_size, "num_layers": num_layers}
    if name == "gn":
        return {
            "in_features": in_features,
            "out_features": out_features,
            "hidden_size": hidden_size,
            "hidden_features": hidden_size,
            "num_layers": num_layers,
            "num_steps": message_passing_steps,
            "aggr": aggregation,
            **edges,
        }
    if name == "in":
        return {"in_features": in_features, "out_features": out_features, **mlp, **edges}
    if name == "mlp":
        return {
            "num_nodes": num_agents,
            "in_features": in_features,
            "out_features": out_features,
            **mlp,
        }
    raise ValueError(f"unknown model {name!r} (allowed: {', '.join(MODEL_NAMES)})")


class Predictor(nn.Module):
    """A graph model behind the recurrent interface ``out, hidden = predictor(x, hidden)``.

    Agents are fully connected. A model built with ``edge_in_features`` gets edge attributes
    ``(p_s - p_r, |p_s - p_r|)`` from the positions ``x[..., 2:4]`` (``[vx, vy, x, y, ...]``).

    Args:
        name (str): ``gn``, ``in`` or ``mlp``.
        kwargs (mapping): constructor arguments (:func:`model_kwargs`).

    Example:
        >>> p = Predictor("in", model_kwargs("in", num_agents=3, in_features=9, out_features=4))
        >>> out, hidden = p(torch.zeros(5, 3, 9))
        >>> out.shape, hidden
        (torch.Size([5, 3, 4]), None)

    Shapes:
        - x: ``[*B, N, in_features]``; out: ``[*B, N, out_features]``
    """

    def __init__(self, name: str, kwargs: Mapping[str, Any]):
        super().__init__()
        self.name = name
        self.kwargs = dict(kwargs)
        self.net = build_model(name, self.kwargs)
        self.recurrent = name == "gn"
        self.edge_features = bool(self.kwargs.get("edge_in_features", 0))

    def forward(self, x: Tensor, hidden: Any = None) -> tuple[Tensor, Any]:
        edges = {}
        if self.edge_features:
            edge_index = fully_connected(x.shape[-2], device=x.device)
            edges["edge_attr"] = edge_features(x[..., keys.POS_SLICE], edge_index)
        if self.recurrent:
            return self.net(x, hidden, **edges)
        return self.net(x, **edges), None

    def extra_repr(self) -> str:
        return f"name={self.name!r}, recurrent={self.recurrent}"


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
