"""The recipe's ``threads`` setting: torch's intra-op threads once the run's runtime is set up."""

import pytest
import torch

from marl_gn.config import load_recipe
from marl_gn.runs import setup_runtime

OTHER = 2  # a count other than the harness's (tests/conftest.py: 1) and the recipe default's


@pytest.fixture
def threads():
    """Give the test's thread count back to the harness's afterwards."""
    before = torch.get_num_threads()
    yield before
    torch.set_num_threads(before)


def test_threads_sets_torch_s_intra_op_threads(threads):
    assert threads != OTHER  # the harness's count, so that setting OTHER is seen
    setup_runtime(load_recipe({"threads": OTHER}))
    assert torch.get_num_threads() == OTHER
    setup_runtime(load_recipe({}))  # the recipe default
    assert torch.get_num_threads() == 1


def test_null_threads_keeps_the_process_s_count(threads):
    torch.set_num_threads(OTHER)
    setup_runtime(load_recipe({"threads": None}))
    assert torch.get_num_threads() == OTHER


def test_a_training_run_is_built_on_the_recipe_s_threads(threads, tmp_path):
    from commandline import TINY
    from marl_gn.control.training import build_training

    cfg = load_recipe("spread_paper", [*TINY, "control.algorithm=ddpg", f"threads={OTHER}"])
    build_training(cfg, tmp_path)
    assert torch.get_num_threads() == OTHER
