"""Dense per-agent tensors ``[*B, N, F]`` <-> a flat PyG batch ``(x, edge_index, batch)``.

The models of this package take dense tensors with any leading batch shape ``B``; message passing
runs on the flat batch of ``G = prod(B)`` graphs with ``N`` nodes each. Graph ``g`` (row-major over
``B``) owns the nodes ``g * N ... g * N + N - 1``, so the node features flatten by a reshape and the
edge index is the per-graph index tiled with offsets ``g * N``. The tiled index of the default fully
connected graph is cached per ``(N, G, device)``; no list of ``Data`` objects is ever built.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import torch
from torch import Tensor

from marl_gn.graph.topology import fully_connected

__all__ = ["FlatGraph", "batch_edge_index", "flatten_dense", "flatten_graph", "to_dense", "to_flat"]


@lru_cache(maxsize=64)
def _cached_fully_connected(
    num_nodes: int, num_graphs: int, device: torch.device
) -> tuple[Tensor, Tensor, Tensor]:
    # Built outside inference mode: an inference tensor cannot be saved for a later backward pass.
    with torch.inference_mode(False), torch.no_grad():
        edge_index = _tile(fully_connected(num_nodes, device=device), num_nodes, num_graphs)
        batch = torch.arange(num_graphs, device=device).repeat_interleave(num_nodes)
        ptr = torch.arange(num_graphs * num_nodes + 1, device=device).mul_(num_nodes - 1)
    return edge_index, batch, ptr


def _tile(edge_index: Tensor, num_nodes: int, num_graphs: int) -> Tensor:
    offset = torch.arange(num_graphs, device=edge_index.device).mul_(num_nodes).view(-1, 1, 1)
    return (edge_index.unsqueeze(0) + offset).transpose(0, 1).reshape(2, -1)


def batch_edge_index(
    edge_index: Tensor | None,
    num_nodes: int,
    batch_shape: Sequence[int],
    *,
    device: torch.device | str | None = None,
) -> Tensor:
    r"""Tile a local edge index over ``G = prod(B)`` graphs of ``N`` nodes.

    .. math::
        \mathrm{edge\_index}_{\mathrm{flat}}[:, gE + k] = \mathrm{edge\_index}_g[:, k] + gN

    Args:
        edge_index (LongTensor, optional): Local edges shared by every graph (``[2, E]``), or one
            set per graph (``[*B, 2, E]``). ``None`` means :func:`fully_connected` (cached).
        num_nodes (int): Nodes per graph ``N``.
        batch_shape (Sequence[int]): Leading batch shape ``B`` (``()`` for one graph).
        device (torch.device or str, optional): Device of the cached fully connected index when
            ``edge_index`` is ``None``. (default: CPU)

    Returns:
        LongTensor: The flat edge index, graph-major. Do not modify it in place: it may be cached.

    Example:
        >>> batch_edge_index(torch.tensor([[0], [1]]), num_nodes=2, batch_shape=(3,))
        tensor([[0, 2, 4],
                [1, 3, 5]])

    Shapes:
        - **edge_index:** ``[2, E]`` or ``[*B, 2, E]``
        - **output:** ``[2, G * E]``
    """
    batch_shape = tuple(batch_shape)
    num_graphs = math.prod(batch_shape)
    if edge_index is None:
        return _cached_fully_connected(num_nodes, num_graphs, torch.device(device or "cpu"))[0]
    _check_edge_index(edge_index, num_nodes, batch_shape)
    if edge_index.dim() == 2:
        return _tile(edge_index, num_nodes, num_graphs)
    offset = torch.arange(num_graphs, device=edge_index.device).mul_(num_nodes).view(-1, 1, 1)
    per_graph = edge_index.reshape(num_graphs, 2, -1) + offset
    return per_graph.transpose(0, 1).reshape(2, -1)


def _check_edge_index(edge_index: Tensor, num_nodes: int, batch_shape: tuple[int, ...]) -> None:
    if edge_index.dtype != torch.long:
        raise ValueError(f"edge_index must be a LongTensor, got {edge_index.dtype}")
    if edge_index.dim() < 2 or edge_index.size(-2) != 2:
        raise ValueError(f"edge_index must be [2, E] or [*B, 2, E], got {tuple(edge_index.shape)}")
    if edge_index.dim() > 2 and tuple(edge_index.shape[:-2]) != batch_shape:
        raise ValueError(
            f"edge_index of shape {tuple(edge_index.shape)} must be [2, E] or [*B, 2, E] with "
            f"B={batch_shape} (the leading shape of x)"
        )
    if edge_index.numel() and not torch.compiler.is_compiling():
        low, high = int(edge_index.min()), int(edge_index.max())
        if low < 0 or high >= num_nodes:
            raise ValueError(
                f"edge_index holds local node ids in [0, {num_nodes}) (N={num_nodes}), got ids "
                f"in [{low}, {high}]; a flat batch index goes to GNBlock.forward_flat instead"
            )


def to_flat(x: Tensor, edge_index: Tensor | None = None) -> tuple[Tensor, Tensor, Tensor]:
    r"""Dense node features of ``G = prod(B)`` graphs to one flat PyG batch.

    .. math::
        x_{\mathrm{flat}}[gN + i] = x[g, i], \qquad \mathrm{batch}[gN + i] = g

    Args:
        x (Tensor): Dense node features.
        edge_index (LongTensor, optional): Local edges, see :func:`batch_edge_index`. (default:
            ``None``, the fully connected graph)

    Returns:
        (Tensor, LongTensor, LongTensor): ``(x, edge_index, batch)`` of the flat batch. ``x`` is a
        view of the input where possible.

    Example:
        >>> x = torch.arange(12.0).view(2, 3, 2)  # 2 graphs, 3 nodes, 2 features
        >>> flat, edge_index, batch = to_flat(x)
        >>> flat.shape, edge_index.shape, batch.tolist()
        (torch.Size([6, 2]), torch.Size([2, 12]), [0, 0, 0, 1, 1, 1])
        >>> torch.equal(to_dense(flat, batch_shape=(2,), num_nodes=3), x)
        True

    Shapes:
        - **x:** ``[*B, N, F]``
        - **edge_index:** ``[2, E]`` or ``[*B, 2, E]``
        - **output:** ``([G * N, F], [2, G * E], [G * N])``
    """
    flat, edge_index, batch, _ = flatten_graph(x, edge_index)
    return flat, edge_index, batch


def flatten_graph(
    x: Tensor, edge_index: Tensor | None = None
) -> tuple[Tensor, Tensor, Tensor, Tensor | None]:
    """:func:`to_flat`, plus the CSR pointer ``ptr`` of the receivers when edges are sorted by
    receiver in every graph (``None`` otherwise): the incoming edges of flat node ``i`` are
    ``ptr[i]:ptr[i + 1]``, which lets the aggregation use a segment reduction instead of a scatter.

    The cached fully connected graph costs nothing here; a given ``edge_index`` is checked for
    sortedness (one pass over its receivers).

    Example:
        >>> flat, edge_index, batch, ptr = flatten_graph(torch.zeros(2, 3, 1))
        >>> ptr.tolist()  # every node receives N - 1 = 2 edges
        [0, 2, 4, 6, 8, 10, 12]

    Shapes:
        - **x:** ``[*B, N, F]``
        - **edge_index:** ``[2, E]`` or ``[*B, 2, E]``
        - **output:** ``([G * N, F], [2, G * E], [G * N], [G * N + 1] or None)``
    """
    if x.dim() < 2:
        raise ValueError(f"x must be dense node features [*B, N, F], got shape {tuple(x.shape)}")
    batch_shape, num_nodes = tuple(x.shape[:-2]), x.size(-2)
    num_graphs = math.prod(batch_shape)
    flat = x.reshape(num_graphs * num_nodes, x.size(-1))
    cached = _cached_fully_connected(num_nodes, num_graphs, x.device)
    if edge_index is None:
        return flat, *cached
    edge_index = edge_index.to(x.device)
    flat_edge_index = batch_edge_index(edge_index, num_nodes, batch_shape)
    receivers = edge_index[..., 1, :]
    ptr = None
    if not torch.compiler.is_compiling() and bool(
        (receivers[..., 1:] >= receivers[..., :-1]).all()
    ):
        counts = torch.bincount(flat_edge_index[1], minlength=flat.size(0))
        ptr = torch.cat([counts.new_zeros(1), counts.cumsum(0)])
    return flat, flat_edge_index, cached[1], ptr


def to_dense(x: Tensor, batch_shape: Sequence[int], num_nodes: int) -> Tensor:
    r"""Flat node features back to dense ``[*B, N, F]``; the exact inverse of :func:`to_flat`.

    .. math::
        x[g, i] = x_{\mathrm{flat}}[gN + i]

    Args:
        x (Tensor): Flat node features of ``G = prod(B)`` graphs with ``N`` nodes each.
        batch_shape (Sequence[int]): Leading batch shape ``B``.
        num_nodes (int): Nodes per graph ``N``.

    Returns:
        Tensor: Dense node features (a view of the input where possible).

    Example:
        >>> to_dense(torch.arange(4.0).view(4, 1), batch_shape=(2,), num_nodes=2).squeeze(-1)
        tensor([[0., 1.],
                [2., 3.]])

    Shapes:
        - **x:** ``[G * N, F]``
        - **output:** ``[*B, N, F]``
    """
    batch_shape = tuple(batch_shape)
    expected = math.prod(batch_shape) * num_nodes
    if x.dim() != 2 or x.size(0) != expected:
        raise ValueError(
            f"to_dense: x must be [prod(batch_shape) * num_nodes, F] = [{expected}, F] for "
            f"batch_shape={batch_shape}, num_nodes={num_nodes}; got {tuple(x.shape)}"
        )
    return x.reshape(*batch_shape, num_nodes, x.size(-1))


@dataclass(frozen=True)
class FlatGraph:
    """Dense graphs ``[*B, N, ...]`` as one flat PyG batch, and the way back to dense.

    Made by :func:`flatten_dense`; the models of this package run their ``forward_flat`` on its
    fields and return :meth:`nodes` and :meth:`globals` of the results.

    Attributes:
        x (Tensor): Node features ``[G * N, F]``.
        edge_index (LongTensor): Edges of the flat batch ``[2, G * E]``.
        batch (LongTensor): Graph of each node ``[G * N]``.
        ptr (LongTensor | None): CSR pointer of the receivers (see :func:`flatten_graph`).
        edge_attr (Tensor | None): Edge features ``[G * E, F_e]``, ordered like ``edge_index``.
        u (Tensor | None): Global features ``[G, F_u]``.
        batch_shape (tuple of int): The leading batch shape ``B``.
        num_nodes (int): Nodes per graph ``N``.
    """

    x: Tensor
    edge_index: Tensor
    batch: Tensor
    ptr: Tensor | None
    edge_attr: Tensor | None
    u: Tensor | None
    batch_shape: tuple[int, ...]
    num_nodes: int

    @property
    def num_graphs(self) -> int:
        """``G = prod(B)``."""
        return math.prod(self.batch_shape)

    def nodes(self, x: Tensor) -> Tensor:
        """Flat node values ``[G * N, F]`` back to dense ``[*B, N, F]`` (:func:`to_dense`)."""
        return to_dense(x, self.batch_shape, self.num_nodes)

    def globals(self, u: Tensor) -> Tensor:
        """Flat global values ``[G, F]`` back to ``[*B, F]``."""
        return u.reshape(*self.batch_shape, u.size(-1))


def flatten_dense(
    x: Tensor,
    edge_index: Tensor | None = None,
    edge_attr: Tensor | None = None,
    u: Tensor | None = None,
    *,
    flat_edges: bool = False,
    owner: str = "flatten_dense",
) -> FlatGraph:
    """The one dense -> flat adapter of the models: node, edge and global features checked and
    flattened together.

    Args:
        x (Tensor): Dense node features ``[*B, N, F]``.
        edge_index (LongTensor, optional): Local edges (:func:`batch_edge_index`); default the
            fully connected graph.
        edge_attr (Tensor, optional): Edge features ``[*B, E, F_e]``, ordered like ``edge_index``.
        u (Tensor, optional): Global features ``[*B, F_u]``.
        flat_edges (bool, default False): ``edge_index`` is already a flat index over the
            ``prod(B) * N`` nodes (:func:`~marl_gn.graph.radius_graph`: a different edge count
            per graph), and ``edge_attr`` is ``[E_total, F_e]``.
        owner (str): The model named in error messages.

    Raises:
        ValueError: A tensor whose shape does not fit ``x``'s batch shape or the edge count.

    Example:
        >>> g = flatten_dense(torch.zeros(4, 3, 2), u=torch.zeros(4, 5))
        >>> g.x.shape, g.edge_index.shape, g.u.shape, g.num_graphs
        (torch.Size([12, 2]), torch.Size([2, 24]), torch.Size([4, 5]), 4)
        >>> g.nodes(g.x).shape, g.globals(g.u).shape
        (torch.Size([4, 3, 2]), torch.Size([4, 5]))

    Shapes:
        - **x:** ``[*B, N, F]``; **edge_attr:** ``[*B, E, F_e]``; **u:** ``[*B, F_u]``
    """
    if x.dim() < 2:
        raise ValueError(f"{owner}: x must be [*B, N, F], got {tuple(x.shape)}")
    batch_shape, num_nodes = tuple(x.shape[:-2]), x.size(-2)
    num_graphs = math.prod(batch_shape)
    if flat_edges:
        return _flatten_with_flat_edges(x, edge_index, edge_attr, u, owner)
    flat_x, flat_edge_index, batch, ptr = flatten_graph(x, edge_index)
    num_edges = flat_edge_index.size(1) // max(num_graphs, 1)
    if edge_attr is not None:
        if tuple(edge_attr.shape[:-1]) != (*batch_shape, num_edges):
            raise ValueError(
                f"{owner}: edge_attr must be [*B, E, edge_in_features] with "
                f"[*B, E] = [{', '.join(map(str, (*batch_shape, num_edges)))}] (ordered like "
                f"edge_index), got {tuple(edge_attr.shape)}"
            )
        edge_attr = edge_attr.reshape(-1, edge_attr.size(-1))
    if u is not None:
        if tuple(u.shape[:-1]) != batch_shape:
            raise ValueError(
                f"{owner}: u must be [*B, global_in_features] with B={batch_shape}, "
                f"got {tuple(u.shape)}"
            )
        u = u.reshape(num_graphs, u.size(-1))
    return FlatGraph(flat_x, flat_edge_index, batch, ptr, edge_attr, u, batch_shape, num_nodes)


def _flatten_with_flat_edges(
    x: Tensor, edge_index: Tensor, edge_attr: Tensor | None, u: Tensor | None, owner: str
) -> FlatGraph:
    """:func:`flatten_dense` for an edge index that is flat already (``flat_edges=True``)."""
    batch_shape, num_nodes = tuple(x.shape[:-2]), x.size(-2)
    num_graphs = math.prod(batch_shape)
    total = num_graphs * num_nodes
    if edge_index is None or edge_index.dim() != 2 or edge_index.size(0) != 2:
        shape = None if edge_index is None else tuple(edge_index.shape)
        raise ValueError(f"{owner}: flat_edges needs a flat edge_index [2, E_total], got {shape}")
    if edge_index.numel() and not torch.compiler.is_compiling():
        low, high = int(edge_index.min()), int(edge_index.max())
        if low < 0 or high >= total:
            raise ValueError(
                f"{owner}: a flat edge_index holds node ids in [0, {total}), got [{low}, {high}]"
            )
    if edge_attr is not None and tuple(edge_attr.shape[:-1]) != (edge_index.size(1),):
        raise ValueError(
            f"{owner}: edge_attr must be [E_total={edge_index.size(1)}, F_e] with flat edges, "
            f"got {tuple(edge_attr.shape)}"
        )
    if u is not None:
        u = u.reshape(num_graphs, u.size(-1))
    batch = _cached_fully_connected(num_nodes, num_graphs, x.device)[1]
    ptr = None
    receivers = edge_index[1]
    if not torch.compiler.is_compiling() and bool((receivers[1:] >= receivers[:-1]).all()):
        counts = torch.bincount(receivers, minlength=total)
        ptr = torch.cat([counts.new_zeros(1), counts.cumsum(0)])
    flat_x = x.reshape(total, x.size(-1))
    return FlatGraph(flat_x, edge_index, batch, ptr, edge_attr, u, batch_shape, num_nodes)
