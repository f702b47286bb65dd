"""Diagnostics: hand-computed on tiny batches, and they change nothing of the training."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from marl_gn import keys
from marl_gn.control.builders import build_optimizers
from marl_gn.control.diagnostics import (
    action_stats,
    critic_values,
    discounted_returns,
    exploration_scales,
    overestimation,
)
from marl_gn.control.evaluation import Evaluator
from marl_gn.control.update import update_step


def test_action_stats_by_hand():
    low, high = torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 2.0])
    a = torch.tensor([[[-0.9995, 1.0], [0.5, 1.9995]], [[0.0, 1.5], [1.0, 0.0]]])  # [B=2, N=2, 2]
    out = action_stats(a, low, high)
    assert out["action_saturation"] == pytest.approx(4 / 8)  # -0.9995, 1.9995, 1.0, 0.0
    comp0, comp1 = a[..., 0].flatten(), a[..., 1].flatten()
    assert out["action_mean"] == pytest.approx(float(comp0.mean() + comp1.mean()) / 2)
    assert out["action_std"] == pytest.approx(float(comp0.std() + comp1.std()) / 2)


def test_discounted_returns_restart_at_an_episode_end():
    reward = torch.tensor([[1.0, 2.0, 3.0, 4.0]]).unsqueeze(-1)  # [B=1, T=4, N=1]
    done = torch.tensor([[False, True, False, True]]).unsqueeze(-1)
    ret = discounted_returns(reward, done, 0.5).flatten().tolist()
    assert ret == [1 + 0.5 * 2, 2.0, 3 + 0.5 * 4, 4.0]


def test_overestimation_compares_q_with_the_truncated_return():
    rollout = TensorDict(
        {
            ("next", "agents", "reward"): torch.ones(2, 3, 2, 1),  # [K=2, T=3, N=2, 1]
            ("next", "done"): torch.tensor([False, False, True]).expand(2, 3).unsqueeze(-1),
        },
        [2, 3],
    )
    out = overestimation(rollout, {"agents": lambda td: torch.full((2, 2), 2.0)}, gamma=0.5)
    returns = [1.75, 1.5, 1.0]  # 1 + 0.5 (1 + 0.5), 1 + 0.5, 1
    assert out["eval/agents/q"] == 2.0
    assert out["eval/agents/mc_return"] == pytest.approx(sum(returns) / 3)
    assert out["eval/agents/q_minus_return"] == pytest.approx(2.0 - sum(returns) / 3)


GUMBEL = ["control.action=gumbel_softmax", "control.exploration.kind=none"]


@pytest.mark.parametrize(("algorithm", "overrides"), [("gn_maddpg", []), ("maddpg", GUMBEL)])
def test_diagnostics_change_no_number_of_the_update_and_draw_nothing(built, algorithm, overrides):
    results = []
    for diagnostics in (False, True):
        cfg, algo, batch = built(algorithm, *overrides)  # seeded: the same every time
        torch.manual_seed(1)
        metrics, priority = update_step(
            algo, build_optimizers(cfg, algo), batch, max_grad_norm=0.5, diagnostics=diagnostics
        )
        results.append((algo.state_dict(), metrics, priority, torch.rand(3)))
    (plain, m0, p0, r0), (diag, m1, p1, r1) = results
    assert all(torch.equal(plain[k], diag[k]) for k in plain) and torch.equal(p0, p1)
    assert torch.equal(r0, r1)  # no random number drawn (the Gumbel actor samples otherwise)
    assert {k: v for k, v in m1.items() if k in m0} == m0
    assert {"train/agents/action_saturation", "train/agents/critic_grad_norm"} <= set(m1) - set(m0)


def test_diagnostics_against_the_networks_by_hand(built):
    cfg, algo, batch = built("gn_maddpg", "control.critic_lr=0.001")
    q_before = critic_values(algo)["agents"](batch).mean()
    big = 1e9  # no clipping: the gradients stay as backward left them, and are kept after it
    metrics, _ = update_step(
        algo, build_optimizers(cfg, algo), batch.clone(), max_grad_norm=big, diagnostics=True
    )

    def norm(params):
        grads = [p.grad.norm() for p in params if p.grad is not None]  # as clip_grad_norm_
        return float(torch.linalg.vector_norm(torch.stack(grads)))

    assert metrics["train/agents/actor_grad_norm"] == pytest.approx(
        norm(algo.actor_parameters("agents")), rel=1e-5
    )
    assert metrics["train/agents/critic_grad_norm"] == pytest.approx(
        norm(algo.critic_parameters("agents")), rel=1e-5
    )
    assert metrics["train/embedding/grad_norm"] == pytest.approx(
        norm(algo.embedding_parameters()), rel=1e-5
    )
    assert metrics["train/agents/q"] == pytest.approx(float(q_before), rel=1e-5)
    assert metrics["train/agents/td_error"] == pytest.approx(metrics["train/td_error"])
    actor = algo.losses["agents"].actor_network  # the policy after the update, on the batch
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        action = actor(batch.select(*actor.in_keys))["agents", "action"]
    stats = action_stats(action, 0.0, 1.0)  # mpe2's box
    for name, value in stats.items():
        assert metrics[f"train/agents/{name}"] == pytest.approx(float(value), abs=1e-6)


@pytest.mark.parametrize(("kind", "scale"), [("gaussian", 0.3), ("ou", 0.3), ("none", None)])
def test_exploration_scale_is_the_noise_now(built, kind, scale):
    _, algo, _ = built("ddpg", f"control.exploration.kind={kind}")
    out = exploration_scales(algo)
    assert out.get("train/agents/exploration_scale") == pytest.approx(scale)
    if kind == "gaussian":  # annealed over control.exploration.annealing_frames
        algo.step_exploration(10)
        assert (
            out["train/agents/exploration_scale"]
            > exploration_scales(algo)["train/agents/exploration_scale"]
        )


def test_evaluation_reports_q_against_the_return_with_the_policy_actions(built):
    cfg, algo, _ = built("gn_maddpg")
    ev = Evaluator(cfg, hidden_size=algo.embedding.hidden_size)
    plain = ev.evaluate(algo.policy)
    out = ev.evaluate(algo.policy, critics=critic_values(algo))
    assert {k: out[k] for k in plain} == plain  # the rest of the evaluation is unchanged
    td = ev._rollout(algo.policy)  # the same episodes
    critic = algo.losses[keys.AGENTS].value_network  # recomputes E_t from the step's inputs
    q = []
    for t in range(td.shape[1]):  # each state with the policy's action, computed again
        state = td[:, t].select(("agents", "observation"), ("agents", "node_state"),
                                ("agents", "gn_hidden"), "landmark_pos")  # fmt: skip
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            q.append(critic(algo.policy(state))["agents", "state_action_value"].squeeze(-1))
    q = torch.stack(q, 1)
    assert out["eval/agents/q"] == pytest.approx(float(q.mean()), rel=1e-5)
    reward = td["next", "agents", "reward"].squeeze(-1)
    ret = discounted_returns(reward, td["next", "done"], cfg.control.gamma)
    assert out["eval/agents/mc_return"] == pytest.approx(float(ret.mean()))
    assert out["eval/agents/q_minus_return"] == pytest.approx(float((q - ret).mean()), abs=1e-5)
