"""MLP update functions and the MLP baseline (which is not permutation-equivariant)."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from marl_gn.graph import MLP, MLPModel


def test_mlp_layers_and_repr() -> None:
    mlp = MLP(3, 2, hidden_features=5, num_layers=3)
    linears = [m for m in mlp if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(3, 5), (5, 5), (5, 2)]
    assert sum(isinstance(m, nn.ReLU) for m in mlp) == 2
    assert repr(mlp) == "MLP(3 -> 5 -> 5 -> 2)"


def test_one_layer_mlp_is_affine() -> None:
    mlp = MLP(2, 1, num_layers=1)
    x = torch.randn(4, 2)
    assert torch.allclose(mlp(2 * x) - mlp(x), mlp(x) - mlp(torch.zeros_like(x)))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"in_features": 2, "out_features": 0}, "out_features"),
        ({"in_features": -1, "out_features": 1}, "in_features"),
        ({"in_features": 2, "out_features": 1, "num_layers": 0}, "num_layers"),
        ({"in_features": 2, "out_features": 1, "hidden_features": 1.5}, "hidden_features"),
    ],
)
def test_mlp_errors_name_the_argument(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        MLP(**kwargs)


def test_mlp_model_shapes(num_nodes: int, batch_shape: tuple[int, ...]) -> None:
    model = MLPModel(num_nodes, 4, 3, hidden_features=16)
    assert model(torch.randn(*batch_shape, num_nodes, 4)).shape == (*batch_shape, num_nodes, 3)


def test_mlp_model_is_not_permutation_equivariant(
    num_nodes: int, batch_shape: tuple[int, ...], perm: torch.Tensor
) -> None:
    model = MLPModel(num_nodes, 4, 3, hidden_features=16).double()
    x = torch.randn(*batch_shape, num_nodes, 4, dtype=torch.float64)
    out = model(x)
    assert not torch.allclose(model(x[..., perm, :]), out[..., perm, :], atol=1e-6)


def test_mlp_model_agent_outputs_depend_on_every_agent() -> None:
    model = MLPModel(3, 2, 2)
    x = torch.randn(3, 2)
    y = x.clone()
    y[0] += 1.0
    assert not torch.allclose(model(x)[2], model(y)[2])


def test_mlp_model_gradients_reach_every_parameter() -> None:
    model = MLPModel(3, 2, 2, num_layers=3)
    model(torch.randn(5, 3, 2)).square().sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in model.parameters())


def test_mlp_model_errors_and_repr() -> None:
    model = MLPModel(3, 2, 1, hidden_features=8)
    with pytest.raises(ValueError, match="num_nodes=3"):
        model(torch.randn(4, 2))
    with pytest.raises(ValueError, match="num_nodes"):
        MLPModel(0, 2, 1)
    assert repr(model) == (
        "MLPModel(num_nodes=3, in_features=2, out_features=1, mlp=MLP(6 -> 8 -> 3))"
    )
