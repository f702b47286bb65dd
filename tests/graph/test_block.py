"""GNBlock (paper Eq. 1-3) and InteractionNetwork: meaning, not just shapes."""

from __future__ import annotations

import pytest
import torch

from marl_gn.graph import (
    GNBlock,
    InteractionNetwork,
    edge_features,
    flatten_graph,
    fully_connected,
    knn_graph,
    radius_graph,
)

# 3 nodes with v = [1, 2, 4]; edges 0 -> 1, 2 -> 1, 1 -> 2 (node 0 receives nothing).
X3 = torch.tensor([[1.0], [2.0], [4.0]], dtype=torch.float64)
EDGES3 = torch.tensor([[0, 2, 1], [1, 1, 2]])


def set_affine(mlp: torch.nn.Module, weights: list[float], bias: float) -> None:
    with torch.no_grad():
        mlp[0].weight.copy_(torch.tensor([weights]))
        mlp[0].bias.fill_(bias)


def full_block(**kwargs) -> GNBlock:
    settings = dict(edge_in_features=3, global_in_features=2, global_out_features=3)
    settings.update(kwargs)
    return GNBlock(4, 5, hidden_features=16, **settings).double()


def inputs(batch_shape: tuple[int, ...], num_nodes: int):
    x = torch.randn(*batch_shape, num_nodes, 4, dtype=torch.float64)
    pos = torch.randn(*batch_shape, num_nodes, 2, dtype=torch.float64)
    u = torch.randn(*batch_shape, 2, dtype=torch.float64)
    return x, pos, u


@pytest.mark.parametrize(("aggr", "expected_v1"), [("sum", 254.0), ("mean", 226.5), ("max", 241.5)])
def test_hand_computed_values_without_globals_in(aggr: str, expected_v1: float) -> None:
    block = GNBlock(1, 1, edge_out_features=1, global_out_features=1, num_layers=1, aggr=aggr)
    block = block.double()
    set_affine(block.phi_e, [1.0, 10.0], 0.5)  # e' = v_r + 10 v_s + 0.5 -> [12.5, 42.5, 24.5]
    set_affine(block.phi_v, [1.0, 100.0], -1.0)  # v' = e_bar + 100 v - 1
    set_affine(block.phi_u, [1.0, 0.5], 0.0)  # u' = sum e' + 0.5 sum v'
    out, u = block(X3, EDGES3)
    v2 = 24.5 + 400.0 - 1.0  # node 2 receives one edge, node 0 none (aggregates to 0)
    assert out.squeeze(-1).tolist() == [99.0, expected_v1, v2]
    assert u.tolist() == [79.5 + 0.5 * (99.0 + expected_v1 + v2)]


def test_hand_computed_values_with_edge_attributes_and_globals() -> None:
    block = GNBlock(
        1, 1, edge_in_features=1, edge_out_features=1, global_in_features=1, global_out_features=1,
        num_layers=1,
    ).double()  # fmt: skip
    set_affine(block.phi_e, [2.0, 1.0, 10.0, 3.0], 0.5)  # [e, v_r, v_s, u] -> [17.5, 49.5, 33.5]
    set_affine(block.phi_v, [1.0, 100.0, 1000.0], -1.0)  # [e_bar, v, u]
    set_affine(block.phi_u, [1.0, 0.5, 7.0], 0.0)  # [e_bar', v_bar', u]
    edge_attr = torch.tensor([[1.0], [2.0], [3.0]], dtype=torch.float64)
    u = torch.tensor([1.0], dtype=torch.float64)
    out, u_out = block(X3, EDGES3, edge_attr, u)
    assert out.squeeze(-1).tolist() == [1099.0, 1266.0, 1432.5]
    assert u_out.tolist() == [100.5 + 0.5 * 3797.5 + 7.0]


@pytest.mark.parametrize("aggr", ["sum", "mean", "max"])
def test_gn_block_is_permutation_equivariant(
    num_nodes: int, batch_shape: tuple[int, ...], perm: torch.Tensor, aggr: str
) -> None:
    block = full_block(aggr=aggr, global_aggr=aggr)
    x, pos, u = inputs(batch_shape, num_nodes)
    edges = fully_connected(num_nodes)
    out, u_out = block(x, edge_attr=edge_features(pos, edges), u=u)
    p = (..., perm, slice(None))
    out_p, u_out_p = block(x[p], edge_attr=edge_features(pos[p], edges), u=u)
    assert torch.allclose(out_p, out[p], atol=1e-10)
    assert torch.allclose(u_out_p, u_out, atol=1e-10)


