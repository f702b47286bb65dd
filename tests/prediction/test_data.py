import pytest
import torch

from marl_gn.envs import make_env
from marl_gn.prediction.data import collect_trajectories, make_data_policy


def test_trajectories_chain_and_have_the_paper_layout(spread_data):
    data = spread_data[3]
    assert data.state.shape == (4, 30, 3, 4) and data.action.shape == (4, 30, 3, 5)
    assert data.observation.shape == (4, 30, 3, 18)
    assert torch.equal(data.state[:, 1:], data.next_state[:, :-1])
    assert torch.equal(data.states_through_time()[:, -1], data.next_state[:, -1])
    assert torch.equal(data.observation[..., :4], data.state)  # mpe2 obs starts with vel, pos


def test_windows_are_consecutive_steps_of_one_episode(spread_data):
    data = spread_data[3]
    windows = data.sample_windows(64, 5, torch.Generator().manual_seed(0))
    assert windows.state.shape == (64, 5, 3, 4)
    assert torch.equal(windows.state[:, 1:], windows.next_state[:, :-1])
    with pytest.raises(ValueError, match="window must be in \\[1, 30\\]"):
        data.sample_windows(4, 31)


def test_fresh_collections_differ_and_greedy_reaches_landmarks():
    env = make_env("simple_spread", num_agents=3, num_envs=2, max_steps=25, seed=0)
    greedy = make_data_policy("greedy", env)
    first, second = collect_trajectories(env, greedy), collect_trajectories(env, greedy)
    assert not torch.equal(first.state, second.state)
    speed_end = first.state[:, -1, :, :2].norm(dim=-1).mean()
    assert speed_end < first.state[:, 1:5, :, :2].norm(dim=-1).mean()


def test_bad_policy_and_too_many_steps():
    env = make_env("simple_spread", num_agents=3, num_envs=1, max_steps=5, seed=0)
    with pytest.raises(ValueError, match="unknown data policy 'expert'"):
        make_data_policy("expert", env)
    with pytest.raises(ValueError, match="exceeds the episode length"):
        collect_trajectories(env, make_data_policy("random", env), num_steps=6)
