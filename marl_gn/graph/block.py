"""The Graph Network block (paper Eq. 1-3) and its Interaction Network configuration."""

from __future__ import annotations

import torch
from torch import Tensor
from torch_geometric.nn import MessagePassing
from torch_geometric.utils import scatter

from marl_gn.graph.batching import flatten_dense
from marl_gn.graph.mlp import MLP, check_size

__all__ = ["AGGREGATIONS", "GNBlock", "InteractionNetwork"]

AGGREGATIONS = ("sum", "mean", "max")
"""Names of the aggregations :math:`\\rho` a block accepts."""
PER_NODE_DEGREE = 3
"""Edges per node from which :class:`GNBlock` computes the first layer of :math:`\\phi^e` per
node (the same numbers to float rounding): about N - 1 times fewer multiplications and no
edge-wide concatenation on a fully connected graph of N nodes, 2.2x faster forward and backward
at N = 10 and 2.6x at N = 30 (batch 512); at 2 edges per node (N = 3) no faster, so sparser
graphs keep the concatenation, bit for bit. The choice is made per call from the batch's edges
and nodes, so a radius graph can take either path from one batch to the next."""


def _check_aggr(name: str, value: object, owner: str) -> None:
    if value not in AGGREGATIONS:
        raise ValueError(f"{owner}: {name} must be one of {AGGREGATIONS}, got {value!r}")


