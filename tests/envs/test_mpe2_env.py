"""PettingZoo backend: exact agreement with raw mpe2, simulator state, resets, seeding, frames."""

import importlib

import numpy as np
import pytest
import torch
from torchrl.envs.utils import step_mdp

from marl_gn.envs import make_env
from marl_gn.envs.mpe2_env import MPE2Env

MODULES = {
    "simple_spread": "simple_spread_v3",
    "simple_speaker_listener": "simple_speaker_listener_v4",
    "simple_tag": "simple_tag_v3",
    "simple_adversary": "simple_adversary_v3",
    "simple_push": "simple_push_v3",
}


def _compare_with_raw(task, num_envs, steps, seed=3, **raw_kwargs):
    """Drive our env and raw mpe2 parallel envs with the same actions; assert equality."""
    env = make_env(task, num_envs=num_envs, seed=seed, max_steps=10, **raw_kwargs.pop("ours", {}))
    module = importlib.import_module(f"mpe2.{MODULES[task]}")
    raws = [
        module.parallel_env(continuous_actions=True, max_cycles=10, **raw_kwargs)
        for _ in range(num_envs)
    ]
    names = raws[0].possible_agents
    groups = {g: [names[i] for i in idx] for g, idx in env.group_map.items()}
    raw_obs = [r.reset(seed=seed + b)[0] for b, r in enumerate(raws)]
    td = env.reset()
    rng = np.random.default_rng(0)
    for _ in range(steps):
        for g, members in groups.items():
            for b in range(num_envs):
                for j, name in enumerate(members):
                    assert np.array_equal(td[g, "observation"][b, j].numpy(), raw_obs[b][name])
        actions = {
            g: rng.uniform(0, 1, env.action_spec[g, "action"].shape).astype(np.float32)
            for g in groups
        }
        for g, a in actions.items():
            td[g, "action"] = torch.from_numpy(a)
        td = env.step(td)
        for b, raw in enumerate(raws):
            act = {n: actions[g][b, j] for g, m in groups.items() for j, n in enumerate(m)}
            raw_obs[b], rew, _, trunc, _ = raw.step(act)
            for g, members in groups.items():
                ours = td["next", g, "reward"][b, :, 0].numpy()
                assert np.array_equal(ours, np.array([rew[n] for n in members], np.float32))
                assert td["next", g, "truncated"][b].all() == all(trunc.values())
        if td["next", "done"].all():
            raw_obs = [r.reset()[0] for r in raws]
            td = env.reset()
        else:
            td = step_mdp(td)


@pytest.mark.parametrize("num_envs", [1, 4])
@pytest.mark.parametrize("n", [3, 10])
def test_spread_matches_raw_mpe2(n, num_envs):
    # 14 steps with max_steps 10: crosses an unseeded reset, as raw mpe2 does after an episode
    _compare_with_raw("simple_spread", num_envs, 14, N=n, local_ratio=0.5, ours={"num_agents": n})


@pytest.mark.parametrize("task", [t for t in MODULES if t != "simple_spread"])
def test_role_tasks_match_raw_mpe2(task):
    _compare_with_raw(task, 2, 4)


def test_node_state_and_landmarks_are_simulator_state():
    env = MPE2Env("simple_spread", num_agents=4, num_envs=3, seed=1)
    td = env.rollout(3)
    for b, raw in enumerate(env.sim_envs):
        vel = np.stack([a.state.p_vel for a in raw.world.agents]).astype(np.float32)
        pos = np.stack([a.state.p_pos for a in raw.world.agents]).astype(np.float32)
        lm = np.stack([x.state.p_pos for x in raw.world.landmarks]).astype(np.float32)
        node = td["next", "agents", "node_state"][b, -1].numpy()
        assert np.array_equal(node[:, :2], vel) and np.array_equal(node[:, 2:], pos)
        assert np.array_equal(td["next", "landmark_pos"][b, -1].numpy(), lm)
    assert (td["next", "agents", "node_state"][..., :2] != 0).any()  # velocities do move


def test_partial_reset_touches_only_the_masked_env():
    env = make_env("simple_spread", num_envs=3, seed=0)
    td = env.rollout(5, break_when_any_done=False)
    before = td["next"][:, -1].clone()
    mask = torch.tensor([[False], [True], [False]])
    after = env.reset(before.clone().set("_reset", mask))
    keep = torch.tensor([0, 2])
    for key in [("agents", "observation"), ("agents", "episode_reward")]:
        torch.testing.assert_close(after[key][keep], before[key][keep])
    assert not torch.equal(after["agents", "observation"][1], before["agents", "observation"][1])
    assert (after["agents", "episode_reward"][1] == 0).all()


def test_same_seed_same_rollout_and_render():
    torch.manual_seed(0)
    a = make_env("simple_spread", num_envs=2, seed=5).rollout(4)
    torch.manual_seed(0)
    b = make_env("simple_spread", num_envs=2, seed=5).rollout(4)
    assert torch.equal(a["next", "agents", "observation"], b["next", "agents", "observation"])
    frame = make_env("simple_tag", seed=0).render()
    assert frame.shape == (700, 700, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 2
