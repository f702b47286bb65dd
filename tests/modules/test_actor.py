"""Actors stay in the action bounds and are decentralized; exploration noise and its annealing."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Composite
from torchrl.envs.utils import ExplorationType, set_exploration_type

from marl_gn import keys
from marl_gn.modules import keys as mkeys
from marl_gn.modules import make_actor, make_exploration

G = keys.AGENTS
OBS, ACT = (G, keys.OBSERVATION), (G, keys.ACTION)


def _spec(n=3, b=4):
    leaf = Bounded(torch.zeros(b, n, 5), torch.ones(b, n, 5), (b, n, 5))
    return Composite({G: Composite({keys.ACTION: leaf}, shape=(b, n))}, shape=(b,))


@pytest.mark.parametrize("share_params", [True, False])
@pytest.mark.parametrize("embedding_dim", [0, 8])
def test_actor_of_i_reads_only_agent_i(share_params, embedding_dim):
    torch.manual_seed(0)
    spec = _spec()
    actor = make_actor(
        G,
        obs_dim=6,
        action_spec=spec[ACT],
        n_agents=3,
        share_params=share_params,
        embedding_dim=embedding_dim,
    )
    td = TensorDict(
        {OBS: 10 * torch.randn(4, 3, 6), (G, mkeys.EMBEDDING): torch.randn(4, 3, 8)}, [4]
    )
    base = actor(td.clone())[ACT]
    assert ((base >= 0) & (base <= 1)).all()
    other = td.clone()
    other[OBS][:, 1] += 1.0
    changed = (actor(other)[ACT] - base).abs().amax(dim=(0, 2)) > 1e-6
    assert changed.tolist() == [False, True, False]


def test_shared_actor_runs_at_another_number_of_agents():
    actor = make_actor(G, obs_dim=6, action_spec=_spec()[ACT], n_agents=3, share_params=True)
    td = actor(TensorDict({OBS: torch.randn(2, 10, 6)}, [2]))
    assert td[ACT].shape == (2, 10, 5)


@pytest.mark.parametrize("kind", ["gaussian", "ou"])
def test_noise_only_when_exploring_and_within_bounds(kind):
    torch.manual_seed(0)
    noise = make_exploration(kind, _spec(), G, sigma_init=0.5, sigma_end=0.1, annealing_frames=4)
    td = TensorDict(
        {ACT: torch.full((4, 3, 5), 0.5), "is_init": torch.ones(4, 1, dtype=torch.bool)}, [4]
    )
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert torch.equal(noise(td.clone())[ACT], td[ACT])
    with set_exploration_type(ExplorationType.RANDOM):
        out = noise(td.clone())[ACT]
    assert (out != 0.5).any() and ((out >= 0) & (out <= 1)).all()


def test_gaussian_sigma_anneals_to_its_end_value_and_is_saved():
    noise = make_exploration(
        "gaussian", _spec(), G, sigma_init=0.5, sigma_end=0.1, annealing_frames=4
    )
    noise.step(2)
    assert noise.sigma.item() == pytest.approx(0.3)
    noise.step(10)
    assert noise.sigma.item() == pytest.approx(0.1)
    assert "sigma" in noise.state_dict()


def test_unknown_kind_is_named():
    with pytest.raises(ValueError, match="unknown kind 'uniform'"):
        make_exploration("uniform", _spec(), G)


def test_gumbel_softmax_actions_are_soft_one_hot_samples_and_softmax_in_evaluation():
    from torchrl.data import Bounded
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    spec = Bounded(torch.zeros(5), torch.ones(5), (5,))
    actor = make_actor(
        "agents",
        obs_dim=6,
        action_spec=spec,
        n_agents=3,
        share_params=True,
        action="gumbel_softmax",
    )
    td = TensorDict({("agents", "observation"): torch.randn(64, 3, 6)}, [64])
    a = actor(td.clone())["agents", "action"]
    assert bool(((a >= 0) & (a <= 1)).all()) and torch.allclose(a.sum(-1), torch.ones(64, 3))
    b = actor(td.clone())["agents", "action"]
    assert not torch.equal(a, b)  # a fresh Gumbel sample each call
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        out = actor(td.clone())
    torch.testing.assert_close(out["agents", "action"], out["agents", "actor_param"].softmax(-1))
    # reparameterized: the sample carries the gradient back to the network
    actor(td.clone())["agents", "action"][..., 0].sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in actor.parameters())
    with pytest.raises(ValueError, match="gumbel_softmax gives soft one-hot actions in"):
        make_actor(
            "agents",
            obs_dim=6,
            action_spec=Bounded(-torch.ones(2), torch.ones(2), (2,)),
            n_agents=3,
            share_params=True,
            action="gumbel_softmax",
        )
