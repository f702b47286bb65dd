import pytest

from marl_gn.config import Registry


def test_register_get_and_list():
    reg = Registry("model")
    reg.register("b", 2)

    @reg.register("a")
    def a():
        return 1

    assert list(reg) == ["a", "b"]
    assert reg["b"] == 2 and reg.get_or_raise("a") is a
    assert "a" in reg and len(reg) == 2
    assert repr(reg) == "Registry(kind='model', names=['a', 'b'])"


def test_unknown_and_duplicate_names():
    reg = Registry("model")
    reg.register("gn", 1)
    with pytest.raises(KeyError, match=r"unknown model 'mlp' \(allowed: gn\)"):
        reg.get_or_raise("mlp")
    with pytest.raises(KeyError, match="already registered"):
        reg.register("gn", 2)
