"""Per-agent MLPs of actors and critics: one network per agent, vectorized over agents.

:func:`agent_mlp` builds TorchRL's ``MLP`` (shared parameters) or ``MultiAgentMLP``, whose
per-agent case :class:`MultiAgentStackedMLP` runs as batched matrix products; :class:`WithAgentId`
appends the agent's one-hot index (``control.agent_id``).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn
from torchrl.modules import MLP, MultiAgentMLP

from marl_gn.compat import is_dropout, multiagent_mlp_check, multiagent_mlp_net


class MultiAgentStackedMLP(MultiAgentMLP):
    """TorchRL's ``MultiAgentMLP`` whose per-agent networks run as batched matrix products.

    With per-agent parameters (``share_params=False``, decentralized), ``MultiAgentMLP`` runs its
    network under ``torch.vmap``, swapping the stacked parameters into an empty network on every
    call. This subclass reads the same stacked parameters (the same ``state_dict``, the same
    initialization) and computes every layer as one ``matmul`` over the agents, ``[N, B, in] @
    [N, in, out] + b``: the same numbers bit for bit, and about 1 ms less per forward and backward
    at N = 3, batch 1024 on this machine. ``nn.LayerNorm`` with per-agent affine parameters runs
    as ``F.layer_norm`` without them, then ``* weight + bias`` per agent, as the batching rule of
    ``torch.vmap`` computes it (the same numbers and gradients bit for bit, tested). Any other
    configuration runs ``MultiAgentMLP``'s own forward: shared parameters, a centralized network,
    another ``agent_dim``, and networks with layers other than these and parameter-free
    deterministic ones (``PReLU``, dropout, a custom ``layer_class``).

    Args:
        *args, **kwargs: As ``MultiAgentMLP``.
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        # the empty network's own tensors are gone; `params` holds every layer's, by layer name
        with_params = self._with_params = {key[0] for key in self.params.keys(True, True)}
        self._stacked = (
            isinstance(multiagent_mlp_net(self), nn.Sequential)
            and not (self.share_params or self.centralized or self.agent_dim != -2)
            and all(
                _stackable(layer, name in with_params)
                for name, layer in multiagent_mlp_net(self).named_children()
            )
        )

    def forward(self, *inputs: Tensor) -> Tensor:
        if not self._stacked:
            return super().forward(*inputs)
        x = multiagent_mlp_check(self, torch.cat(inputs, -1) if len(inputs) > 1 else inputs[0])
        lead = x.shape[:-2]
        h = x.reshape(-1, *x.shape[-2:]).transpose(0, 1)  # [N, B, in]
        for name, layer in multiagent_mlp_net(self).named_children():
            if type(layer) is nn.Linear:  # as _stackable
                weight, bias = self.params[name, "weight"], self.params.get((name, "bias"), None)
                h = torch.matmul(h, weight.transpose(-1, -2))
                h = h if bias is None else h + bias.unsqueeze(-2)
            elif type(layer) is nn.LayerNorm and name in self._with_params:
                h = nn.functional.layer_norm(h, layer.normalized_shape, eps=layer.eps)
                weight, bias = self.params[name, "weight"], self.params.get((name, "bias"), None)
                h = h * weight.unsqueeze(-2)
                h = h if bias is None else h + bias.unsqueeze(-2)
            else:
                h = layer(h)
        return h.transpose(0, 1).reshape(*lead, self.n_agents, h.shape[-1])


def _stackable(layer: nn.Module, has_params: bool) -> bool:
    """A layer :class:`MultiAgentStackedMLP` computes itself (``nn.Linear``, ``nn.LayerNorm``
    over the last dimension) or applies as is to ``[N, B, F]`` (no parameters, no randomness)."""
    if type(layer) is nn.Linear:
        return True
    if type(layer) is nn.LayerNorm and len(layer.normalized_shape) == 1:
        return True
    return not has_params and not is_dropout(layer)


