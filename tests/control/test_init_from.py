"""``control.init_from``: a run that starts from another run's learner, at another N."""

import pytest
import torch

from marl_gn.config import RecipeError
from marl_gn.control import train
from marl_gn.control.algorithm import build_algorithm
from marl_gn.control.builders import build_env
from marl_gn.control.policy import init_weights

LOCAL = ["control.share_params=true", "control.policy_obs=local", "control.critic_obs=local"]


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A tiny GN-MADDPG run at N = 3 on local inputs: its run folder and recipe."""
    from tests.control.conftest import tiny_recipe

    run = tmp_path_factory.mktemp("source")
    cfg = tiny_recipe("control.algorithm=gn_maddpg", "control.total_frames=200", *LOCAL)
    train(cfg, run)
    return run, cfg


def _weights(algo) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in algo.state_dict().items()}


@pytest.mark.parametrize("num_agents", [3, 5])
def test_every_learnt_tensor_comes_from_the_source_at_any_n(source, tiny, num_agents):
    run, _ = source
    torch.manual_seed(1)
    cfg = tiny("control.algorithm=gn_maddpg", f"env.num_agents={num_agents}", *LOCAL)
    fresh = build_algorithm(cfg, build_env(cfg))
    before = _weights(fresh)
    kept = init_weights(fresh, run)
    saved = torch.load(run / "checkpoint.pt", weights_only=False)["algo"]
    after = fresh.state_dict()
    for name in (
        "actors.",
        "losses.agents.value_network_params",
        "embedding.",
        "losses.agents.target",
    ):
        copied = [k for k in after if k.startswith(name)]
        assert copied, name
        for k in copied:
            assert torch.equal(after[k], saved[k]), k
    changed = [k for k in after if not torch.equal(after[k], before[k])]
    assert any(k.startswith("actors.") for k in changed)  # not the weights it was built with
    # the exploration schedule and the update count start afresh
    assert kept == []  # local inputs and shared parameters: every learnt tensor fits at any N
    noise = [k for k in after if k.startswith("explorations.")]
    assert noise and all(torch.equal(after[k], before[k]) for k in noise)


def test_a_training_run_starts_from_the_source(source, tiny, tmp_path):
    run, _ = source
    cfg = tiny(
        "control.algorithm=gn_maddpg", "env.num_agents=4", f"control.init_from={run}", *LOCAL
    )
    result = train(cfg, tmp_path / "next")
    assert result.frames == cfg.control.total_frames


def test_a_critic_that_grows_with_n_is_kept_and_the_policy_copied(source, tiny):
    run, _ = source
    cfg = tiny("control.algorithm=gn_maddpg", "env.num_agents=5", *LOCAL[:2])  # critic on o_i
    algo = build_algorithm(cfg, build_env(cfg))
    kept = init_weights(algo, run)
    assert any(k.startswith("losses.agents.value_network_params") for k in kept)
    assert not any(k.startswith(("actors.", "embedding.")) for k in kept)


def test_a_source_that_does_not_fit_is_refused(source, tiny, tmp_path):
    run, _ = source
    cfg = tiny("control.algorithm=gn_maddpg", "control.network.num_cells=8", *LOCAL)
    algo = build_algorithm(cfg, build_env(cfg))
    with pytest.raises(RecipeError, match="the policy's weights do not fit"):
        init_weights(algo, run)
    with pytest.raises(RecipeError, match="no training checkpoint"):
        init_weights(algo, tmp_path)