def test_interaction_network_is_permutation_equivariant(
    num_nodes: int, batch_shape: tuple[int, ...], perm: torch.Tensor
) -> None:
    net = InteractionNetwork(4, 3, edge_in_features=3, hidden_features=16).double()
    x, pos, _ = inputs(batch_shape, num_nodes)
    edges = fully_connected(num_nodes)
    out = net(x, edge_attr=edge_features(pos, edges))
    p = (..., perm, slice(None))
    assert torch.allclose(net(x[p], edge_attr=edge_features(pos[p], edges)), out[p], atol=1e-10)


def test_batched_equals_loop_over_single_graphs(
    num_nodes: int, batch_shape: tuple[int, ...], helpers
) -> None:
    block = full_block()
    x, pos, u = inputs(batch_shape, num_nodes)
    edge_attr = edge_features(pos, fully_connected(num_nodes))
    out, u_out = block(x, edge_attr=edge_attr, u=u)
    for idx in helpers.graph_indices(batch_shape):
        single, single_u = block(x[idx], edge_attr=edge_attr[idx], u=u[idx])
        assert torch.allclose(out[idx], single, atol=1e-12)
        assert torch.allclose(u_out[idx], single_u, atol=1e-12)


def test_per_graph_knn_edges_equal_loop(batch_shape: tuple[int, ...], helpers) -> None:
    block = GNBlock(4, 5, hidden_features=16, aggr="max").double()
    x, pos, _ = inputs(batch_shape, 6)
    edge_index = knn_graph(pos, k=2)
    out = block(x, edge_index)
    for idx in helpers.graph_indices(batch_shape):
        assert torch.allclose(out[idx], block(x[idx], edge_index[idx]), atol=1e-12)