class GNBlock(MessagePassing):
    r"""A Graph Network block: edge, node and global updates (paper Eq. 1-3, Battaglia et al. 2018).

    .. math::
        e'_k &= \phi^e(e_k, v_{r_k}, v_{s_k}, u) && \text{(1)} \\
        \bar{e}'_i &= \rho^{e \to v}(\{e'_k : r_k = i\}), \qquad
        v'_i = \phi^v(\bar{e}'_i, v_i, u) && \text{(2)} \\
        \bar{e}' &= \rho^{e \to u}(\{e'_k\}), \quad \bar{v}' = \rho^{v \to u}(\{v'_i\}), \qquad
        u' = \phi^u(\bar{e}', \bar{v}', u) && \text{(3)}

    Each :math:`\phi` is an :class:`~marl_gn.graph.MLP` on the concatenation of its inputs, in the
    order written. Inputs that are absent are left out of the concatenation: edge attributes
    :math:`e_k` when ``edge_in_features=0``, the global :math:`u` when ``global_in_features=0``.
    The global update (3) exists only when ``global_out_features > 0``. :math:`\rho^{e \to v}` is
    ``aggr``; :math:`\rho^{e \to u}` and :math:`\rho^{v \to u}` are ``global_aggr``; a node
    without incoming edges aggregates to zeros.

    The defaults give the paper's global-free GN (globals absent, Eq. 1-2 only); with
    ``aggr="sum"`` and no globals it is an :class:`InteractionNetwork`.

    :meth:`forward` takes dense node features ``[*B, N, F]``; :meth:`forward_flat` is the same
    block on a flat PyG batch. Messages flow from ``edge_index[0]`` (senders :math:`s_k`) to
    ``edge_index[1]`` (receivers :math:`r_k`); node :math:`i` in :meth:`edge_update` is the
    receiver.

    Args:
        in_features (int): Node input size ``F`` (of :math:`v_i`).
        out_features (int): Node output size ``F_out`` (of :math:`v'_i`).
        edge_in_features (int, optional): Size of the edge attributes :math:`e_k`, ``0`` for none.
            (default: ``0``)
        edge_out_features (int, optional): Size of the updated edges :math:`e'_k`. (default:
            ``out_features``)
        global_in_features (int, optional): Size of the global :math:`u`, ``0`` for none.
            (default: ``0``)
        global_out_features (int, optional): Size of :math:`u'`, ``0`` for no global update.
            (default: ``0``)
        hidden_features (int, optional): Hidden width of each :math:`\phi`. (default: ``64``)
        num_layers (int, optional): Linear layers in each :math:`\phi`. (default: ``2``)
        aggr (str, optional): :math:`\rho^{e \to v}`, one of ``"sum"``, ``"mean"``, ``"max"``.
            (default: ``"sum"``)
        global_aggr (str, optional): :math:`\rho^{e \to u}` and :math:`\rho^{v \to u}`.
            (default: ``"sum"``)

    Example:
        >>> import torch
        >>> block = GNBlock(4, 8, global_out_features=2)
        >>> x = torch.randn(7, 3, 4)  # 7 graphs of 3 agents, fully connected by default
        >>> out, u = block(x)
        >>> out.shape, u.shape
        (torch.Size([7, 3, 8]), torch.Size([7, 2]))

    Shapes:
        - **x:** ``[*B, N, F]``
        - **edge_index:** ``[2, E]`` or ``[*B, 2, E]`` (local node ids), default fully connected
        - **edge_attr:** ``[*B, E, edge_in_features]``, ordered like ``edge_index``
        - **u:** ``[*B, global_in_features]``
        - **output:** ``[*B, N, F_out]``, and ``[*B, global_out_features]`` when
          ``global_out_features > 0``
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        *,
        edge_in_features: int = 0,
        edge_out_features: int | None = None,
        global_in_features: int = 0,
        global_out_features: int = 0,
        hidden_features: int = 64,
        num_layers: int = 2,
        aggr: str = "sum",
        global_aggr: str = "sum",
    ) -> None:
        name = self.__class__.__name__
        _check_aggr("aggr", aggr, name)
        _check_aggr("global_aggr", global_aggr, name)
        super().__init__(aggr=aggr, node_dim=0)
        edge_out_features = out_features if edge_out_features is None else edge_out_features
        for arg, value, minimum in [
            ("in_features", in_features, 1),
            ("out_features", out_features, 1),
            ("edge_in_features", edge_in_features, 0),
            ("edge_out_features", edge_out_features, 1),
            ("global_in_features", global_in_features, 0),
            ("global_out_features", global_out_features, 0),
            ("hidden_features", hidden_features, 1),
            ("num_layers", num_layers, 1),
        ]:
            check_size(arg, value, minimum=minimum, owner=name)
        self.in_features, self.out_features = in_features, out_features
        self.edge_in_features, self.edge_out_features = edge_in_features, edge_out_features
        self.global_in_features, self.global_out_features = global_in_features, global_out_features
        self.hidden_features, self.num_layers = hidden_features, num_layers
        self.global_aggr = global_aggr

        mlp = {"hidden_features": hidden_features, "num_layers": num_layers}
        u_in = global_in_features
        self.phi_e = MLP(edge_in_features + 2 * in_features + u_in, edge_out_features, **mlp)
        self.phi_v = MLP(edge_out_features + in_features + u_in, out_features, **mlp)
        self.phi_u = (
            MLP(edge_out_features + out_features + u_in, global_out_features, **mlp)
            if global_out_features > 0
            else None
        )
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Re-initialise :math:`\\phi^e`, :math:`\\phi^v` and :math:`\\phi^u`."""
        super().reset_parameters()
        for phi in (self.phi_e, self.phi_v, self.phi_u):
            if phi is not None:
                phi.reset_parameters()

    def forward(
        self,
        x: Tensor,
        edge_index: Tensor | None = None,
        edge_attr: Tensor | None = None,
        u: Tensor | None = None,
    ) -> Tensor | tuple[Tensor, Tensor]:
        """Apply the block to dense node features; see the class docstring for the maths and shapes.

        Returns:
            Tensor or (Tensor, Tensor): ``v'`` as ``[*B, N, F_out]``, and ``u'`` as
            ``[*B, global_out_features]`` when the block has a global update.
        """
        g = flatten_dense(x, edge_index, edge_attr, u, owner=self.__class__.__name__)
        out, _, u_out = self.forward_flat(
            g.x, g.edge_index, g.edge_attr, g.u, g.batch, g.num_graphs, ptr=g.ptr
        )
        return g.nodes(out) if u_out is None else (g.nodes(out), g.globals(u_out))

    def forward_flat(
        self,
        x: Tensor,
        edge_index: Tensor,
        edge_attr: Tensor | None = None,
        u: Tensor | None = None,
        batch: Tensor | None = None,
        num_graphs: int | None = None,
        *,
        ptr: Tensor | None = None,
    ) -> tuple[Tensor, Tensor, Tensor | None]:
        """Apply the block to a flat PyG batch (graphs may differ in size and edge count).

        Args:
            x (Tensor): Node features ``[num_nodes, F]``.
            edge_index (LongTensor): Flat edge index ``[2, E]`` (senders, receivers).
            edge_attr (Tensor, optional): Edge attributes ``[E, edge_in_features]``.
            u (Tensor, optional): Globals ``[num_graphs, global_in_features]``.
            batch (LongTensor, optional): Graph of each node ``[num_nodes]``, ``None`` for one
                graph.
            num_graphs (int, optional): Number of graphs. (default: ``batch.max() + 1``)
            ptr (LongTensor, optional): Receiver CSR pointer ``[num_nodes + 1]`` when
                ``edge_index`` is sorted by receiver (see :func:`~marl_gn.graph.flatten_graph`);
                the aggregation then reduces segments instead of scattering. Same result.

        Returns:
            (Tensor, Tensor, Tensor or None): ``v'`` ``[num_nodes, F_out]``, ``e'``
            ``[E, edge_out_features]`` and ``u'`` ``[num_graphs, global_out_features]`` (``None``
            without a global update).
        """
        self._check_inputs(x, edge_attr, u)
        if edge_attr is not None and edge_attr.size(0) != edge_index.size(1):
            raise ValueError(
                f"{self.__class__.__name__}: edge_attr has {edge_attr.size(0)} rows but "
                f"edge_index has {edge_index.size(1)} edges"
            )
        if batch is None:
            batch = x.new_zeros(x.size(0), dtype=torch.long)
            num_graphs = 1
        elif num_graphs is None:
            num_graphs = int(batch.max()) + 1 if batch.numel() else 0
        u_node = None if u is None else u.index_select(0, batch)
        if edge_index.size(1) >= PER_NODE_DEGREE * x.size(0):
            receiver, sender = self._node_projections(x, u_node)
            edge = self.edge_updater(
                edge_index, receiver=receiver, sender=sender, edge_attr=edge_attr, x=None, u=None
            )
        else:
            edge = self.edge_updater(
                edge_index, x=x, edge_attr=edge_attr, u=u_node, receiver=None, sender=None
            )
        num_nodes = x.size(0)
        out = self.propagate(
            edge_index, size=(num_nodes, num_nodes), x=x, e=edge, u=u_node, receiver_ptr=ptr
        )
        u_out = None
        if self.phi_u is not None:
            edge_batch = batch.index_select(0, edge_index[1])
            parts = [
                scatter(edge, edge_batch, 0, dim_size=num_graphs, reduce=self.global_aggr),
                scatter(out, batch, 0, dim_size=num_graphs, reduce=self.global_aggr),
            ]
            u_out = self.phi_u(torch.cat([*parts, u] if u is not None else parts, dim=-1))
        return out, edge, u_out

    def _node_projections(self, x: Tensor, u_node: Tensor | None) -> tuple[Tensor, Tensor]:
        """The first linear layer of :math:`\\phi^e` on the node terms, per node.

        The layer is linear in its concatenated input, so ``W [e_k, v_r, v_s, u] + b`` is
        ``W_e e_k + (W_r v_r + W_u u + b) + W_s v_s``: the receiver and sender terms are computed
        once per node (``[num_nodes, hidden]``) and gathered per edge, instead of gathering
        ``v_r`` and ``v_s`` and multiplying on every edge. The same numbers to float rounding,
        about N - 1 times fewer multiplications on a fully connected graph, and no edge-wide
        concatenation.
        """
        first = self.phi_e[0]
        e, f = self.edge_in_features, self.in_features
        weight = first.weight
        both = torch.nn.functional.linear(
            x, torch.cat([weight[:, e : e + f], weight[:, e + f : e + 2 * f]])
        )
        receiver, sender = both.split(weight.size(0), dim=-1)
        receiver = receiver + first.bias
        if u_node is not None:
            receiver = receiver + torch.nn.functional.linear(u_node, weight[:, e + 2 * f :])
        return receiver, sender

    def edge_update(
        self,
        x_i: Tensor | None,
        x_j: Tensor | None,
        edge_attr: Tensor | None,
        u_i: Tensor | None,
        receiver_i: Tensor | None,
        sender_j: Tensor | None,
    ) -> Tensor:
        """Eq. 1: :math:`e'_k = \\phi^e(e_k, v_{r_k}, v_{s_k}, u)`, ``i`` receiver, ``j`` sender.

        From the node features ``x_i``, ``x_j`` (and ``u_i``), or, on a graph with at least
        :data:`PER_NODE_DEGREE` edges per node, from the per-node terms ``receiver_i``, ``sender_j``
        of the first layer of :math:`\\phi^e` (:meth:`_node_projections`).
        """
        if receiver_i is None:
            parts = [x_i, x_j] if edge_attr is None else [edge_attr, x_i, x_j]
            if u_i is not None:
                parts.append(u_i)
            return self.phi_e(torch.cat(parts, dim=-1))
        pre = receiver_i + sender_j
        if edge_attr is not None:
            weight = self.phi_e[0].weight[:, : self.edge_in_features]
            pre = pre + torch.nn.functional.linear(edge_attr, weight)
        return self.phi_e.after_first(pre)

    def message(self, e: Tensor) -> Tensor:
        """The message along edge ``k`` is the updated edge :math:`e'_k` itself."""
        return e

    def aggregate(
        self, inputs: Tensor, index: Tensor, receiver_ptr: Tensor | None, dim_size: int | None
    ) -> Tensor:
        """:math:`\\bar{e}'_i = \\rho^{e \\to v}(\\{e'_k : r_k = i\\})`, by segments when sorted."""
        return self.aggr_module(inputs, index, ptr=receiver_ptr, dim_size=dim_size, dim=0)

    def update(self, inputs: Tensor, x: Tensor, u: Tensor | None) -> Tensor:
        """Eq. 2: :math:`v'_i = \\phi^v(\\bar{e}'_i, v_i, u)`; ``inputs`` is :math:`\\bar{e}'_i`."""
        parts = [inputs, x] if u is None else [inputs, x, u]
        return self.phi_v(torch.cat(parts, dim=-1))

    def _check_inputs(self, x: Tensor, edge_attr: Tensor | None, u: Tensor | None) -> None:
        name = self.__class__.__name__
        if x.size(-1) != self.in_features:
            raise ValueError(
                f"{name}: x has {x.size(-1)} features, expected in_features={self.in_features}"
            )
        for arg, value, size, flag in [
            ("edge_attr", edge_attr, self.edge_in_features, "edge_in_features"),
            ("u", u, self.global_in_features, "global_in_features"),
        ]:
            if size > 0 and value is None:
                raise ValueError(f"{name}: {arg} is required because {flag}={size}, but is missing")
            if size == 0 and value is not None:
                raise ValueError(f"{name}: {arg} was given but the block was built with {flag}=0")
            if value is not None and value.size(-1) != size:
                raise ValueError(
                    f"{name}: {arg} has {value.size(-1)} features, expected {flag}={size}"
                )

    def extra_repr(self) -> str:
        return (
            f"in_features={self.in_features}, out_features={self.out_features}, "
            f"edge_features=({self.edge_in_features} -> {self.edge_out_features}), "
            f"global_features=({self.global_in_features} -> {self.global_out_features}), "
            f"aggr={self.aggr!r}, global_aggr={self.global_aggr!r}, "
            f"hidden_features={self.hidden_features}, num_layers={self.num_layers}"
        )

    __repr__ = torch.nn.Module.__repr__


