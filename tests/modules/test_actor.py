"""Actors stay in the action bounds and are decentralized; exploration noise and its annealing."""

import pytest
import torch
from tensordict import TensorDict
from torch import nn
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


@pytest.mark.parametrize("safe", [True, False])
@pytest.mark.parametrize("bounds", [(0.0, 1.0), (-1.0, 1.0), (-2.0, 3.0)])
def test_tanh_bounds_is_torchrl_tanh_delta_bit_for_bit(safe, bounds):
    from tensordict.nn import TensorDictModule
    from torch import nn
    from torchrl.modules import ProbabilisticActor, TanhDelta

    from marl_gn.modules.actor import TanhBounds

    low, high = torch.full((5,), bounds[0]), torch.full((5,), bounds[1])
    reference = ProbabilisticActor(
        TensorDictModule(nn.Identity(), in_keys=["p"], out_keys=["p"]),
        in_keys={"param": "p"},
        out_keys=["a"],
        distribution_class=TanhDelta,
        distribution_kwargs={"low": low, "high": high, "safe": safe},
    )
    head = TanhBounds(low, high, safe=safe)
    p = torch.cat([20 * torch.randn(64, 5), torch.randn(64, 5)]).requires_grad_()
    got = head(p)
    with set_exploration_type(ExplorationType.RANDOM):  # collection: the same values
        assert torch.equal(got, reference(TensorDict({"p": p}, [128]))["a"])
    want = reference(TensorDict({"p": p}, [128]))["a"]  # the losses: values and gradients
    assert torch.equal(got, want)
    g_want, g_got = (torch.autograd.grad(y.square().sum(), p) for y in (want, got))
    assert torch.equal(g_got[0], g_want[0])
    assert not list(head.state_dict()) and not list(head.buffers())
    assert head.double().low.dtype == torch.float64  # the bounds move with the module
    assert head.to("meta").shift.device.type == "meta"
    moved = TanhBounds(low, high, safe=safe)  # and follow an input elsewhere (a moved loss)
    assert moved(p.detach().to("meta")).device.type == "meta" and moved.mid.device.type == "meta"


def test_tanh_bounds_refuses_empty_box():
    from marl_gn.modules.actor import TanhBounds

    with pytest.raises(ValueError, match="must exceed"):
        TanhBounds(torch.ones(2), torch.ones(2))


@pytest.mark.parametrize("lead", [(), (7,), (2, 5)])
def test_stacked_multi_agent_mlp_is_torchrl_vmap_bit_for_bit(lead):
    from torch import nn
    from torchrl.modules import MultiAgentMLP

    from marl_gn.modules.actor import MultiAgentStackedMLP

    kwargs = dict(
        n_agent_inputs=11, n_agent_outputs=4, n_agents=3, centralized=False, share_params=False
    )
    torch.manual_seed(0)
    reference = MultiAgentMLP(**kwargs, num_cells=32, depth=2, activation_class=nn.Tanh)
    stacked = MultiAgentStackedMLP(**kwargs, num_cells=32, depth=2, activation_class=nn.Tanh)
    stacked.load_state_dict(reference.state_dict())
    x = torch.randn(*lead, 3, 11)
    outs = [m(x) for m in (reference, stacked)]
    assert outs[1].shape == (*lead, 3, 4) and torch.equal(outs[0], outs[1])
    grads = [
        torch.autograd.grad(y.square().sum(), list(m.parameters()))
        for m, y in zip((reference, stacked), outs, strict=True)
    ]
    assert all(torch.equal(a, b) for a, b in zip(*grads, strict=True))
    # agent i's output reads agent i's input only
    y = stacked(x.clone().index_fill_(-2, torch.tensor([1]), 5.0))
    assert torch.equal(y[..., [0, 2], :], outs[1][..., [0, 2], :])
    assert not torch.equal(y[..., 1, :], outs[1][..., 1, :])
    with pytest.raises(ValueError, match="shape"):
        stacked(torch.randn(4, 2, 11))


@pytest.mark.parametrize(
    ("kwargs", "stacked"),
    [
        ({}, True),
        ({"bias_last_layer": False}, True),
        ({"share_params": True}, False),
        ({"centralized": True}, False),
        ({"activation_class": nn.PReLU}, False),  # a layer with parameters
        ({"norm_class": nn.LayerNorm, "norm_kwargs": {"normalized_shape": 16}}, True),
        ({"dropout": 0.1}, False),
    ],
)
def test_stacked_multi_agent_mlp_falls_back_where_it_cannot_stack(kwargs, stacked):
    from torchrl.modules import MultiAgentMLP

    from marl_gn.modules.actor import MultiAgentStackedMLP

    base = dict(n_agent_inputs=7, n_agent_outputs=3, n_agents=3, num_cells=16, depth=2)
    base.update({"centralized": False, "share_params": False, **kwargs})
    torch.manual_seed(0)
    reference, model = MultiAgentMLP(**base), MultiAgentStackedMLP(**base)
    model.load_state_dict(reference.state_dict())
    reference.eval(), model.eval()  # dropout off: the two draw differently
    assert model._stacked is stacked
    x = torch.randn(5, 3, 7)
    assert torch.equal(model(x), reference(x))


