"""Multi-layer perceptrons: the update functions of a GN block, and the paper's MLP baseline."""

from __future__ import annotations

import itertools

from torch import Tensor, nn

__all__ = ["MLP", "MLPModel", "check_size"]


def check_size(name: str, value: object, *, minimum: int = 1, owner: str) -> None:
    """Raise a ``ValueError`` naming ``owner`` and ``name`` unless ``value`` is an int >= minimum.

    Example:
        >>> check_size("hidden_size", 0, owner="GNModule")
        Traceback (most recent call last):
        ...
        ValueError: GNModule: hidden_size must be an int >= 1, got 0
    """
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise ValueError(f"{owner}: {name} must be an int >= {minimum}, got {value!r}")


class MLP(nn.Sequential):
    r"""A stack of linear layers with ReLU between them (none after the last).

    .. math::
        f(x) = W_L\, \sigma(\cdots \sigma(W_1 x + b_1) \cdots) + b_L

    With ``num_layers=1`` it is one affine map ``W_1 x + b_1``. Applied to the last dimension.

    Args:
        in_features (int): Input size.
        out_features (int): Output size.
        hidden_features (int, optional): Width of each hidden layer. (default: ``64``)
        num_layers (int, optional): Number of linear layers, at least 1. (default: ``2``)

    Example:
        >>> import torch
        >>> mlp = MLP(4, 2, hidden_features=8)
        >>> mlp
        MLP(4 -> 8 -> 2)
        >>> mlp(torch.zeros(5, 4)).shape
        torch.Size([5, 2])

    Shapes:
        - **input:** ``[*, in_features]``
        - **output:** ``[*, out_features]``
    """

    def __init__(
        self, in_features: int, out_features: int, *, hidden_features: int = 64, num_layers: int = 2
    ) -> None:
        check_size("in_features", in_features, owner="MLP")
        check_size("out_features", out_features, owner="MLP")
        check_size("hidden_features", hidden_features, owner="MLP")
        check_size("num_layers", num_layers, owner="MLP")
        sizes = [in_features] + [hidden_features] * (num_layers - 1) + [out_features]
        layers: list[nn.Module] = []
        for i, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
            if i > 0:
                layers.append(nn.ReLU(inplace=True))  # on a fresh Linear output: safe, less memory
            layers.append(nn.Linear(fan_in, fan_out))
        super().__init__(*layers)
        self.sizes = sizes
        self.reset_parameters()

    def after_first(self, x: Tensor) -> Tensor:
        """The layers after the first linear one, on the first layer's output ``x`` (for callers
        that compute the first layer themselves, as :class:`~marl_gn.graph.GNBlock` does per
        node)."""
        for layer in list(self)[1:]:
            x = layer(x)
        return x

    def reset_parameters(self) -> None:
        """Re-initialise every linear layer (PyTorch's default initialisation)."""
        for layer in self:
            if isinstance(layer, nn.Linear):
                layer.reset_parameters()

    def __repr__(self) -> str:
        return f"{self.__class__.__name__}({' -> '.join(map(str, self.sizes))})"


class MLPModel(nn.Module):
    r"""The paper's MLP baseline: one MLP over the concatenation of all agents' features.

    .. math::
        [y_1, \dots, y_N] = f([x_1, \dots, x_N])

    It sees every agent, but the agent order is part of its input, so it is **not**
    permutation-equivariant (paper section 3.1); the number of agents is fixed at construction.

    Args:
        num_nodes (int): Number of agents ``N``.
        in_features (int): Features per agent ``F``.
        out_features (int): Outputs per agent ``F_out``.
        hidden_features (int, optional): Width of each hidden layer. (default: ``64``)
        num_layers (int, optional): Number of linear layers. (default: ``2``)

    Example:
        >>> import torch
        >>> model = MLPModel(num_nodes=3, in_features=4, out_features=2)
        >>> model
        MLPModel(num_nodes=3, in_features=4, out_features=2, mlp=MLP(12 -> 64 -> 6))
        >>> model(torch.zeros(7, 3, 4)).shape
        torch.Size([7, 3, 2])

    Shapes:
        - **x:** ``[*B, N, F]``
        - **output:** ``[*B, N, F_out]``
    """

    def __init__(
        self,
        num_nodes: int,
        in_features: int,
        out_features: int,
        *,
        hidden_features: int = 64,
        num_layers: int = 2,
    ) -> None:
        super().__init__()
        check_size("num_nodes", num_nodes, owner="MLPModel")
        check_size("in_features", in_features, owner="MLPModel")
        check_size("out_features", out_features, owner="MLPModel")
        self.num_nodes, self.in_features, self.out_features = num_nodes, in_features, out_features
        self.mlp = MLP(
            num_nodes * in_features,
            num_nodes * out_features,
            hidden_features=hidden_features,
            num_layers=num_layers,
        )
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Re-initialise the MLP."""
        self.mlp.reset_parameters()

    def forward(self, x: Tensor) -> Tensor:
        """Predict every agent's output from all agents' features, see the class docstring."""
        if x.dim() < 2 or x.shape[-2:] != (self.num_nodes, self.in_features):
            raise ValueError(
                f"MLPModel: x must be [*B, num_nodes={self.num_nodes}, "
                f"in_features={self.in_features}], got {tuple(x.shape)}"
            )
        out = self.mlp(x.flatten(-2))
        return out.unflatten(-1, (self.num_nodes, self.out_features))

    def __repr__(self) -> str:
        return (
            f"{self.__class__.__name__}(num_nodes={self.num_nodes}, "
            f"in_features={self.in_features}, out_features={self.out_features}, mlp={self.mlp})"
        )
