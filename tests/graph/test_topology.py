"""Edge sets: fully connected, k-NN and radius graphs, and edge features from positions."""

from __future__ import annotations

import math

import pytest
import torch

from marl_gn.graph import edge_features, fully_connected, knn_graph, radius_graph


def edge_set(edge_index: torch.Tensor) -> set[tuple[int, int]]:
    return set(map(tuple, edge_index.t().tolist()))


@pytest.mark.parametrize("n", [1, 2, 3, 10])
def test_fully_connected_has_every_ordered_pair_once(n: int) -> None:
    edge_index = fully_connected(n)
    assert edge_index.dtype == torch.long
    assert edge_index.shape == (2, n * (n - 1))
    assert edge_set(edge_index) == {(s, r) for s in range(n) for r in range(n) if s != r}
    assert torch.equal(edge_index[1], edge_index[1].sort().values)  # grouped by receiver


def test_fully_connected_self_loops_and_paper_edge_count() -> None:
    assert fully_connected(3, self_loops=True).shape == (2, 9)
    assert fully_connected(3).shape[1] == 6  # paper section 5.2: 3 agents, 6 edges


@pytest.mark.parametrize("bad", [0, -1, 2.0])
def test_fully_connected_rejects_bad_sizes(bad: object) -> None:
    with pytest.raises(ValueError, match="num_nodes"):
        fully_connected(bad)  # type: ignore[arg-type]


def brute_force_knn(pos: torch.Tensor, k: int) -> set[tuple[int, int]]:
    n = pos.size(0)
    edges = set()
    for r in range(n):
        dist = [((pos[s] - pos[r]).norm().item(), s) for s in range(n) if s != r]
        edges |= {(s, r) for _, s in sorted(dist)[:k]}
    return edges


@pytest.mark.parametrize("k", [1, 2])
def test_knn_graph_matches_brute_force_per_graph(batch_shape: tuple[int, ...], k: int) -> None:
    n = 5
    pos = torch.rand(*batch_shape, n, 2, dtype=torch.float64)
    edge_index = knn_graph(pos, k)
    assert edge_index.shape == (*batch_shape, 2, n * k)
    flat_pos, flat_index = pos.reshape(-1, n, 2), edge_index.reshape(-1, 2, n * k)
    for g in range(flat_pos.size(0)):
        assert edge_set(flat_index[g]) == brute_force_knn(flat_pos[g], k)


def test_knn_graph_rejects_too_many_neighbours() -> None:
    with pytest.raises(ValueError, match="k must be"):
        knn_graph(torch.rand(4, 2), k=4)
    with pytest.raises(ValueError, match="pos"):
        knn_graph(torch.arange(4), k=1)


def test_radius_graph_matches_brute_force_with_flat_offsets(batch_shape: tuple[int, ...]) -> None:
    n, r = 6, 0.5
    pos = torch.rand(*batch_shape, n, 2, dtype=torch.float64)
    edge_index = radius_graph(pos, r)
    flat_pos = pos.reshape(-1, n, 2)
    expected = {
        (g * n + s, g * n + t)
        for g in range(flat_pos.size(0))
        for s in range(n)
        for t in range(n)
        if s != t and (flat_pos[g, s] - flat_pos[g, t]).norm() <= r
    }
    assert edge_set(edge_index) == expected
    assert edge_index.shape[1] == len(expected)


def test_radius_graph_rejects_non_positive_radius() -> None:
    with pytest.raises(ValueError, match="r must be positive"):
        radius_graph(torch.rand(3, 2), 0.0)


def test_edge_features_are_relative_position_and_distance(batch_shape: tuple[int, ...]) -> None:
    n = 4
    pos = torch.rand(*batch_shape, n, 3, dtype=torch.float64, requires_grad=True)
    edge_index = fully_connected(n)
    attr = edge_features(pos, edge_index)
    assert attr.shape == (*batch_shape, n * (n - 1), 4)
    for idx in [(0,) * len(batch_shape)]:
        for k, (s, r) in enumerate(edge_index.t().tolist()):
            rel = pos[idx][s] - pos[idx][r]
            assert torch.allclose(attr[idx][k, :3], rel)
            assert math.isclose(attr[idx][k, 3].item(), rel.norm().item())
    attr.sum().backward()
    assert pos.grad is not None


def test_edge_features_accept_per_graph_indices() -> None:
    pos = torch.rand(7, 5, 2)
    edge_index = knn_graph(pos, k=2)
    attr = edge_features(pos, edge_index)
    assert attr.shape == (7, 10, 3)
    assert torch.equal(attr[3], edge_features(pos[3], edge_index[3]))
    with pytest.raises(ValueError, match="edge_index"):
        edge_features(pos, edge_index[:3])
