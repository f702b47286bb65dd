"""Directed edge sets over the N agents of each graph.

Every edge index follows the PyTorch Geometric convention: row 0 holds the senders ``s_k``, row 1
the receivers ``r_k``, and a message flows from ``s_k`` to ``r_k`` (``flow="source_to_target"``).

Two layouts appear in this package:

* **local** ``[2, E]`` or ``[*B, 2, E]``: node ids in ``[0, N)`` of one graph. A ``[2, E]`` index is
  shared by every graph of a batch; a ``[*B, 2, E]`` index gives each graph its own ``E`` edges.
  :func:`fully_connected` and :func:`knn_graph` return this layout, which the dense models accept.
* **flat** ``[2, E_total]``: node ids in ``[0, prod(B) * N)`` of a flat PyG batch (graph ``g`` owns
  nodes ``g * N ... g * N + N - 1``). :func:`radius_graph` returns this layout, since its graphs
  have different edge counts; use it with :meth:`marl_gn.graph.GNBlock.forward_flat`.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["edge_features", "flat_edge_features", "fully_connected", "knn_graph", "radius_graph"]


def fully_connected(
    num_nodes: int, *, self_loops: bool = False, device: torch.device | str | None = None
) -> Tensor:
    r"""Edges between every ordered pair of distinct nodes (the paper's agent graph).

    .. math::
        \mathcal{E} = \{(s, r) : 0 \le s, r < N,\ s \neq r\}, \qquad |\mathcal{E}| = N(N-1)

    Edges are sorted by receiver, then sender.

    Args:
        num_nodes (int): Number of nodes ``N`` (at least 1).
        self_loops (bool, optional): Also add the ``N`` edges ``(i, i)``. (default: ``False``)
        device (torch.device or str, optional): Device of the result. (default: CPU)

    Returns:
        LongTensor: The edge index, row 0 senders and row 1 receivers.

    Example:
        >>> fully_connected(3)
        tensor([[1, 2, 0, 2, 0, 1],
                [0, 0, 1, 1, 2, 2]])

    Shapes:
        - **output:** ``[2, N * (N - 1)]`` (``[2, N * N]`` with ``self_loops=True``)
    """
    if not isinstance(num_nodes, int) or num_nodes < 1:
        raise ValueError(f"fully_connected: num_nodes must be a positive int, got {num_nodes!r}")
    node = torch.arange(num_nodes, device=device)
    senders = node.repeat(num_nodes)
    receivers = node.repeat_interleave(num_nodes)
    if not self_loops:
        keep = senders != receivers
        senders, receivers = senders[keep], receivers[keep]
    return torch.stack([senders, receivers])


def _check_positions(pos: Tensor, caller: str) -> None:
    if pos.dim() < 2 or not pos.is_floating_point():
        raise ValueError(
            f"{caller}: pos must be a floating tensor of shape [*B, N, D], got "
            f"{tuple(pos.shape)} ({pos.dtype})"
        )


def _pairwise_distances(pos: Tensor, loop: bool) -> Tensor:
    """``[*B, N, N]`` distances, receiver on dim -2 and sender on dim -1; ``inf`` on the diagonal
    unless ``loop``."""
    diff = pos.unsqueeze(-3) - pos.unsqueeze(-2)  # [*B, receiver, sender, D]
    dist = diff.norm(dim=-1)
    if not loop:
        eye = torch.eye(pos.size(-2), dtype=torch.bool, device=pos.device)
        dist = dist.masked_fill(eye, float("inf"))
    return dist


def knn_graph(pos: Tensor, k: int, *, loop: bool = False) -> Tensor:
    r"""Each node receives from its ``k`` nearest nodes (Euclidean distance on ``pos``).

    .. math::
        \mathcal{E} = \{(s, r) : s \in \mathrm{kNN}_k(r)\}, \qquad |\mathcal{E}| = N k

    Edges are sorted by receiver, then by distance. Ties are broken arbitrarily.

    Args:
        pos (Tensor): Node positions.
        k (int): Number of neighbours per receiver, ``1 <= k <= N - 1`` (``N`` with ``loop``).
        loop (bool, optional): Let a node be its own neighbour. (default: ``False``)

    Returns:
        LongTensor: A local edge index per graph (node ids in ``[0, N)``).

    Example:
        >>> pos = torch.tensor([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
        >>> knn_graph(pos, k=1)
        tensor([[1, 0, 1],
                [0, 1, 2]])

    Shapes:
        - **pos:** ``[*B, N, D]``
        - **output:** ``[*B, 2, N * k]``
    """
    _check_positions(pos, "knn_graph")
    num_nodes = pos.size(-2)
    max_k = num_nodes if loop else num_nodes - 1
    if not isinstance(k, int) or not 1 <= k <= max_k:
        raise ValueError(
            f"knn_graph: k must be an int in [1, {max_k}] for N={num_nodes}, got {k!r}"
        )
    dist = _pairwise_distances(pos.detach(), loop)
    senders = dist.topk(k, dim=-1, largest=False).indices  # [*B, N, k]
    receivers = torch.arange(num_nodes, device=pos.device).view(-1, 1).expand_as(senders)
    return torch.stack([senders.flatten(-2), receivers.flatten(-2)], dim=-2)


def radius_graph(pos: Tensor, r: float, *, loop: bool = False) -> Tensor:
    r"""Each node receives from every node within distance ``r`` of it, in every graph of a batch.

    .. math::
        \mathcal{E} = \{(s, r_k) : \lVert p_s - p_{r_k} \rVert \le r\}

    Graphs get different edge counts, so the result uses the **flat** layout of a PyG batch:
    graph ``g`` (in row-major order over ``B``) owns node ids ``g * N ... g * N + N - 1``. Edges
    are sorted by receiver, then sender.

    Args:
        pos (Tensor): Node positions.
        r (float): Radius (inclusive), positive.
        loop (bool, optional): Add the edges ``(i, i)``. (default: ``False``)

    Returns:
        LongTensor: A flat edge index over ``prod(B) * N`` nodes.

    Example:
        >>> pos = torch.tensor([[[0.0], [1.0], [5.0]], [[0.0], [4.0], [5.0]]])
        >>> radius_graph(pos, r=1.5)
        tensor([[1, 0, 5, 4],
                [0, 1, 4, 5]])

    Shapes:
        - **pos:** ``[*B, N, D]``
        - **output:** ``[2, E_total]``
    """
    _check_positions(pos, "radius_graph")
    if not r > 0:
        raise ValueError(f"radius_graph: r must be positive, got {r!r}")
    num_nodes = pos.size(-2)
    dist = _pairwise_distances(pos.detach().reshape(-1, num_nodes, pos.size(-1)), loop)
    graph, receivers, senders = (dist <= r).nonzero(as_tuple=True)
    offset = graph * num_nodes
    return torch.stack([senders + offset, receivers + offset])


def flat_edge_features(pos: Tensor, edge_index: Tensor) -> Tensor:
    r""":func:`edge_features` for a flat edge index over the ``prod(B) * N`` nodes of ``pos``
    (:func:`radius_graph`).

    Example:
        >>> pos = torch.tensor([[[0.0], [1.0], [5.0]], [[0.0], [4.0], [5.0]]])
        >>> flat_edge_features(pos, radius_graph(pos, r=1.5))
        tensor([[ 1.,  1.],
                [-1.,  1.],
                [ 1.,  1.],
                [-1.,  1.]])

    Shapes:
        - **pos:** ``[*B, N, D]``; **edge_index:** ``[2, E_total]``
        - **output:** ``[E_total, D + 1]``
    """
    _check_positions(pos, "flat_edge_features")
    flat = pos.reshape(-1, pos.size(-1))
    rel = flat[edge_index[0]] - flat[edge_index[1]]
    return torch.cat([rel, rel.norm(dim=-1, keepdim=True)], dim=-1)


def edge_features(pos: Tensor, edge_index: Tensor) -> Tensor:
    r"""Edge attributes from node positions: sender relative to receiver, and distance.

    .. math::
        e_k = \left(p_{s_k} - p_{r_k},\ \lVert p_{s_k} - p_{r_k} \rVert\right)

    Differentiable with respect to ``pos``.

    Args:
        pos (Tensor): Node positions.
        edge_index (LongTensor): A local edge index, shared (``[2, E]``) or per graph
            (``[*B, 2, E]``).

    Returns:
        Tensor: Edge attributes ordered like ``edge_index``, the ``edge_attr`` of a dense model.

    Example:
        >>> pos = torch.tensor([[0.0, 0.0], [3.0, 4.0]])
        >>> edge_features(pos, fully_connected(2))
        tensor([[ 3.,  4.,  5.],
                [-3., -4.,  5.]])

    Shapes:
        - **pos:** ``[*B, N, D]``
        - **edge_index:** ``[2, E]`` or ``[*B, 2, E]``
        - **output:** ``[*B, E, D + 1]``
    """
    _check_positions(pos, "edge_features")
    batch_shape = pos.shape[:-2]
    if edge_index.dim() == 2:
        edge_index = edge_index.expand(*batch_shape, *edge_index.shape)
    if edge_index.shape[:-2] != batch_shape or edge_index.size(-2) != 2:
        raise ValueError(
            f"edge_features: edge_index must be [2, E] or [*B, 2, E] with B={tuple(batch_shape)}, "
            f"got {tuple(edge_index.shape)}"
        )
    dim = pos.size(-1)
    senders = edge_index[..., 0, :].unsqueeze(-1).expand(*batch_shape, -1, dim)
    receivers = edge_index[..., 1, :].unsqueeze(-1).expand(*batch_shape, -1, dim)
    rel = pos.gather(-2, senders) - pos.gather(-2, receivers)
    return torch.cat([rel, rel.norm(dim=-1, keepdim=True)], dim=-1)
