"""The agents' graph of the GN embedding, built from their positions at every step.

Example:
    >>> import torch
    >>> x = torch.tensor([[[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 5.0, 0.0]]])
    >>> agent_edges(x, "knn", k=1)["edge_index"]
    tensor([[[1, 0, 1],
             [0, 1, 2]]])
    >>> agent_edges(x, "full")  # the GN module's cached fully connected graph
    {}
"""

from __future__ import annotations

import torch

from marl_gn import keys
from marl_gn.graph import (
    edge_features,
    flat_edge_features,
    fully_connected,
    knn_graph,
    radius_graph,
)

EMBEDDING_GRAPHS = ("full", "knn", "radius")
"""The agents' graph: every ordered pair, each agent's ``k`` nearest agents, or the agents within
``radius``."""
EDGE_FEATURES = 3
"""Numbers per edge with ``edge_features``: the sender's (x, y) relative to the receiver, the
distance."""


def agent_edges(
    x: torch.Tensor,
    graph: str,
    *,
    k: int | None = None,
    radius: float | None = None,
    features: bool = False,
) -> dict:
    """The keyword arguments of a :class:`~marl_gn.graph.GNModule` call that give it the
    agents' graph of node inputs ``x`` (node states first: positions in columns 2-3).

    Args:
        x (Tensor): Node inputs ``[*B, N, F]``.
        graph (str): One of :data:`EMBEDDING_GRAPHS`.
        k (int | None): Neighbours of ``"knn"``.
        radius (float | None): Reach of ``"radius"``.
        features (bool, default False): Add ``edge_attr`` (:data:`EDGE_FEATURES` numbers).

    Returns:
        dict: ``{}`` for the full graph without features (the module's cached graph); else
        ``edge_index`` (local ``[*B, 2, E]``, or flat with ``flat_edges=True`` for a radius graph)
        and ``edge_attr`` with ``features``.
    """
    if graph == "full" and not features:
        return {}
    pos = x[..., keys.POS_SLICE]
    if graph == "radius":  # a flat index: the edge count differs between worlds
        edge_index = radius_graph(pos, radius)
        edges = {"edge_index": edge_index, "flat_edges": True}
        if features:
            edges["edge_attr"] = flat_edge_features(pos, edge_index)
        return edges
    edge_index = (
        knn_graph(pos, k) if graph == "knn" else fully_connected(x.size(-2), device=x.device)
    )
    edges = {"edge_index": edge_index}
    if features:
        edges["edge_attr"] = edge_features(pos, edge_index)
    return edges
