"""GNModule (paper Fig. 2): recurrence through an explicit hidden graph, equivariance, locality."""

from __future__ import annotations

import pytest
import torch

from marl_gn.graph import GNModule, edge_features, fully_connected


def module(**kwargs) -> GNModule:
    return GNModule(4, 3, hidden_features=16, **kwargs).double()


def test_shapes_and_initial_hidden(num_nodes: int, batch_shape: tuple[int, ...]) -> None:
    model = module()
    x = torch.randn(*batch_shape, num_nodes, 4, dtype=torch.float64)
    out, hidden = model(x)
    assert out.shape == (*batch_shape, num_nodes, 3)
    assert hidden.shape == (*batch_shape, num_nodes, 8)  # paper hidden size
    out0, hidden0 = model(x, model.initial_hidden(x))
    assert torch.equal(out, out0) and torch.equal(hidden, hidden0)


def test_hidden_carries_information_between_time_steps() -> None:
    model = module()
    x = torch.randn(5, 3, 4, dtype=torch.float64)
    _, h1 = model(x)
    out2, h2 = model(x, h1)
    out_fresh, _ = model(x)
    assert not torch.allclose(out2, out_fresh)
    # The stored hidden tensor reproduces the step exactly (what a replay buffer relies on).
    stored = h1.detach().clone()
    assert torch.equal(model(x, stored)[1], h2)


@pytest.mark.parametrize("num_steps", [1, 2])
def test_outputs_and_hidden_are_permutation_equivariant(
    num_nodes: int, batch_shape: tuple[int, ...], perm: torch.Tensor, num_steps: int
) -> None:
    model = module(num_steps=num_steps, edge_in_features=3, aggr="mean")
    x = torch.randn(*batch_shape, num_nodes, 4, dtype=torch.float64)
    pos = torch.randn(*batch_shape, num_nodes, 2, dtype=torch.float64)
    hidden = torch.randn(*batch_shape, num_nodes, 8, dtype=torch.float64)
    edges = fully_connected(num_nodes)
    out, new_hidden = model(x, hidden, edge_attr=edge_features(pos, edges))
    p = (..., perm, slice(None))
    out_p, hidden_p = model(x[p], hidden[p], edge_attr=edge_features(pos[p], edges))
    assert torch.allclose(out_p, out[p], atol=1e-10)
    assert torch.allclose(hidden_p, new_hidden[p], atol=1e-10)


def test_batched_equals_loop_over_single_graphs(
    num_nodes: int, batch_shape: tuple[int, ...], helpers
) -> None:
    model = module(num_steps=2)
    x = torch.randn(*batch_shape, num_nodes, 4, dtype=torch.float64)
    hidden = torch.randn(*batch_shape, num_nodes, 8, dtype=torch.float64)
    out, new_hidden = model(x, hidden)
    for idx in helpers.graph_indices(batch_shape):
        single_out, single_hidden = model(x[idx], hidden[idx])
        assert torch.allclose(out[idx], single_out, atol=1e-12)
        assert torch.allclose(new_hidden[idx], single_hidden, atol=1e-12)


@pytest.mark.parametrize("num_steps", [1, 2, 3])
def test_num_steps_bounds_how_far_a_change_travels(num_steps: int, helpers) -> None:
    n = 8
    model = module(num_steps=num_steps)
    path = helpers.path_graph(n)
    x = torch.randn(n, 4, dtype=torch.float64)
    y = x.clone()
    y[0] += 1.0
    (out_x, h_x), (out_y, h_y) = model(x, edge_index=path), model(y, edge_index=path)
    changed = [not torch.equal(h_x[i], h_y[i]) for i in range(n)]
    assert changed == [i <= num_steps for i in range(n)]
    assert [not torch.equal(out_x[i], out_y[i]) for i in range(n)] == changed


def test_gradients_reach_every_parameter() -> None:
    model = module(num_steps=2)
    x = torch.randn(6, 3, 4, dtype=torch.float64)
    out, hidden = model(x)
    out2, _ = model(x, hidden)
    (out.square().sum() + out2.square().sum()).backward()
    for name, p in model.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_bad_inputs_are_named() -> None:
    model = module()
    x = torch.randn(2, 3, 4, dtype=torch.float64)
    with pytest.raises(ValueError, match="hidden must be"):
        model(x, torch.zeros(2, 3, 5, dtype=torch.float64))
    with pytest.raises(ValueError, match="in_features=4"):
        model(x[..., :3])
    with pytest.raises(ValueError, match="edge_attr is required"):
        module(edge_in_features=2)(x)
    with pytest.raises(ValueError, match="GNModule: num_steps"):
        GNModule(4, 3, num_steps=0)
    with pytest.raises(ValueError, match="GNModule: hidden_size"):
        GNModule(4, 3, hidden_size=0)


def test_repr_shows_structure() -> None:
    text = repr(GNModule(4, 2, num_steps=3))
    assert text.startswith("GNModule(\n  in_features=4, out_features=2, hidden_size=8, num_steps=3")
    assert "(encoder): MLP(4 -> 8 -> 8)" in text
    assert "(core): GNBlock(" in text and "(decoder): MLP(8 -> 8 -> 2)" in text
