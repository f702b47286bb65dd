"""n-step returns and reward scale: against a hand computation across episode ends."""

import pytest
import torch
from tensordict import TensorDict

from marl_gn import keys
from marl_gn.config import RecipeError, check_control
from marl_gn.control.returns import NStepReturns, build_returns
from marl_gn.modules import keys as mkeys

GAMMA, N = 0.5, 3
GROUPS = {"agents": 2, "adversaries": 1}
# env 0: two truncated episodes (t 0-1, 2-3); env 1: terminated at t = 2, a new one at t = 3
TRUNCATED = [[0, 1, 0, 1], [0, 0, 0, 1]]
TERMINATED = [[0, 0, 0, 0], [0, 0, 1, 0]]


def _flag(rows, n=None):
    x = torch.tensor(rows, dtype=torch.bool).unsqueeze(-1)  # [env, time, 1]
    return x if n is None else x.unsqueeze(-2).expand(2, 4, n, 1).clone()


def _batch():
    """A collected batch [env 2, time 4] with two groups; every number tells where it is from."""
    trunc, term = _flag(TRUNCATED), _flag(TERMINATED)
    e, t = torch.meshgrid(torch.arange(2.0), torch.arange(4.0), indexing="ij")
    where = (10 * e + t)[..., None, None]  # [env, time, 1, 1]
    td = TensorDict({}, [2, 4])
    for name, n in GROUPS.items():
        agent = torch.arange(n, dtype=torch.float32).reshape(1, 1, n, 1)
        td[name, keys.OBSERVATION] = where + 0.1 * agent
        td[keys.NEXT, name, keys.OBSERVATION] = where + 1 + 0.1 * agent  # s_{t+1}
        td[keys.NEXT, name, mkeys.GN_HIDDEN] = (where + 0.1 * agent).expand(2, 4, n, 3).clone()
        td[keys.NEXT, name, keys.REWARD] = 100 * e[..., None, None] + t[..., None, None] + agent + 1
        td[keys.NEXT, name, keys.TERMINATED] = _flag(TERMINATED, n)
        td[keys.NEXT, name, keys.TRUNCATED] = _flag(TRUNCATED, n)
        td[keys.NEXT, name, keys.DONE] = _flag(TERMINATED, n) | _flag(TRUNCATED, n)
    td[keys.NEXT, keys.TERMINATED], td[keys.NEXT, keys.TRUNCATED] = term, trunc
    td[keys.NEXT, keys.DONE] = term | trunc
    return td


def _by_hand(td, group):
    """Loops over environments, times and steps: the n-step return, steps and source index."""
    reward = td[keys.NEXT, group, keys.REWARD]
    done = td[keys.NEXT, keys.DONE].squeeze(-1)
    ret, steps, source = torch.zeros_like(reward), torch.zeros(2, 4, dtype=torch.long), {}
    for e in range(2):
        for t in range(4):
            k = 0
            while True:
                ret[e, t] += GAMMA**k * reward[e, t + k]
                k += 1
                if k == N or done[e, t + k - 1]:  # n steps, or the episode ended at t + k - 1
                    break
            steps[e, t], source[e, t] = k, t + k - 1
    return ret, steps, source


