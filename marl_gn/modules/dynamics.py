"""Next-state models of the agents' dynamics: the graph models behind one interface.

:class:`Predictor` gives the graph layer's models (``gn``, the recurrent GN module of Fig. 2;
``in``, the Interaction Network; ``mlp``, the MLP baseline) one interface, ``out, hidden =
predictor(x, hidden)``. :class:`DynamicsModel` makes one a next-state model on ``[node_state,
action]`` per agent, trained on the scaled change of state: ``marl-gn predict`` trains them
offline (:mod:`marl_gn.prediction`), the control layer's value expansion online
(:mod:`marl_gn.control.expansion`). Both learning layers sit above this one.

Example:
    >>> model = DynamicsModel.new("in", num_agents=3, action_dim=5)
    >>> state, action = torch.zeros(2, 3, 4), torch.zeros(2, 3, 5)
    >>> model(state, action).shape
    torch.Size([2, 3, 4])
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from marl_gn import keys
from marl_gn.errors import FileFormatError
from marl_gn.graph import edge_features, fully_connected
from marl_gn.graph.checkpoint import GRAPH_MODELS, build_model, load_predictor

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


class DynamicsModel(nn.Module):
    """A next-state model: :math:`\\hat s_{t+1} = s_t + \\sigma \\odot f([s_t, a_t])`.

    ``f`` is a :class:`Predictor` on every agent's node state and action, trained to predict the
    change of state divided by ``scale`` :math:`\\sigma` (per state dimension), as
    ``marl-gn predict`` trains a state predictor (its ``one_step`` loss). A new model takes
    ``scale`` from the first batch it trains on (:meth:`loss`: the standard deviation of the
    changes, as ``marl-gn predict`` from its data); a loaded one keeps its checkpoint's. The
    model is Markov: the recurrent ``gn`` model reads a zero hidden graph at every step, in
    training and in rollouts alike (replayed transitions do not carry the model's own hidden
    graph, and MPE's next state follows from the node states and actions).

    Args:
        predictor (Predictor): The model ``f``, ``in_features = 4 + act``, ``out_features = 4``.
        scale (Tensor | None): ``[4]``; ``None``: set by the first :meth:`loss`.

    Shapes:
        - state: ``[*B, A, 4]``; action: ``[*B, A, act]``; output: ``[*B, A, 4]``
    """

    def __init__(self, predictor: Predictor, scale: Tensor | None = None) -> None:
        super().__init__()
        if predictor.kwargs.get("out_features") != keys.NODE_STATE_DIM:
            raise ValueError(
                f"a dynamics model predicts the {keys.NODE_STATE_DIM} numbers of a node state; "
                f"this {predictor.name!r} model gives {predictor.kwargs.get('out_features')}"
            )
        self.predictor = predictor
        known = scale is not None
        scale = torch.ones(keys.NODE_STATE_DIM) if scale is None else torch.as_tensor(scale)
        self.register_buffer("scale", scale.detach().clone().float().reshape(-1))
        self.register_buffer("scale_known", torch.tensor(known))

    @classmethod
    def new(
        cls,
        name: str,
        *,
        num_agents: int,
        action_dim: int,
        hidden_size: int = 8,
        num_layers: int = 2,
        message_passing_steps: int = 1,
        edge_features: bool = False,
    ) -> DynamicsModel:
        """A new, untrained model ``name`` (``gn``, ``in``, ``mlp``) of :func:`model_kwargs`."""
        kwargs = model_kwargs(
            name,
            num_agents=num_agents,
            in_features=keys.NODE_STATE_DIM + action_dim,
            out_features=keys.NODE_STATE_DIM,
            hidden_size=hidden_size,
            num_layers=num_layers,
            message_passing_steps=message_passing_steps,
            edge_features=edge_features,
        )
        return cls(Predictor(name, kwargs))

    @classmethod
    def from_checkpoint(
        cls, path: str | Path, map_location: str | torch.device = "cpu"
    ) -> tuple[DynamicsModel, dict[str, Any]]:
        """The state predictor of a ``marl-gn predict`` checkpoint (``predictor.pt``), with its
        ``scale``; returns the model and the checkpoint's ``model_name``, ``model_kwargs`` and
        ``meta``.

        Raises:
            MissingFileError: No file at ``path``.
            FileFormatError: Not a predictor checkpoint, or one of an action predictor.
        """
        net, info = load_predictor(path, map_location)
        meta = info["meta"]
        if meta.get("target", "state") != "state" or "scale" not in meta:
            raise FileFormatError(
                path,
                f"holds a predictor of {meta.get('target', 'unknown')!r} without a state scale, "
                "not a next-state model (a predict recipe with predict.target: state writes one)",
            )
        predictor = Predictor(info["model_name"], info["model_kwargs"])
        predictor.net.load_state_dict(net.state_dict())
        return cls(predictor, torch.tensor(meta["scale"])), info

    @property
    def name(self) -> str:
        """The model's name: ``gn``, ``in`` or ``mlp``."""
        return self.predictor.name

    def forward(self, state: Tensor, action: Tensor) -> Tensor:
        out, _ = self.predictor(torch.cat([state, action], dim=-1))
        return state + out * self.scale

    def loss(self, state: Tensor, action: Tensor, next_state: Tensor) -> Tensor:
        """Mean squared error of the predicted change in units of ``scale`` (from a zero hidden
        graph); sets ``scale`` first if it is not known yet."""
        change = next_state - state
        if not bool(self.scale_known):
            flat = change.detach().reshape(-1, change.shape[-1])
            self.scale.copy_(flat.std(dim=0).clamp_min(1e-6))
            self.scale_known.fill_(True)
        out, _ = self.predictor(torch.cat([state, action], dim=-1))
        return (out - change / self.scale).square().mean()
