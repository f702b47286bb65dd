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


@dataclass
class Counts:
    steps: int = setting(10, ge=1)
    "Steps."
    offset: int = setting(0, ge=-200)
    "Offset."
    sizes: tuple[int, ...] = ()
    "Sizes."
    maybe: int | None = None
    "Optional."


def test_whole_floats_become_ints_in_every_place_an_int_is_expected():
    out = from_dict(Counts, {"steps": 1e5, "offset": -1e2, "sizes": [64.0, 2e3], "maybe": 3.0})
    assert out == Counts(steps=100_000, offset=-100, sizes=(64, 2000), maybe=3)
    assert all(type(v) is int for v in (out.steps, out.offset, *out.sizes, out.maybe))


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"steps": 100.5}, "steps: expected int, got 100.5 (float); write 100 or 101"),
        ({"offset": -0.5}, "offset: expected int, got -0.5 (float); write -1 or 0"),
        ({"sizes": [8, 1.25]}, "sizes.1: expected int, got 1.25 (float); write 1 or 2"),
        ({"maybe": 2.5}, "maybe: expected int, got 2.5 (float); write 2 or 3"),
        ({"steps": -1e2}, "steps: invalid value -100 (allowed: >= 1)"),
        ({"steps": float("inf")}, "steps: expected int, got inf (float)"),
        (
            {"steps": 2.0**60},
            "steps: expected int, got 1.152921504606847e+18 (float); a float above 2**53 may "
            "not be the number written: write its digits",
        ),
        ({"steps": True}, "steps: expected int, got True (bool)"),
    ],
)
def test_floats_that_are_not_a_whole_exact_number_and_bools_are_refused(data, message):
    with pytest.raises(RecipeError) as info:
        from_dict(Counts, data, lambda key: "f.yaml")
    assert str(info.value).startswith(f"f.yaml: {message}")