def test_forward_flat_on_radius_graph_equals_loop(batch_shape: tuple[int, ...], helpers) -> None:
    n = 6
    block = full_block(edge_in_features=0, global_in_features=0)
    x, pos, _ = inputs(batch_shape, n)
    edge_index = radius_graph(pos, r=1.0)
    num_graphs = len(helpers.graph_indices(batch_shape))
    batch = torch.arange(num_graphs).repeat_interleave(n)
    out, _, u_out = block.forward_flat(x.reshape(-1, 4), edge_index, batch=batch)
    assert u_out.shape == (num_graphs, 3)
    for g, idx in enumerate(helpers.graph_indices(batch_shape)):
        local = edge_index[:, edge_index[1] // n == g] - g * n
        single, single_u = block(x[idx], local)
        assert torch.allclose(out[g * n : (g + 1) * n], single, atol=1e-12)
        assert torch.allclose(u_out[g], single_u, atol=1e-12)


@pytest.mark.parametrize("aggr", ["sum", "mean", "max"])
def test_without_edges_a_node_depends_only_on_itself(num_nodes: int, aggr: str) -> None:
    block = GNBlock(4, 5, hidden_features=16, aggr=aggr).double()
    no_edges = torch.empty(2, 0, dtype=torch.long)
    x = torch.randn(num_nodes, 4, dtype=torch.float64)
    y = x.clone()
    y[0] += 1.0
    out, out_y = block(x, no_edges), block(y, no_edges)
    assert torch.equal(out[1:], out_y[1:])
    assert not torch.allclose(out[0], out_y[0])
    expected = block.phi_v(torch.cat([torch.zeros(num_nodes, 5, dtype=x.dtype), x], dim=-1))
    assert torch.allclose(out, expected)


@pytest.mark.parametrize("steps", [1, 2, 3])
def test_k_steps_reach_at_most_k_hops_on_a_path(steps: int, helpers) -> None:
    n = 7
    block = GNBlock(3, 3, hidden_features=16).double()
    path = helpers.path_graph(n)
    x = torch.randn(n, 3, dtype=torch.float64)
    y = x.clone()
    y[0] += 1.0
    for _ in range(steps):
        x, y = block(x, path), block(y, path)
    changed = [not torch.equal(x[i], y[i]) for i in range(n)]
    assert changed == [i <= steps for i in range(n)]


@pytest.mark.parametrize("num_layers", [1, 2, 3])
def test_edge_update_per_node_equals_phi_e_on_the_concatenation(num_layers: int) -> None:
    """The first layer of phi_e computed per node, then gathered, is phi_e([e, v_r, v_s, u])."""
    block = full_block(num_layers=num_layers)
    x, pos, u = inputs((), 5)
    index = knn_graph(pos, 3)
    e = edge_features(pos, index)
    u_node = u.expand(5, -1)
    receiver, sender = block._node_projections(x, u_node)
    got = block.edge_update(None, None, e, None, receiver[index[1]], sender[index[0]])
    want = block.phi_e(torch.cat([e, x[index[1]], x[index[0]], u_node[index[1]]], dim=-1))
    torch.testing.assert_close(got, want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("k", [2, 3, 4])
def test_both_edge_paths_give_the_same_block(k: int, monkeypatch) -> None:
    """Graphs with PER_NODE_DEGREE or more edges per node take the per-node path (k >= 3 here);
    forcing the concatenation everywhere changes nothing but rounding."""
    import marl_gn.graph.block as block_module

    block = full_block()
    x, pos, u = inputs((4,), 5)
    index = knn_graph(pos, k)
    attr = edge_features(pos, index)
    calls = []
    projections = block._node_projections
    monkeypatch.setattr(block, "_node_projections", lambda *a: calls.append(1) or projections(*a))

    def run():
        block.zero_grad()
        out, u_out = block(x, index, attr, u)
        (out.square().sum() + u_out.square().sum()).backward()
        return out, u_out, {n: p.grad.clone() for n, p in block.named_parameters()}

    out, u_out, grads = run()
    assert bool(calls) == (k >= 3)
    monkeypatch.setattr(block_module, "PER_NODE_DEGREE", 10**9)
    ref, u_ref, ref_grads = run()
    torch.testing.assert_close(out, ref, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(u_out, u_ref, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(grads, ref_grads, rtol=1e-10, atol=1e-10)
    if k < 3:  # below the threshold the very same path, bit for bit
        assert torch.equal(out, ref)


def test_per_node_path_on_a_graph_without_edges(monkeypatch) -> None:
    import marl_gn.graph.block as block_module

    monkeypatch.setattr(block_module, "PER_NODE_DEGREE", 0)  # 0 edges >= 0: per node
    block = full_block()
    x, _, u = inputs((), 4)
    none = torch.empty(2, 0, dtype=torch.long)
    out, u_out = block(x, none, torch.empty(0, 3, dtype=torch.float64), u)
    monkeypatch.setattr(block_module, "PER_NODE_DEGREE", 10**9)
    ref, u_ref = block(x, none, torch.empty(0, 3, dtype=torch.float64), u)
    assert torch.equal(out, ref) and torch.equal(u_out, u_ref)


def test_gradients_reach_every_parameter() -> None:
    block = full_block()
    x, pos, u = inputs((5,), 3)
    out, u_out = block(x, edge_attr=edge_features(pos, fully_connected(3)), u=u)
    (out.square().sum() + u_out.square().sum()).backward()
    for name, p in block.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_missing_or_unexpected_inputs_are_named() -> None:
    block = full_block()
    x, pos, u = inputs((2,), 3)
    edge_attr = edge_features(pos, fully_connected(3))
    with pytest.raises(ValueError, match="edge_attr is required because edge_in_features=3"):
        block(x, u=u)
    with pytest.raises(ValueError, match="u is required because global_in_features=2"):
        block(x, edge_attr=edge_attr)
    with pytest.raises(ValueError, match="in_features=4"):
        block(x[..., :2], edge_attr=edge_attr, u=u)
    with pytest.raises(ValueError, match="edge_attr must be"):
        block(x, edge_attr=edge_attr[:, :2], u=u)
    with pytest.raises(ValueError, match="u was given"):
        InteractionNetwork(4, 4)(x, u=u)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"aggr": "median"}, "aggr"),
        ({"global_aggr": "min"}, "global_aggr"),
        ({"edge_in_features": -1}, "edge_in_features"),
        ({"global_out_features": 1.0}, "global_out_features"),
        ({"num_layers": 0}, "num_layers"),
    ],
)
def test_constructor_errors_name_the_argument(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=f"GNBlock: {name} must"):
        GNBlock(4, 4, **kwargs)


def test_repr_shows_structure() -> None:
    text = repr(GNBlock(4, 8, global_out_features=2, aggr="mean", hidden_features=32))
    assert text.startswith("GNBlock(\n  in_features=4, out_features=8, edge_features=(0 -> 8)")
    assert "global_features=(0 -> 2), aggr='mean', global_aggr='sum'" in text
    assert "(phi_e): MLP(8 -> 32 -> 8)" in text
    assert "(phi_u): MLP(16 -> 32 -> 2)" in text
    net = InteractionNetwork(4, 4)
    assert repr(net).startswith("InteractionNetwork(") and "phi_u" not in repr(net)
    assert isinstance(net, GNBlock) and net.aggr == "sum"


@pytest.mark.parametrize("aggr", ["sum", "mean", "max"])
def test_segment_aggregation_equals_scatter(aggr: str) -> None:
    block = GNBlock(4, 5, hidden_features=16, aggr=aggr).double()
    x = torch.randn(6, 5, 4, dtype=torch.float64)
    flat, edge_index, batch, ptr = flatten_graph(x, knn_graph(torch.rand(6, 5, 2), k=3))
    assert ptr is not None
    with_ptr = block.forward_flat(flat, edge_index, batch=batch, num_graphs=6, ptr=ptr)[0]
    without = block.forward_flat(flat, edge_index, batch=batch, num_graphs=6)[0]
    assert torch.allclose(with_ptr, without, atol=1e-12)
