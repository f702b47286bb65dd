"""VMAS backend: agreement with raw VMAS, simulator state, resets, frames (skipped without vmas)."""

import numpy as np
import pytest
import torch

from marl_gn.envs import make_env

vmas = pytest.importorskip("vmas", reason="vmas is not installed (optional extra)")


def test_matches_raw_vmas_for_same_seed_and_actions():
    env = make_env("simple_spread", backend="vmas", num_agents=3, num_envs=4, seed=2)
    raw = vmas.make_env(
        "simple_spread", num_envs=4, continuous_actions=True, max_steps=25, seed=2, n_agents=3
    )
    raw_obs = raw.reset(seed=2)
    td = env.reset()
    torch.testing.assert_close(td["agents", "observation"], torch.stack(raw_obs, 1))
    for _ in range(3):
        act = torch.rand(4, 3, 2) * 2 - 1
        td["agents", "action"] = act
        td = env.step(td)
        raw_obs, rews, _, _ = raw.step(list(act.unbind(1)))
        torch.testing.assert_close(td["next", "agents", "observation"], torch.stack(raw_obs, 1))
        torch.testing.assert_close(td["next", "agents", "reward"][..., 0], torch.stack(rews, 1))
        td = td["next"]


def test_node_state_is_simulator_state():
    env = make_env("simple_tag", backend="vmas", num_envs=5, seed=0)
    td = env.rollout(3)
    agents = env.sim.agents
    node = torch.cat([td["next", g, "node_state"][:, -1] for g in env.groups], dim=1)
    torch.testing.assert_close(node[..., :2], torch.stack([a.state.vel for a in agents], 1))
    torch.testing.assert_close(node[..., 2:], torch.stack([a.state.pos for a in agents], 1))
    lm = torch.stack([x.state.pos for x in env.sim.world.landmarks], 1)
    torch.testing.assert_close(td["next", "landmark_pos"][:, -1], lm)


def test_partial_reset_touches_only_the_masked_env():
    env = make_env("simple_spread", backend="vmas", num_envs=3, seed=0)
    td = env.rollout(4)
    before = td["next"][:, -1].clone()
    after = env.reset(before.clone().set("_reset", torch.tensor([[True], [False], [False]])))
    torch.testing.assert_close(
        after["agents", "node_state"][1:], before["agents", "node_state"][1:]
    )
    assert not torch.equal(after["agents", "node_state"][0], before["agents", "node_state"][0])
    assert (after["agents", "episode_reward"][0] == 0).all()
    assert (after["agents", "node_state"][0, :, :2] == 0).all()


def test_render_headless():
    frame = make_env("simple_spread", backend="vmas", num_envs=2, seed=0).render(env_index=1)
    assert frame.shape == (700, 700, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 2


def test_unknown_task_kwarg_is_an_error():
    with pytest.raises(ValueError, match="task_kwargs"):
        make_env("simple_spread", backend="vmas", local_ratio=0.5)
