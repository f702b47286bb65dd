"""The recurrent GN module of the paper's Fig. 2 (section 4.1): encoder, GN core, decoder."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from marl_gn.graph.batching import flatten_dense
from marl_gn.graph.block import GNBlock
from marl_gn.graph.mlp import MLP, check_size

__all__ = ["GNModule"]


class GNModule(nn.Module):
    r"""Encode each agent, update a hidden graph with a GN block, decode each agent (paper Fig. 2).

    .. math::
        z_i &= \mathrm{enc}(x_i) \\
        h^{(0)}_i &= h^{t-1}_i \quad (\text{zeros at the start of an episode}) \\
        h^{(m)}_i &= \mathrm{GN}\big([z_i, h^{(m-1)}_i]\big)_i, \qquad m = 1, \dots, M \\
        h^t_i &= h^{(M)}_i, \qquad y_i = \mathrm{dec}(h^t_i)

    ``enc`` and ``dec`` are per-node :class:`~marl_gn.graph.MLP`\ s and ``GN`` is one global-free
    :class:`~marl_gn.graph.GNBlock` (Eq. 1-2, shared by the ``M = num_steps`` message-passing steps
    and by all time steps), so information travels at most ``M`` hops per call. Each step sees the
    encoding :math:`z` again, as in encode-process-decode models.

    The hidden graph :math:`h^t` is an explicit input and output, so it can be carried through a
    rollout and stored in a replay buffer. Its node states ``hidden[..., i, :]`` are the per-agent
    embedding :math:`E_i` of paper section 4.1 that the GN-MADDPG critics read.

    Args:
        in_features (int): Node state size ``F`` (paper: 4, or 9 with the action for state
            prediction).
        out_features (int): Output size per node ``F_out``.
        hidden_size (int, optional): Size ``H`` of the hidden node state :math:`h_i` (the embedding
            :math:`E_i`). (default: ``8``, the paper)
        hidden_features (int, optional): Hidden width of every MLP. (default: ``8``, the paper)
        num_layers (int, optional): Linear layers of every MLP. (default: ``2``)
        num_steps (int, optional): Message-passing steps ``M`` per call. (default: ``1``)
        edge_in_features (int, optional): Size of edge attributes given to ``forward``, ``0`` for
            none. (default: ``0``)
        aggr (str, optional): Aggregation of incoming edges, ``"sum"``, ``"mean"`` or ``"max"``.
            (default: ``"sum"``)

    Example:
        >>> import torch
        >>> model = GNModule(in_features=4, out_features=4)
        >>> x = torch.randn(25, 3, 4)  # a batch of 25 graphs of 3 agents
        >>> out, hidden = model(x)  # hidden=None: start of an episode
        >>> out, hidden = model(x, hidden)
        >>> out.shape, hidden.shape  # hidden is the embedding E, one 8-vector per agent
        (torch.Size([25, 3, 4]), torch.Size([25, 3, 8]))

    Shapes:
        - **x:** ``[*B, N, F]``
        - **hidden:** ``[*B, N, H]`` or ``None``
        - **edge_index:** ``[2, E]`` or ``[*B, 2, E]`` (local node ids), default fully connected
        - **edge_attr:** ``[*B, E, edge_in_features]``
        - **output:** ``([*B, N, F_out], [*B, N, H])``
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        *,
        hidden_size: int = 8,
        hidden_features: int = 8,
        num_layers: int = 2,
        num_steps: int = 1,
        edge_in_features: int = 0,
        aggr: str = "sum",
    ) -> None:
        super().__init__()
        for arg, value in [
            ("in_features", in_features),
            ("out_features", out_features),
            ("hidden_size", hidden_size),
            ("hidden_features", hidden_features),
            ("num_layers", num_layers),
            ("num_steps", num_steps),
        ]:
            check_size(arg, value, owner="GNModule")
        self.in_features, self.out_features = in_features, out_features
        self.hidden_size, self.num_steps = hidden_size, num_steps
        self.hidden_features = hidden_features
        mlp = {"hidden_features": hidden_features, "num_layers": num_layers}
        self.encoder = MLP(in_features, hidden_size, **mlp)
        self.core = GNBlock(
            2 * hidden_size,
            hidden_size,
            edge_in_features=edge_in_features,
            edge_out_features=hidden_size,
            aggr=aggr,
            **mlp,
        )
        self.decoder = MLP(hidden_size, out_features, **mlp)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Re-initialise the encoder, the GN core and the decoder."""
        self.encoder.reset_parameters()
        self.core.reset_parameters()
        self.decoder.reset_parameters()

    def initial_hidden(self, x: Tensor) -> Tensor:
        """The hidden graph at the start of an episode: zeros ``[*B, N, H]`` like ``x``."""
        return x.new_zeros(*x.shape[:-1], self.hidden_size)

    def forward(
        self,
        x: Tensor,
        hidden: Tensor | None = None,
        *,
        edge_index: Tensor | None = None,
        edge_attr: Tensor | None = None,
        flat_edges: bool = False,
    ) -> tuple[Tensor, Tensor]:
        """One time step: ``out, hidden = model(x, hidden)``; see the class docstring.

        ``edge_index`` is local (``[2, E]`` or ``[*B, 2, E]``, default fully connected), or with
        ``flat_edges`` a flat index over the ``prod(B) * N`` nodes (a radius graph), with
        ``edge_attr`` ``[E_total, edge_in_features]``.

        Returns:
            (Tensor, Tensor): The decoded outputs ``[*B, N, F_out]`` and the hidden graph at ``t``
            ``[*B, N, H]`` (the embedding :math:`E`), to pass back in at ``t + 1``.
        """
        if x.dim() < 2 or x.size(-1) != self.in_features:
            raise ValueError(
                f"GNModule: x must be [*B, N, in_features={self.in_features}], got {tuple(x.shape)}"
            )
        if hidden is None:
            hidden = self.initial_hidden(x)
        elif hidden.shape != (*x.shape[:-1], self.hidden_size):
            raise ValueError(
                f"GNModule: hidden must be [*B, N, hidden_size] = "
                f"{[*x.shape[:-1], self.hidden_size]} like x, got {list(hidden.shape)}"
            )
        g = flatten_dense(
            self.encoder(x), edge_index, edge_attr, flat_edges=flat_edges, owner="GNModule"
        )
        h = hidden.reshape(-1, self.hidden_size)
        for _ in range(self.num_steps):
            h, _, _ = self.core.forward_flat(
                torch.cat([g.x, h], dim=-1),
                g.edge_index,
                g.edge_attr,
                None,
                g.batch,
                g.num_graphs,
                ptr=g.ptr,
            )
        hidden = g.nodes(h)
        return self.decoder(hidden), hidden

    def extra_repr(self) -> str:
        return (
            f"in_features={self.in_features}, out_features={self.out_features}, "
            f"hidden_size={self.hidden_size}, num_steps={self.num_steps}"
        )
