"""simple_spread's difference rewards (``credit="difference"``) on the torch backend."""

import dataclasses

import pytest
import torch

from marl_gn import keys
from marl_gn.config import RecipeConfig
from marl_gn.control.evaluation import scored_recipe
from marl_gn.envs.torch_env import TorchMPEEnv


def _coverage(pos: torch.Tensor, landmarks: torch.Tensor) -> torch.Tensor:
    """mpe2's global reward ``-sum_l min_j |p_j - q_l|`` of ``[B, A, 2]`` agents, ``[B]``."""
    return -torch.cdist(landmarks, pos).amin(-1).sum(-1)


def _step(num_agents: int, seed: int, **kw) -> tuple[TorchMPEEnv, torch.Tensor]:
    env = TorchMPEEnv("simple_spread", num_agents=num_agents, num_envs=16, seed=seed, **kw)
    td = env.reset()
    torch.manual_seed(seed)
    td[keys.AGENTS, keys.ACTION] = torch.rand(16, num_agents, 5)
    return env, env.step(td)["next"][keys.AGENTS, keys.REWARD].squeeze(-1)


@pytest.mark.parametrize("num_agents", [2, 3, 7])
def test_difference_reward_is_the_shared_reward_minus_it_without_the_agent(num_agents):
    env, got = _step(num_agents, 1, credit="difference", local_ratio=0.0)
    pos, lm = env.world.pos, env.world.landmark_pos
    full = _coverage(pos, lm)
    for i in range(num_agents):  # the definition, one agent at a time
        others = torch.cat([pos[:, :i], pos[:, i + 1 :]], 1)
        want = full - _coverage(others, lm)
        torch.testing.assert_close(got[:, i], want.float(), rtol=1e-5, atol=1e-6)
    assert (got >= 0).all() and (got == 0).any()  # an agent nearest to no landmark gets 0


def test_shared_credit_is_mpe2s_reward_and_the_local_part_is_kept():
    _, default = _step(4, 2)
    _, shared = _step(4, 2, credit="shared")
    assert torch.equal(default, shared)
    _, coverage = _step(4, 2, local_ratio=0.0)
    assert torch.equal(coverage, coverage[:, :1].expand(-1, 4))  # one value for every agent
    env, diff = _step(4, 2, credit="difference")  # local_ratio 0.5: half coverage, half hits
    _, diff_only = _step(4, 2, credit="difference", local_ratio=0.0)
    hits = env.world.geometry().touch_counts.float()
    torch.testing.assert_close(diff, 0.5 * diff_only - 0.5 * hits)


def test_difference_reward_of_agent_i_moves_with_its_position_as_the_shared_one_does():
    # agent 0 steps towards its landmark: its difference reward rises as the shared one does
    pos = torch.tensor([[[0.0, 0.0], [2.0, 0.0], [-2.0, 0.0]]])
    near = torch.tensor([[[0.5, 0.0], [2.0, 0.3], [-2.0, 0.3]]])
    rewards = {}
    for credit in ("shared", "difference"):
        for x in (0.0, 0.2):
            env = TorchMPEEnv("simple_spread", num_agents=3, seed=0, credit=credit, local_ratio=0)
            td = env.set_state(
                pos=pos + torch.tensor([x, 0.0]) * torch.eye(3)[:, :1],
                vel=torch.zeros(1, 3, 2),
                landmark_pos=near,
            )
            td[keys.AGENTS, keys.ACTION] = torch.zeros(1, 3, 5)
            rewards[credit, x] = env.step(td)["next"][keys.AGENTS, keys.REWARD].view(3)
    gain = {c: rewards[c, 0.2] - rewards[c, 0.0] for c in ("shared", "difference")}
    assert float(gain["shared"][0]) == pytest.approx(0.2, abs=1e-5)
    torch.testing.assert_close(gain["difference"][0], gain["shared"][0])


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"credit": "team"}, "credit must be one of"),
        ({"credit": "difference", "N": 1}, "at least 2 agents"),
        ({"coverage": "max"}, "coverage must be one of"),
    ],
)
def test_bad_credit_is_refused(kw, match):
    n = kw.pop("N", 3)
    with pytest.raises(ValueError, match=match):
        TorchMPEEnv("simple_spread", num_agents=n, **kw)


@pytest.mark.parametrize("credit", ["shared", "difference"])
def test_mean_coverage_divides_the_global_part_by_the_number_of_landmarks(credit):
    for n in (3, 6):
        kw = {"credit": credit, "local_ratio": 0.5}
        env, summed = _step(n, 3, **kw)
        _, mean = _step(n, 3, coverage="mean", **kw)
        hits = env.world.geometry().touch_counts.float()
        torch.testing.assert_close(mean + 0.5 * hits, (summed + 0.5 * hits) / n)


def test_a_steps_reward_does_not_depend_on_its_action():
    """Why the default-action form of difference rewards is not offered: p' = p + v dt reads
    the velocity from before the step, so agent i at a default action changes no reward."""
    env = TorchMPEEnv("simple_spread", num_agents=4, num_envs=8, seed=5)
    env.reset()
    w = env.world
    start = {"pos": w.pos.clone(), "vel": torch.randn_like(w.vel), "landmark_pos": w.landmark_pos}
    rewards = []
    for action in (torch.rand(8, 4, 5), torch.zeros(8, 4, 5)):
        td = env.set_state(**{k: v.clone() for k, v in start.items()})
        td[keys.AGENTS, keys.ACTION] = action
        rewards.append(env.step(td)["next"][keys.AGENTS, keys.REWARD])
    assert torch.equal(rewards[0], rewards[1])
    assert not torch.equal(w.vel, start["vel"])  # the step did move the world


def test_credit_is_a_torch_option(tmp_path):
    from marl_gn.envs import make_env

    with pytest.raises(ValueError, match="option of the torch backend"):
        make_env("simple_spread", num_agents=3, backend="pettingzoo", credit="difference")


def test_evaluation_scores_the_tasks_own_reward():
    cfg = RecipeConfig()
    cfg.env.task_kwargs = {"credit": "difference", "coverage": "mean", "local_ratio": 0.2}
    scored = scored_recipe(cfg)
    assert scored.env.task_kwargs == {"credit": "shared", "coverage": "sum", "local_ratio": 0.2}
    assert cfg.env.task_kwargs["credit"] == "difference"  # the recipe itself is not changed
    plain = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, task_kwargs={}))
    assert scored_recipe(plain) is plain


def test_the_evaluator_steps_the_shared_reward_of_a_difference_recipe():
    from marl_gn.control.evaluation import Evaluator

    cfg = RecipeConfig()
    cfg.env.backend, cfg.env.num_agents = "torch", 3
    cfg.env.task_kwargs = {"credit": "difference"}
    evaluator = Evaluator(cfg, episodes=2)
    assert evaluator.env.base_env.world.spec.credit == "shared"