class WithAgentId(nn.Module):
    """``net([x_i, onehot(i)])``: a one-hot of each agent's index appended to its input.

    A network shared by the agents of a group (``share_params``) sees the same function of every
    agent's input; the index lets it act differently per agent (``control.agent_id``). The
    one-hot has ``n_agents`` numbers, so the network runs at that number of agents only.

    Args:
        net (nn.Module): The per-agent network on ``[*B, N, in + N]``.
        n_agents (int): ``N``.

    Example:
        >>> ids = WithAgentId(nn.Identity(), 3)
        >>> ids(torch.zeros(2, 3, 1))[0]
        tensor([[0., 1., 0., 0.],
                [0., 0., 1., 0.],
                [0., 0., 0., 1.]])
    """

    def __init__(self, net: nn.Module, n_agents: int) -> None:
        super().__init__()
        self.net, self.n_agents = net, n_agents

    def forward(self, *inputs: Tensor) -> Tensor:
        x = torch.cat(inputs, -1) if len(inputs) > 1 else inputs[0]
        n = self.n_agents
        if x.dim() < 2 or x.shape[-2] != n:
            raise ValueError(
                f"agent_id: the network was built with a one-hot id of {n} agents; got input "
                f"of shape {tuple(x.shape)} (agents on dimension -2)"
            )
        ids = torch.eye(n, dtype=x.dtype, device=x.device).expand(*x.shape[:-2], n, n)
        return self.net(torch.cat([x, ids], dim=-1))


def agent_mlp(
    in_features: int,
    out_features: int,
    *,
    n_agents: int,
    share_params: bool,
    centralized: bool = False,
    num_cells: int = 64,
    depth: int = 2,
    layer_norm: bool = False,
    agent_id: bool = False,
) -> nn.Module:
    """One MLP per agent on ``[*B, N, in]`` (vectorized over agents, never a Python loop).

    Shared, decentralized parameters use a plain TorchRL ``MLP`` on the last dimension, which works
    for any number of agents (a GN policy can then be evaluated at another ``N``); otherwise
    TorchRL's ``MultiAgentMLP`` (per-agent parameters stacked), whose per-agent case
    :class:`MultiAgentStackedMLP` runs as batched matrix products.

    Args:
        in_features (int): Inputs per agent.
        out_features (int): Outputs per agent.
        n_agents (int): Number of agents ``N``.
        share_params (bool): One set of weights for every agent.
        centralized (bool, default False): Each agent's net sees every agent's input.
        num_cells (int, default 64): Width of the hidden layers.
        depth (int, default 2): Number of hidden layers.
        layer_norm (bool, default False): ``nn.LayerNorm`` after every hidden ``Linear``,
            before the activation.
        agent_id (bool, default False): Append a one-hot of the agent's index
            (:class:`WithAgentId`); needs ``share_params``, where it tells agents apart.

    Returns:
        nn.Module: Maps ``[*B, N, in_features]`` to ``[*B, N, out_features]``.

    Raises:
        ValueError: ``agent_id`` without ``share_params``.
    """
    if agent_id and not share_params:
        raise ValueError("agent_id: per-agent parameters tell agents apart already")
    norm = {"norm_class": nn.LayerNorm, "norm_kwargs": {"normalized_shape": num_cells}}
    norm = norm if layer_norm else {}
    if share_params and not centralized:
        net = MLP(
            in_features=in_features + (n_agents if agent_id else 0),
            out_features=out_features,
            num_cells=num_cells,
            depth=depth,
            activation_class=nn.ReLU,
            **norm,
        )
        return WithAgentId(net, n_agents) if agent_id else net
    net = MultiAgentStackedMLP(
        n_agent_inputs=in_features + (n_agents if agent_id else 0),
        n_agent_outputs=out_features,
        n_agents=n_agents,
        centralized=centralized,
        share_params=share_params,
        num_cells=num_cells,
        depth=depth,
        activation_class=nn.ReLU,
        **norm,
    )
    return WithAgentId(net, n_agents) if agent_id else net
