"""The builders: environments that cannot fit are refused before they are built (the estimates
themselves are tested in test_memory.py)."""

import pytest

from marl_gn.config import load_recipe
from marl_gn.control import builders, memory
from marl_gn.control.builders import build_env
from marl_gn.errors import ResourceError


def test_an_environment_that_cannot_fit_is_refused_before_it_is_built(monkeypatch):
    built = []
    real = builders.make_env
    monkeypatch.setattr(builders, "make_env", lambda *a, **kw: built.append(kw) or real(*a, **kw))
    monkeypatch.setattr(memory, "available_memory", lambda device: 2**30)
    cfg = load_recipe("quickstart", ["env.num_agents=100000"])
    with pytest.raises(ResourceError) as err:
        build_env(cfg)
    message = str(err.value)
    assert message.startswith("env.num_agents: building the environments needs about")
    assert "8 of 100000 agents observing 600000 numbers each" in message
    assert "cpu has 1.0 GiB available; lower env.num_agents or env.num_envs" in message
    assert not built
    # what fits is built as before; num_envs and num_agents are the overridden ones
    env = build_env(cfg, num_envs=2, num_agents=3)
    assert env.batch_size == (2,) and built[0]["num_agents"] == 3
    with pytest.raises(ResourceError, match="4000000 of 100000 agents"):
        build_env(cfg, num_envs=4_000_000)


@pytest.mark.parametrize(
    ("num_agents", "power", "factor"), [(3, 0.5, 1.0), (12, 0.5, 0.5), (6, 1.0, 0.5)]
)
def test_learning_rates_per_n_scale_every_rate_from_the_reference_n(num_agents, power, factor):
    from marl_gn.control.algorithm import build_algorithm

    tiny = ["env.num_envs=2", "control.network.num_cells=8", "control.embedding.lr=0.002"]
    per_n = ["control.lr_reference_agents=3", f"control.lr_agents_power={power}"]
    rates = {}
    for extra in ([], per_n):
        cfg = load_recipe("quickstart", [*tiny, f"env.num_agents={num_agents}", *extra])
        opt = builders.build_optimizers(cfg, build_algorithm(cfg, build_env(cfg)))
        rates[bool(extra)] = [g["lr"] for o in opt.values() for g in o.param_groups]
    assert len(rates[False]) == 3  # actors, critics, GN embedding
    assert rates[True] == pytest.approx([r * factor for r in rates[False]])
