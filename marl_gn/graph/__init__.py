"""Graph Networks over agents: topology, dense <-> flat batching, GN block, GN module, baselines.

Tensors in, tensors out: this package imports only torch and torch_geometric (and
:mod:`marl_gn.io` for atomic checkpoint files). Every model takes
dense per-agent features ``x: [*B, N, F]`` with any leading batch shape. See ``docs/graph.md``.
"""

from marl_gn.graph.batching import (
    FlatGraph,
    batch_edge_index,
    flatten_dense,
    flatten_graph,
    to_dense,
    to_flat,
)
from marl_gn.graph.block import AGGREGATIONS, GNBlock, InteractionNetwork
from marl_gn.graph.checkpoint import GRAPH_MODELS, load_predictor, save_predictor
from marl_gn.graph.mlp import MLP, MLPModel
from marl_gn.graph.module import GNModule
from marl_gn.graph.topology import (
    edge_features,
    flat_edge_features,
    fully_connected,
    knn_graph,
    radius_graph,
)

__all__ = [
    "AGGREGATIONS",
    "GRAPH_MODELS",
    "MLP",
    "FlatGraph",
    "GNBlock",
    "GNModule",
    "InteractionNetwork",
    "MLPModel",
    "batch_edge_index",
    "edge_features",
    "flat_edge_features",
    "flatten_dense",
    "flatten_graph",
    "fully_connected",
    "knn_graph",
    "load_predictor",
    "radius_graph",
    "save_predictor",
    "to_dense",
    "to_flat",
]
