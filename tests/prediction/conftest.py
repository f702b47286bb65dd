import pytest
import torch

from marl_gn.envs import make_env
from marl_gn.prediction.data import collect_trajectories, make_data_policy


@pytest.fixture(scope="session")
def spread_data():
    """Random-policy episodes of simple_spread, 3 and 10 agents, 30 steps, 4 episodes each."""
    out = {}
    torch.manual_seed(0)  # the random policy draws from torch's global generator
    for n in (3, 10):
        env = make_env("simple_spread", num_agents=n, num_envs=4, max_steps=30, seed=11)
        out[n] = collect_trajectories(env, make_data_policy("random", env))
    return out
