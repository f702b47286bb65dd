"""Fixtures of the graph tests: numbers of agents, batch shapes, a non-trivial permutation."""

from __future__ import annotations

import itertools

import pytest
import torch


@pytest.fixture(autouse=True)
def _seed() -> None:
    torch.manual_seed(0)


@pytest.fixture(params=[2, 3, 10], ids=lambda n: f"N={n}")
def num_nodes(request: pytest.FixtureRequest) -> int:
    return request.param


@pytest.fixture(params=[(), (7,), (4, 5)], ids=lambda b: f"B={list(b)}")
def batch_shape(request: pytest.FixtureRequest) -> tuple[int, ...]:
    return request.param


@pytest.fixture
def perm(num_nodes: int) -> torch.Tensor:
    """A random permutation of the agents that moves at least one of them."""
    p = torch.randperm(num_nodes)
    return p.roll(1) if torch.equal(p, torch.arange(num_nodes)) else p


def graph_indices(batch_shape: tuple[int, ...]) -> list[tuple[int, ...]]:
    """Every index into the batch shape, for comparisons against a loop over single graphs."""
    return list(itertools.product(*(range(b) for b in batch_shape)))


def path_graph(num_nodes: int) -> torch.Tensor:
    """Undirected path 0 - 1 - ... - (N-1) as a directed edge index (both directions)."""
    a = torch.arange(num_nodes - 1)
    return torch.cat([torch.stack([a, a + 1]), torch.stack([a + 1, a])], dim=1)


@pytest.fixture
def helpers():
    class Helpers:
        graph_indices = staticmethod(graph_indices)
        path_graph = staticmethod(path_graph)

    return Helpers
