from dataclasses import dataclass, field
from typing import Any, Literal

import pytest

from marl_gn.config import RecipeError, Registry, from_dict, setting
from marl_gn.config.validate import describe_type

names = Registry("model")
names.register("gn", object())


@dataclass
class Inner:
    size: int = setting(8, gt=0, le=64)
    "Hidden size."


@dataclass
class Outer:
    lr: float = setting(1e-3, gt=0)
    "Learning rate."
    model: str = setting("gn", choices=names)
    "Model name."
    kind: Literal["a", "b"] = "a"
    "Kind."
    layers: tuple[int, ...] = (64, 64)
    "Layer sizes."
    extra: dict[str, Any] = field(default_factory=dict)
    "Free-form."
    maybe: float | None = None
    "Optional."
    inner: Inner = field(default_factory=Inner)
    "A section."


def test_valid_data_is_converted():
    out = from_dict(Outer, {"lr": 1, "layers": [1, 2], "inner": {"size": 64}, "maybe": 2})
    assert out == Outer(lr=1.0, layers=(1, 2), inner=Inner(64), maybe=2.0)
    assert isinstance(out.lr, float) and isinstance(out.layers, tuple)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"lr": 0}, "lr: invalid value 0.0 (allowed: > 0)"),
        ({"lr": "x"}, "lr: expected float, got 'x' (str)"),
        ({"inner": {"size": 65}}, "inner.size: invalid value 65 (allowed: > 0, <= 64)"),
        ({"model": "mlp"}, "model: invalid value 'mlp' (allowed: gn)"),
        ({"kind": "c"}, "kind: invalid value 'c' (allowed: a, b)"),
        ({"layers": [1, "x"]}, "layers.1: expected int, got 'x' (str)"),
        ({"maybe": "x"}, "maybe: expected float, got 'x' (str)"),
        ({"extra": {1: 2}}, "extra: keys must be strings, got 1 (int)"),
        ({"inner": {"sise": 3}}, "inner.sise: unknown key (allowed: size); did you mean 'size'?"),
    ],
)
def test_errors(data, message):
    with pytest.raises(RecipeError) as info:
        from_dict(Outer, data, lambda key: "f.yaml")
    assert str(info.value) == f"f.yaml: {message}"


def test_registry_filled_later_is_honoured():
    late = Registry("policy")

    @dataclass
    class C:
        policy: str = setting("x", choices=late)
        "Policy."

    with pytest.raises(RecipeError, match=r"allowed: none registered\)$"):
        from_dict(C, {"policy": "greedy"})
    late.register("greedy", object())
    assert from_dict(C, {"policy": "greedy"}).policy == "greedy"


def test_describe_type():
    assert describe_type(Literal["a", "b"]) == "one of 'a', 'b'"
    assert describe_type(dict[str, int]) == "mapping of str to int"
    assert describe_type(Inner) == "mapping"
