import importlib.util

import pytest
import torch

from marl_gn.config import RecipeError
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


TINY_CONTROL = [
    "env.num_envs=2",
    "control.total_frames=100",
    "control.frames_per_batch=50",
    "control.warmup_frames=50",
    "control.batch_size=32",
    "control.replay.size=1000",
    "control.network.num_cells=16",
    "control.eval.episodes=2",
    "control.eval.final_episodes=0",
    "logger.console=false",
]


def _trained(tmp_path, algorithm, *overrides):
    from marl_gn.config import load_recipe
    from marl_gn.control import train
    from marl_gn.runs import create_run_dir

    cfg = load_recipe(
        "quickstart",
        [*TINY_CONTROL, f"control.algorithm={algorithm}", f"run.dir={tmp_path / algorithm}"],
        command="train",
    )
    run_dir = create_run_dir(cfg)
    train(cfg, run_dir)
    return run_dir


def test_a_trained_control_policy_is_the_expert_of_the_data(tmp_path):
    """predict.policy: checkpoint: the data's actions are the run's deterministic policy's."""
    from marl_gn.control.policy import load_run_learner

    run_dir = _trained(tmp_path, "maddpg")
    env = make_env("simple_spread", num_agents=3, num_envs=2, max_steps=5, seed=0)
    expert = make_data_policy("checkpoint", env, expert=run_dir)
    data = collect_trajectories(env, expert)
    reference = load_run_learner(run_dir).policy
    env.set_seed(0)
    td = env.reset()
    with torch.no_grad():
        first = reference(td)["agents", "action"]
    torch.testing.assert_close(data.action[:, 0], first)
    assert data.action.std() > 0  # not a constant
    four = make_env("simple_spread", num_agents=4)
    with pytest.raises(
        RecipeError, match=r"acts on agents: 3 agents, o_i 18, a_i 5, and this data"
    ):
        make_data_policy("checkpoint", four, expert=run_dir)
    if importlib.util.find_spec("vmas"):  # VMAS's Cooperative Navigation is its own
        vmas = make_env("simple_spread", num_agents=3, backend="vmas")
        with pytest.raises(RecipeError, match=r"this data on agents: 3 agents, o_i 14, a_i 2"):
            make_data_policy("checkpoint", vmas, expert=run_dir)
    with pytest.raises(RecipeError, match="needs a training run folder"):
        make_data_policy("checkpoint", env)


def test_an_expert_with_a_gn_embedding_acts_with_its_hidden_graph_carried(tmp_path):
    """A GN-MADDPG expert: the data's actions are its policy's, step by step, with the hidden
    graph of t - 1 in the embedding at t (zeros at the reset), as in its training."""
    from torchrl.envs.utils import step_mdp

    from marl_gn.control.policy import load_run_learner
    from marl_gn.modules import keys as mkeys

    run_dir = _trained(tmp_path, "gn_maddpg")
    env = make_env("simple_spread", num_agents=3, num_envs=2, max_steps=5, seed=0)
    data = collect_trajectories(env, make_data_policy("checkpoint", env, expert=run_dir))
    algo = load_run_learner(run_dir)
    env.set_seed(0)
    td = env.reset().set(("agents", mkeys.GN_HIDDEN), torch.zeros(2, 3, 8))
    with torch.no_grad():
        for t in range(3):
            td = algo.policy(td)
            torch.testing.assert_close(data.action[:, t], td["agents", "action"])
            td = step_mdp(env.step(td))  # h^t, written to ("next", ...), is read at t + 1
