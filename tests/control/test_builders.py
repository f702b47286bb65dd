"""The memory estimate made before training: the networks' weights and one update's critic inputs
against the real ones, and the one-line refusal that names the part that does not fit."""

import pytest

from marl_gn.control import builders
from marl_gn.control.builders import build_env, check_memory, network_bytes, update_bytes
from marl_gn.errors import ResourceError
from marl_gn.modules import EntityEncoder
from marl_gn.modules import keys as mkeys

ENTITY = ["control.policy_obs=entity", "control.critic_obs=entity", "control.entity.size=8"]


@pytest.mark.parametrize(
    ("algorithm", "inputs"),
    [("ddpg", []), ("maddpg", []), ("gn_maddpg", []), ("maddpg", ENTITY), ("gn_maddpg", ENTITY)],
)
def test_estimates_match_the_built_networks_and_critic_inputs(algorithm, inputs, built):
    cfg, algo, batch = built(algorithm, "env.num_agents=4", "control.share_params=false", *inputs)
    weights = sum(p.numel() for g in algo.groups for p in algo.actor_parameters(g))
    weights += sum(p.numel() for g in algo.groups for p in algo.critic_parameters(g))
    # the GN module's weights (a few hundred) are in neither, and left out of the estimate
    critics = [loss.value_network for loss in algo.losses.values()]
    encoders = {m for n in (algo, *critics) for m in n.modules() if isinstance(m, EntityEncoder)}
    assert len(encoders) == (2 if inputs else 0)
    weights -= sum(p.numel() for m in encoders for p in m.parameters())  # left out as well
    env = build_env(cfg)
    assert network_bytes(cfg, env) == pytest.approx(5 * 4 * weights, rel=0.1)
    # the critic input of the sampled rows, as the critic builds it
    (group,) = algo.groups
    out = algo.losses[group].value_network(batch[: cfg.control.batch_size].clone())
    rows = out.get((group, mkeys.CRITIC_INPUT)).numel()
    assert update_bytes(cfg, env) == 3 * 4 * rows


def test_maddpg_grows_with_n_squared_and_a_batch_that_does_not_fit_is_refused(tiny, monkeypatch):
    sizes = {}
    for n in (3, 30):
        cfg = tiny("control.algorithm=maddpg", f"env.num_agents={n}")
        sizes[n] = update_bytes(cfg, build_env(cfg))
    assert sizes[30] / sizes[3] > 100  # N^2 rows of a joint input that grows with N
    cfg = tiny("control.algorithm=maddpg", "env.num_agents=30", "control.batch_size=1000")
    env = build_env(cfg)
    monkeypatch.setattr(builders, "available_memory", lambda device: None)  # no check
    need = check_memory(cfg, env)
    assert need > update_bytes(cfg, env) > 0
    monkeypatch.setattr(builders, "available_memory", lambda device: need - 1)
    with pytest.raises(ResourceError) as err:
        check_memory(cfg, env)
    message = str(err.value)
    assert message.startswith("control.batch_size: training needs about")
    assert "one update's critic inputs" in message and "available" in message
