"""Dense [*B, N, F] <-> flat (x, edge_index, batch): exact round trip, offsets, caching."""

from __future__ import annotations

import math

import pytest
import torch

from marl_gn.graph import (
    GNBlock,
    batch_edge_index,
    flatten_graph,
    fully_connected,
    knn_graph,
    to_dense,
    to_flat,
)


def test_round_trip_is_exact(num_nodes: int, batch_shape: tuple[int, ...]) -> None:
    x = torch.randn(*batch_shape, num_nodes, 3, dtype=torch.float64)
    flat, edge_index, batch = to_flat(x)
    num_graphs = math.prod(batch_shape)
    assert flat.shape == (num_graphs * num_nodes, 3)
    assert edge_index.shape == (2, num_graphs * num_nodes * (num_nodes - 1))
    assert batch.shape == (num_graphs * num_nodes,)
    assert torch.equal(to_dense(flat, batch_shape, num_nodes), x)


def test_flat_batch_equals_concatenated_single_graphs(
    num_nodes: int, batch_shape: tuple[int, ...], helpers
) -> None:
    x = torch.randn(*batch_shape, num_nodes, 2)
    flat, edge_index, batch = to_flat(x)
    local = fully_connected(num_nodes)
    indices = helpers.graph_indices(batch_shape)
    expected_x = torch.cat([x[idx] for idx in indices])
    expected_edges = torch.cat([local + g * num_nodes for g in range(len(indices))], dim=1)
    expected_batch = torch.arange(len(indices)).repeat_interleave(num_nodes)
    assert torch.equal(flat, expected_x)
    assert torch.equal(edge_index, expected_edges)
    assert torch.equal(batch, expected_batch)


def test_fully_connected_index_is_cached_per_size() -> None:
    x = torch.zeros(5, 3, 1)
    assert to_flat(x)[1] is to_flat(x)[1]
    assert to_flat(x)[1] is not to_flat(torch.zeros(6, 3, 1))[1]
    assert batch_edge_index(None, 3, (5,)) is to_flat(x)[1]


def test_per_graph_edge_index_gets_offsets() -> None:
    pos = torch.rand(4, 5, 6, 2)
    local = knn_graph(pos, k=2)  # [4, 5, 2, 12]
    flat = batch_edge_index(local, num_nodes=6, batch_shape=(4, 5))
    expected = torch.cat([local.reshape(20, 2, 12)[g] + 6 * g for g in range(20)], dim=1)
    assert torch.equal(flat, expected)


def test_edge_index_errors_name_the_problem() -> None:
    x = torch.zeros(2, 3, 1)
    with pytest.raises(ValueError, match="local node ids"):
        to_flat(x, torch.tensor([[0], [3]]))
    with pytest.raises(ValueError, match="edge_index of shape"):
        to_flat(x, torch.zeros(3, 2, 1, dtype=torch.long))
    with pytest.raises(ValueError, match="LongTensor"):
        to_flat(x, torch.zeros(2, 1))
    with pytest.raises(ValueError, match="x must be"):
        to_flat(torch.zeros(3))
    with pytest.raises(ValueError, match="to_dense"):
        to_dense(torch.zeros(5, 1), (2,), 3)


def test_cache_built_in_inference_mode_still_supports_backward() -> None:
    block = GNBlock(2, 2, hidden_features=4)
    x = torch.randn(11, 4, 2)  # a size no other test uses, so the cache entry is new
    with torch.inference_mode():
        block(x)
    block(x.requires_grad_()).sum().backward()
    assert x.grad is not None


def test_receiver_pointer_only_for_receiver_sorted_edges() -> None:
    x = torch.zeros(2, 3, 1)
    ptr = flatten_graph(x)[3]
    assert ptr.tolist() == [0, 2, 4, 6, 8, 10, 12]
    ptr = flatten_graph(x, torch.tensor([[1, 2, 0], [0, 0, 2]]))[3]
    assert ptr.tolist() == [0, 2, 2, 3, 5, 5, 6]
    assert flatten_graph(x, torch.tensor([[1, 0], [2, 1]]))[3] is None
