"""``control.imitation``: the actors learn the scripted rule's actions before RL starts."""

import pytest
import torch

from marl_gn import keys
from marl_gn.control import train
from marl_gn.control.algorithm import build_algorithm
from marl_gn.control.builders import build_env
from marl_gn.control.imitation import LABEL, imitate
from marl_gn.envs import UnclaimedLandmarkPolicy

G = keys.AGENTS
IMITATE = [
    "control.imitation.policy=unclaimed_landmark",
    "control.imitation.frames=400",
    "control.imitation.updates=150",
    "control.imitation.lr=0.01",
]


@pytest.mark.parametrize("algorithm", ["maddpg", "gn_maddpg"])
def test_the_actors_act_closer_to_the_rule_and_the_targets_follow(tiny, algorithm):
    torch.manual_seed(0)
    cfg = tiny(f"control.algorithm={algorithm}", "control.policy_obs=local", *IMITATE)
    env = build_env(cfg)
    algo = build_algorithm(cfg, env)
    if algo.embedding is not None:
        from marl_gn.modules import gn_hidden_primer

        env.append_transform(gn_hidden_primer(algo.groups, algo.embedding.hidden_size, 2))
    critic_before = [p.clone() for p in algo.critic_parameters(G)]
    out = imitate(cfg, algo, env)
    assert out["train/imitation/frames"] >= 400
    assert out["train/imitation/loss"] < 0.5 * out["train/imitation/loss_start"]
    # on fresh states the policy's actions are nearer the rule's than the untrained policy's
    rule = UnclaimedLandmarkPolicy.for_env(env.base_env)
    td = env.reset()
    want = rule(td.clone()).get((G, keys.ACTION))
    got = algo.policy(td.clone()).get((G, keys.ACTION))
    torch.manual_seed(0)
    fresh = build_algorithm(cfg, build_env(cfg)).policy(td.clone()).get((G, keys.ACTION))
    assert (got - want).square().mean() < (fresh - want).square().mean()
    loss = algo.losses[G]
    for online, target in zip(
        loss.actor_network_params.values(True, True),
        loss.target_actor_network_params.values(True, True),
        strict=True,
    ):
        assert torch.equal(online, target)
    assert all(
        torch.equal(a, b) for a, b in zip(critic_before, algo.critic_parameters(G), strict=True)
    )
    assert (G, LABEL) not in algo.policy.out_keys


def test_a_run_with_imitation_trains_and_logs_it(tiny, tmp_path):
    cfg = tiny("control.policy_obs=local", *IMITATE)
    result = train(cfg, tmp_path)
    assert result.frames == cfg.control.total_frames
    from marl_gn.runs import read_metrics

    metrics = read_metrics(tmp_path)
    ((step, start),) = metrics["train/imitation/loss_start"]
    ((_, end),) = metrics["train/imitation/loss"]
    assert step == 0 and end < start