def test_n_step_returns_match_a_hand_computation_across_episode_ends():
    batch = _batch()
    before = batch.clone()
    out = NStepReturns(list(GROUPS), n_step=N, gamma=GAMMA)(batch)
    assert (batch == before).all() and set(batch.keys(True, True)) == set(before.keys(True, True))
    for group, n in GROUPS.items():
        ret, steps, source = _by_hand(before, group)
        assert torch.allclose(out[keys.NEXT, group, keys.REWARD], ret)
        stored = out[group, mkeys.STEPS_TO_NEXT_OBS]
        assert stored.shape == (2, 4, n, 1) and stored.dtype == torch.long
        assert torch.equal(stored, steps[..., None, None].expand(2, 4, n, 1))
        for (e, t), s in source.items():
            for leaf in (keys.OBSERVATION, mkeys.GN_HIDDEN, keys.TERMINATED, keys.DONE):
                key = (keys.NEXT, group, leaf)
                assert torch.equal(out[key][e, t], before[key][e, s]), (key, e, t)
            assert torch.equal(
                out[group, keys.OBSERVATION][e, t], before[group, keys.OBSERVATION][e, t]
            )
    # the cases by name: env 0, t 0 ends at the truncation at t 1 and bootstraps from s_2 with
    # gamma^2; env 1, t 0 ends at the termination at t 2 (no bootstrap); no return mixes episodes
    r = before[keys.NEXT, "agents", keys.REWARD][..., 0, 0]
    assert out[keys.NEXT, "agents", keys.REWARD][0, 0, 0, 0] == r[0, 0] + GAMMA * r[0, 1]
    assert out[keys.NEXT, "agents", keys.OBSERVATION][0, 0, 0, 0] == 2  # s_2 of env 0
    assert (
        out[keys.NEXT, "agents", keys.REWARD][1, 0, 0, 0]
        == r[1, 0] + 0.5 * r[1, 1] + 0.25 * r[1, 2]
    )
    assert out[keys.NEXT, "agents", keys.TERMINATED][1, :3].all()
    assert not out[keys.NEXT, "agents", keys.TERMINATED][0].any()
    assert out[keys.NEXT, keys.DONE][1, 0] and out[keys.NEXT, keys.TERMINATED][1, 1]
    assert not {"gamma", "nonterminal", "steps_to_next_obs"} & set(out.keys())
    assert out.get((keys.NEXT, "original_reward"), None) is None


def test_reward_scale_scales_the_stored_rewards_only():
    batch = _batch()
    reward = batch[keys.NEXT, "agents", keys.REWARD].clone()
    out = NStepReturns(list(GROUPS), reward_scale=0.25)(batch)
    assert torch.equal(out[keys.NEXT, "agents", keys.REWARD], 0.25 * reward)
    assert torch.equal(batch[keys.NEXT, "agents", keys.REWARD], reward)  # the batch as collected
    assert out.get(("agents", mkeys.STEPS_TO_NEXT_OBS), None) is None  # n_step 1: one step
    both = NStepReturns(list(GROUPS), n_step=N, gamma=GAMMA, reward_scale=0.25)(batch)
    plain = NStepReturns(list(GROUPS), n_step=N, gamma=GAMMA)(batch)
    assert torch.allclose(
        both[keys.NEXT, "agents", keys.REWARD], 0.25 * plain["next", "agents", "reward"]
    )


def test_the_critic_target_discounts_by_gamma_to_the_steps_taken(built, rollout):
    """y = R + gamma^m (1 - terminated) Q'(s_{t+m}, mu'(s_{t+m})) with the loss's own estimator."""
    cfg, algo, _ = built("gn_maddpg", "control.n_step=3", "control.gamma=0.9")
    collected = rollout(cfg, algo, frames=100)  # [env 2, time 50]: 2 episodes each
    batch = build_returns(cfg, algo.groups)(collected).reshape(-1)
    batch.get((keys.NEXT, "agents", keys.TERMINATED))[::7] = True  # some terminated transitions
    loss = algo.losses["agents"]
    with torch.no_grad():
        target = loss.value_estimator.value_estimate(batch.clone())
        nxt = batch.get(keys.NEXT).clone()  # s_{t+m} with the hidden graph read there
        with loss.target_actor_network_params.to_module(loss.actor_network):
            loss.actor_network(nxt)
        with loss.target_value_network_params.to_module(loss.value_network):
            q_next = loss.value_network(nxt).get(("agents", mkeys.STATE_ACTION_VALUE))
    steps = batch.get(("agents", mkeys.STEPS_TO_NEXT_OBS))
    live = ~batch.get((keys.NEXT, "agents", keys.TERMINATED))
    expected = batch.get((keys.NEXT, "agents", keys.REWARD)) + 0.9**steps * live * q_next
    assert torch.allclose(target, expected, atol=1e-6)
    assert set(steps.unique().tolist()) == {1, 2, 3}


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        (["control.n_step=3", "control.gamma=0"], "gamma > 0"),
        (
            ["control.algorithm=gn_maddpg", "control.n_step=2", "control.embedding.aux_weight=1"],
            "aux_weight",
        ),
    ],
)
def test_n_step_refuses_what_it_cannot_honour(tiny, overrides, match):
    with pytest.raises(RecipeError, match=match) as err:
        check_control(tiny(*overrides))
    assert err.value.key == "control.n_step"