class InteractionNetwork(GNBlock):
    r"""Interaction Network (Battaglia et al. 2016): a :class:`GNBlock` with globals absent, sum.

    .. math::
        e'_k = \phi_R(e_k, v_{r_k}, v_{s_k}), \qquad
        v'_i = \phi_O\Big(\sum_{k : r_k = i} e'_k,\ v_i\Big)

    :math:`\phi_R` (the relation model) is ``phi_e`` and :math:`\phi_O` (the object model) is
    ``phi_v``; the code is :class:`GNBlock`'s, only the configuration is fixed.

    Args:
        in_features (int): Object (node) input size.
        out_features (int): Object output size.
        edge_in_features (int, optional): Relation attribute size, ``0`` for none. (default: ``0``)
        edge_out_features (int, optional): Effect size. (default: ``out_features``)
        hidden_features (int, optional): Hidden width of each MLP. (default: ``64``)
        num_layers (int, optional): Linear layers in each MLP. (default: ``2``)

    Example:
        >>> import torch
        >>> net = InteractionNetwork(4, 4)
        >>> net(torch.randn(3, 4)).shape  # one graph of 3 agents
        torch.Size([3, 4])

    Shapes:
        - **x:** ``[*B, N, F]``
        - **edge_index:** ``[2, E]`` or ``[*B, 2, E]``, default fully connected
        - **edge_attr:** ``[*B, E, edge_in_features]``
        - **output:** ``[*B, N, F_out]``
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        *,
        edge_in_features: int = 0,
        edge_out_features: int | None = None,
        hidden_features: int = 64,
        num_layers: int = 2,
    ) -> None:
        super().__init__(
            in_features,
            out_features,
            edge_in_features=edge_in_features,
            edge_out_features=edge_out_features,
            hidden_features=hidden_features,
            num_layers=num_layers,
            aggr="sum",
        )
