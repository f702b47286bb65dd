import random

import numpy as np
import pytest
import torch

from marl_gn.runs import seed_everything


def draw():
    return random.random(), float(np.random.rand()), float(torch.rand(()))


def test_same_seed_same_draws_other_seed_other_draws():
    seed_everything(3)
    a = draw()
    seed_everything(3)
    assert draw() == a
    seed_everything(4)
    assert draw() != a


def test_deterministic_switch():
    try:
        seed_everything(0, deterministic=True)
        assert torch.are_deterministic_algorithms_enabled()
    finally:
        seed_everything(0)
    assert not torch.are_deterministic_algorithms_enabled()


def test_negative_seed():
    with pytest.raises(ValueError, match="seed must be >= 0"):
        seed_everything(-1)


def test_setup_runtime_applies_threads_and_seed():
    from marl_gn.config import load_recipe
    from marl_gn.runs import setup_runtime

    before = torch.get_num_threads()
    other = 2 if before != 2 else 3  # not the harness's count: the setting must act
    try:
        setup_runtime(load_recipe({"seed": 5, "threads": other}))
        assert torch.get_num_threads() == other
        a = torch.rand(())
        setup_runtime(load_recipe({"seed": 5, "threads": other}))
        assert torch.equal(a, torch.rand(()))
    finally:
        torch.set_num_threads(before)


def test_mark_absent_modules_marks_only_what_is_not_installed(monkeypatch):
    import importlib.util
    import sys

    from marl_gn.runs import mark_absent_modules

    name = "marl_gn_test_no_such_module"
    monkeypatch.delitem(sys.modules, name, raising=False)
    assert mark_absent_modules([name, "numpy"]) == [name]
    assert sys.modules[name] is None and sys.modules["numpy"] is np
    assert importlib.util.find_spec(name) is None
    with pytest.raises(ModuleNotFoundError):
        __import__(name)
    assert mark_absent_modules([name]) == []  # already marked
    monkeypatch.delitem(sys.modules, name)