def test_off_stores_the_batch_as_collected(tiny):
    assert build_returns(tiny(), ["agents"]) is None


def test_the_buffer_holds_scaled_rewards_while_the_logged_return_is_the_task_s(
    tiny, rollout, tmp_path
):
    from marl_gn.control import trainer

    cfg = tiny("control.reward_scale=0.5", "control.warmup_frames=1000")  # collect, no update
    run = trainer.build_training(cfg, tmp_path)
    batch = rollout(cfg, run.algo, frames=50)  # [env 2, time 25]: one whole episode each
    metrics = trainer._learn(run, batch, started=0.0)
    reward = batch.get((keys.NEXT, "agents", keys.REWARD))
    stored = run.buffer.storage[:50].get((keys.NEXT, "agents", keys.REWARD))
    assert torch.equal(stored, 0.5 * reward.reshape(50, 3, 1))
    episode = reward.sum(1).mean().item()  # an episode's return in the task's units
    assert metrics["train/episode_return"] == pytest.approx(episode, rel=1e-5)


def _episodes(scale: float, seed: int) -> TensorDict:
    """``[env 4, time 5, N 3, 1]`` rewards of size ``scale``, one whole episode per env."""
    g = torch.Generator().manual_seed(seed)
    done = torch.zeros(4, 5, 1, dtype=torch.bool)
    done[:, -1] = True
    reward = scale * torch.randn(4, 5, 3, 1, generator=g)
    return TensorDict({"next": {"done": done, ("agents", "reward"): reward}}, [4, 5])


def test_running_return_scale_merges_batches_exactly_and_normalizes_any_scale():
    from marl_gn.control.diagnostics import discounted_returns
    from marl_gn.control.returns import ReturnScale

    scale = ReturnScale(["agents"], gamma=0.9)
    batches = [_episodes(100.0, s) for s in range(3)]
    outs = [scale(b) for b in batches]
    every = torch.cat(
        [
            discounted_returns(b["next", "agents", "reward"], b["next", "done"][..., None], 0.9)
            for b in batches
        ]
    ).double()
    count, mean, _ = scale.agents_stats.tolist()
    assert count == every.numel() and mean == pytest.approx(every.mean().item())
    assert scale.std("agents").item() == pytest.approx(every.std(unbiased=False).item())
    last = outs[-1]["next", "agents", "reward"]
    torch.testing.assert_close(
        last, batches[-1]["next", "agents", "reward"] / scale.std("agents").float()
    )
    assert batches[-1]["next", "agents", "reward"].abs().mean() > 50  # the batch is not changed
    restored = ReturnScale(["agents"], gamma=0.9)
    restored.load_state_dict(scale.state_dict())
    assert restored.std("agents") == scale.std("agents")


def test_return_norm_is_part_of_the_learners_state_and_scales_what_the_buffer_stores(
    tiny, rollout, tmp_path
):
    from marl_gn.control import trainer

    plain = trainer.build_training(tiny(), tmp_path / "plain")
    assert plain.algo.return_scale is None
    assert not any(k.startswith("return_scale") for k in plain.algo.state_dict())
    cfg = tiny("control.return_norm=running", "control.warmup_frames=1000")
    run = trainer.build_training(cfg, tmp_path / "run")
    assert "return_scale.agents_stats" in run.algo.state_dict()  # saved and resumed with it
    batch = rollout(cfg, run.algo, frames=50)
    trainer._learn(run, batch, started=0.0)
    std = run.algo.return_scale.std("agents")
    assert run.algo.return_scale.agents_stats[0] == 50 * 3 and std > 0
    reward = batch.get((keys.NEXT, "agents", keys.REWARD))
    stored = run.buffer.storage[:50].get((keys.NEXT, "agents", keys.REWARD))
    torch.testing.assert_close(stored, reward.reshape(50, 3, 1) / std.float())
