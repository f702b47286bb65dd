"""The memory estimate of ``marl-gn predict``: its trajectories against collected ones, and the
one-line refusal of a recipe that cannot fit, with nothing built."""

import pytest

import marl_gn.envs
from marl_gn.config import load_recipe
from marl_gn.control import memory
from marl_gn.envs import make_env
from marl_gn.errors import ResourceError
from marl_gn.prediction import collect_trajectories, make_data_policy
from marl_gn.prediction.memory import check_prediction_memory, prediction_parts


def _parts(cfg):
    return {p.what: p.bytes for p in prediction_parts(cfg)}


def test_the_trajectories_are_counted_as_collected():
    cfg = load_recipe("predict_state_gn", ["env.num_agents=4", "env.max_steps=7"])
    p = cfg.predict
    env = make_env("simple_spread", num_agents=4, num_envs=p.episodes_per_refresh, max_steps=7)
    data = collect_trajectories(env, make_data_policy("random", env))
    dense = sum(t.numel() * t.element_size() for t in data.to_dict().values())
    rollout = p.episodes_per_refresh * 7 * memory.transition_bytes(cfg, memory.env_sizes(cfg))
    assert _parts(cfg)["the training trajectories"] == dense + rollout


def test_the_graph_edges_grow_with_n_squared_and_an_mlp_has_none():
    edges = "one gradient step's graph edges"
    small, large = (
        _parts(load_recipe("predict_state_gn", [f"env.num_agents={n}"])) for n in (3, 30)
    )
    assert large[edges] / small[edges] == (30 * 29) / (3 * 2)
    assert _parts(load_recipe("predict_state_mlp"))[edges] == 0


def test_a_prediction_that_cannot_fit_is_refused_in_one_line_before_anything_is_built(
    monkeypatch,
):
    def never(*args, **kwargs):
        raise AssertionError("an environment was built")

    monkeypatch.setattr(marl_gn.envs, "make_env", never)
    monkeypatch.setattr(memory, "available_memory", lambda device: 8 * 2**30)
    assert check_prediction_memory(load_recipe("predict_state_gn")) < 2**30
    with pytest.raises(ResourceError) as err:
        check_prediction_memory(load_recipe("predict_state_gn", ["env.num_agents=100000"]))
    message = str(err.value)
    assert "\n" not in message and message.startswith("predict.batch_size: prediction needs")
    assert "100000 agents observing 600000 numbers each" in message
    assert "and cpu has 8.0 GiB available; lower predict.batch_size" in message
    assert "env.num_agents" in message.split("; lower ")[1]
