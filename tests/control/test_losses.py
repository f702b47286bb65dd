"""The losses' meaning: whose actor Q_i trains, the TD target, what the actor loss reaches."""

import pytest
import torch

from marl_gn import keys
from marl_gn.modules import keys as mkeys


def _agent_grads(params) -> torch.Tensor:
    """Per-agent gradient norm of stacked per-agent parameters ``[N, ...]``, ``[N]``."""
    norms = [p.grad.flatten(1).norm(dim=1) for p in params if p.grad is not None]
    return torch.stack(norms).sum(0)


VIEWS = {
    "maddpg": ("maddpg",),
    "gn_on_actions": ("gn_maddpg", "control.embedding.inputs=node_state_action"),
}


@pytest.mark.parametrize("view", VIEWS)
@pytest.mark.parametrize(("update", "reaches_others"), [("own", False), ("joint", True)])
def test_q_i_trains_actor_i_only_with_own_actions(built, view, update, reaches_others):
    """openai/maddpg: Q_i at (a_i from the policy, a_-i replayed) trains actor i alone; TorchRL's
    joint recomputation also sends it to the other agents' actors. With a GN embedding on
    actions, the joint actions reach Q_i through E_i."""
    algorithm, *extra = VIEWS[view]
    _, algo, batch = built(
        algorithm, *extra, "control.share_params=false", f"control.actor_update={update}"
    )
    loss = algo.losses[keys.AGENTS]
    loss_actor, _ = loss.loss_actor(batch.clone())  # [B, N]: -Q_i per agent
    assert loss_actor.shape[-1] == 3
    loss_actor[..., 1].sum().backward()
    grads = _agent_grads(algo.actor_parameters(keys.AGENTS))
    assert grads[1] > 0
    assert bool((grads[[0, 2]] > 0).all()) == reaches_others


def test_the_own_action_actor_loss_is_ddpg_losss_where_q_i_reads_a_i_alone(built):
    """With the ddpg view Q_i reads a_i alone, so openai/maddpg's actor loss (a copy of
    DDPGLoss.loss_actor that replays a_-i) and TorchRL's give the same numbers, to the bit."""
    from torchrl.objectives import DDPGLoss

    from marl_gn.control.losses import OwnActionDDPGLoss

    _, own, batch = built("ddpg", "control.actor_update=own")
    _, joint, _ = built("ddpg", "control.actor_update=joint")
    a, b = own.losses[keys.AGENTS], joint.losses[keys.AGENTS]
    assert isinstance(a, OwnActionDDPGLoss) and type(b) is DDPGLoss
    got, expected = a.loss_actor(batch.clone())[0], b.loss_actor(batch.clone())[0]
    assert got.shape == expected.shape == (*batch.shape, 3)
    assert torch.equal(got, expected)


def test_own_actions_leave_the_value_loss_as_it_is(built):
    _, own, batch = built("maddpg", "control.actor_update=own")
    _, joint, _ = built("maddpg", "control.actor_update=joint")
    a, b = own.losses[keys.AGENTS], joint.losses[keys.AGENTS]
    assert torch.equal(a(batch.clone())["loss_value"], b(batch.clone())["loss_value"])


