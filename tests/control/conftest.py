"""Tiny recipes and batches for the control tests (CPU, seconds each)."""

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

import commandline
from commandline import overridden
from marl_gn.config import load_recipe
from marl_gn.control.algorithm import build_algorithm
from marl_gn.control.builders import build_env
from marl_gn.envs import RandomPolicy
from marl_gn.modules import gn_hidden_primer

TINY = overridden(commandline.TINY, ["control.total_frames=300", "control.updates_per_batch=1"])


def tiny_recipe(*overrides):
    """The quickstart recipe shrunk to a few seconds of training."""
    return load_recipe("quickstart", overridden(TINY, overrides))


@pytest.fixture
def tiny():
    return tiny_recipe


def random_batch(cfg, algo, frames=100):
    """Transitions from the random policy, with the GN hidden graph when the algorithm has one."""
    return random_rollout(cfg, algo, frames).reshape(-1)


def random_rollout(cfg, algo, frames=100):
    """:func:`random_batch` as collected, ``[env, time]``."""
    env = build_env(cfg)
    if algo.embedding is not None:
        env.append_transform(gn_hidden_primer(algo.groups, algo.embedding.hidden_size, 2))
    policy = RandomPolicy(env.action_spec)
    if algo.embedding is not None:
        from tensordict.nn import TensorDictSequential

        steps = (policy, algo.embedding) if algo.embedding.with_action else (algo.embedding, policy)
        policy = TensorDictSequential(*steps)  # an embedding on actions runs after them
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        return env.rollout(frames // 2, policy, break_when_any_done=False)


@pytest.fixture
def rollout():
    return random_rollout


@pytest.fixture
def built():
    def make(algorithm, *overrides):
        torch.manual_seed(0)
        cfg = tiny_recipe(f"control.algorithm={algorithm}", *overrides)
        algo = build_algorithm(cfg, build_env(cfg))
        return cfg, algo, random_batch(cfg, algo)

    return make