@pytest.mark.parametrize(
    "norm_kwargs",
    [
        {"normalized_shape": 16},
        {"normalized_shape": 16, "bias": False},
        {"normalized_shape": 16, "elementwise_affine": False},
    ],
)
def test_stacked_multi_agent_mlp_runs_layer_norm_as_vmap_does_bit_for_bit(norm_kwargs):
    from torchrl.modules import MultiAgentMLP

    from marl_gn.modules.actor import MultiAgentStackedMLP

    base = dict(n_agent_inputs=7, n_agent_outputs=3, n_agents=3, num_cells=16, depth=2)
    base.update(centralized=False, share_params=False, norm_class=nn.LayerNorm)
    torch.manual_seed(0)
    reference = MultiAgentMLP(**base, norm_kwargs=norm_kwargs)
    model = MultiAgentStackedMLP(**base, norm_kwargs=norm_kwargs)
    with torch.no_grad():  # per-agent scales and shifts unlike LayerNorm's initial ones
        for p in reference.parameters():
            p.add_(0.3 * torch.randn_like(p))
    model.load_state_dict(reference.state_dict())
    assert model._stacked
    x = torch.randn(2, 5, 3, 7)
    outs = [m(x) for m in (reference, model)]
    assert torch.equal(outs[0], outs[1])
    grads = [
        torch.autograd.grad(y.square().sum(), list(m.parameters()))
        for m, y in zip((reference, model), outs, strict=True)
    ]
    assert all(torch.equal(a, b) for a, b in zip(*grads, strict=True))


@pytest.mark.parametrize("share_params", [True, False])
def test_layer_norm_follows_every_hidden_linear_before_its_activation(share_params):
    from marl_gn.modules import agent_mlp

    def layers(net):
        return [type(m).__name__ for m in (net if share_params else net._empty_net)]

    kwargs = dict(n_agents=3, share_params=share_params, num_cells=5)
    assert layers(agent_mlp(4, 2, **kwargs, layer_norm=True)) == [
        *("Linear", "LayerNorm", "ReLU") * 2,
        "Linear",
    ]
    assert layers(agent_mlp(4, 2, **kwargs)) == [*("Linear", "ReLU") * 2, "Linear"]


def test_layer_norm_by_hand():
    from marl_gn.modules import agent_mlp

    torch.manual_seed(0)
    net = agent_mlp(4, 2, n_agents=3, share_params=True, num_cells=5, layer_norm=True)
    p = dict(net.named_parameters())
    with torch.no_grad():
        for name in ("1.weight", "1.bias", "4.weight", "4.bias"):
            p[name].add_(torch.randn(5))
    x = torch.randn(6, 3, 4)
    h = x
    for i in (0, 3):  # Linear, then (h - mean) / sqrt(var + eps) * w + b, then ReLU
        h = h @ p[f"{i}.weight"].T + p[f"{i}.bias"]
        mean, var = h.mean(-1, keepdim=True), h.var(-1, unbiased=False, keepdim=True)
        h = torch.relu(
            (h - mean) / torch.sqrt(var + 1e-5) * p[f"{i + 1}.weight"] + p[f"{i + 1}.bias"]
        )
    assert torch.allclose(net(x), h @ p["6.weight"].T + p["6.bias"], atol=1e-6)


def test_agent_id_appends_each_agent_s_one_hot_to_a_shared_network():
    from marl_gn.modules import WithAgentId, agent_mlp

    torch.manual_seed(0)
    spec = _spec()
    kwargs = dict(obs_dim=6, action_spec=spec[ACT], n_agents=3, share_params=True)
    td = TensorDict({OBS: torch.randn(4, 1, 6).expand(4, 3, 6)}, [4])  # every agent sees the same
    same = make_actor(G, **kwargs)(td.clone())[ACT]
    assert torch.equal(same[:, 0], same[:, 1])
    actor = make_actor(G, **kwargs, agent_id=True)
    acts = actor(td.clone())[ACT]
    assert not torch.allclose(acts[:, 0], acts[:, 1]) and not torch.allclose(acts[:, 1], acts[:, 2])
    ids = actor.module[0].module  # WithAgentId around the shared MLP, first Linear reads 6 + 3
    assert isinstance(ids, WithAgentId) and ids.net[0].in_features == 9
    x = td[OBS]
    by_hand = ids.net(torch.cat([x, torch.eye(3).expand(4, 3, 3)], -1))
    assert torch.equal(ids(x), by_hand)
    with pytest.raises(ValueError, match="agent_id: .* 3 agents"):
        ids(torch.randn(4, 5, 6))  # a policy with ids runs at its own N only
    with pytest.raises(ValueError, match="agent_id"):
        agent_mlp(6, 5, n_agents=3, share_params=False, agent_id=True)