@pytest.mark.parametrize("algorithm", ["ddpg", "maddpg", "gn_maddpg"])
def test_td_target_bootstraps_on_truncation_not_on_termination(built, algorithm):
    cfg, algo, batch = built(algorithm)
    g = keys.AGENTS
    batch = batch.clone()
    n = batch.shape[0]
    terminated = torch.zeros(n, 3, 1, dtype=torch.bool)
    terminated[: n // 3] = True  # ended by the task: no bootstrap
    done = terminated.clone()
    done[n // 3 : 2 * n // 3] = True  # truncated (time limit): bootstrap
    batch.set((keys.NEXT, g, keys.TERMINATED), terminated)
    batch.set((keys.NEXT, g, keys.DONE), done)
    loss = algo.losses[g]
    target = loss(batch.clone())["target_value"]  # [B, N]

    nxt = batch.get(keys.NEXT).clone()
    with torch.no_grad():
        with loss.target_actor_network_params.to_module(loss.actor_network):
            loss.actor_network(nxt)
        with loss.target_value_network_params.to_module(loss.value_network):
            loss.value_network(nxt)
    q_next = nxt.get((g, mkeys.STATE_ACTION_VALUE)).squeeze(-1)
    reward = batch.get((keys.NEXT, g, keys.REWARD)).squeeze(-1)
    expected = reward + cfg.control.gamma * (~terminated.squeeze(-1)) * q_next
    torch.testing.assert_close(target, expected, rtol=1e-5, atol=1e-5)
    truncated = slice(n // 3, 2 * n // 3)
    assert (target[truncated] - reward[truncated]).abs().min() > 0  # bootstrapped there
    torch.testing.assert_close(target[: n // 3], reward[: n // 3])


def test_the_actor_loss_gives_no_gradient_to_the_gn_module(built):
    _, algo, batch = built("gn_maddpg", "control.embedding.mode=joint")
    loss = algo.losses[keys.AGENTS]
    loss_actor, _ = loss.loss_actor(batch.clone())
    loss_actor.sum().backward()
    assert algo.embedding_parameters()
    assert all(p.grad is None or not p.grad.any() for p in algo.embedding_parameters())
    assert any(p.grad is not None and p.grad.any() for p in algo.actor_parameters(keys.AGENTS))
    # ...while the critic loss does train it (joint mode)
    loss.loss_value(batch.clone())[0].sum().backward()
    assert any(p.grad is not None and p.grad.any() for p in algo.embedding_parameters())


def test_cross_group_maddpg_targets_equal_a_hand_computation():
    """simple_tag: a critic of each group sees both groups; its target uses both groups' target
    actors at t + 1 (written first by write_next_target_actions), not the replayed next actions."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from marl_gn.config import load_recipe
    from marl_gn.control.algorithm import build_algorithm
    from marl_gn.control.builders import build_env
    from marl_gn.envs import RandomPolicy

    torch.manual_seed(0)
    cfg = load_recipe(
        "tag_maddpg",
        ["env.num_envs=2", "control.frames_per_batch=50", "control.network.num_cells=16"],
    )
    env = build_env(cfg)
    algo = build_algorithm(cfg, env)
    assert len(algo.groups) == 2
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        batch = env.rollout(10, RandomPolicy(env.action_spec), break_when_any_done=False)
    batch = batch.reshape(-1)
    # a replayed next action is what a missing write would leave: make it obviously wrong
    for g in algo.groups:
        batch.set((keys.NEXT, g, keys.ACTION), torch.full_like(batch.get((g, keys.ACTION)), 0.5))

    nxt = batch.get(keys.NEXT).clone()
    with torch.no_grad():
        for loss in algo.losses.values():  # every group's target action at t + 1, by hand
            with loss.target_actor_network_params.to_module(loss.actor_network):
                loss.actor_network(nxt)
    stale = batch.clone()
    algo.write_next_target_actions(batch)
    for g, loss in algo.losses.items():
        hand = nxt.clone()
        with torch.no_grad(), loss.target_value_network_params.to_module(loss.value_network):
            loss.value_network(hand)
        q_next = hand.get((g, mkeys.STATE_ACTION_VALUE)).squeeze(-1)
        reward = batch.get((keys.NEXT, g, keys.REWARD)).squeeze(-1)
        alive = ~batch.get((keys.NEXT, g, keys.TERMINATED)).squeeze(-1)
        expected = reward + cfg.control.gamma * alive * q_next
        torch.testing.assert_close(loss(batch.clone())["target_value"], expected)
        assert not torch.allclose(loss(stale.clone())["target_value"], expected)
