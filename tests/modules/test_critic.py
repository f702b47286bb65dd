"""The three critic views see exactly the inputs of the table in docs/control.md."""

import pytest
import torch
from tensordict import TensorDict

from marl_gn import keys
from marl_gn.graph import GNModule
from marl_gn.modules import GNEmbedding, make_critic
from marl_gn.modules import keys as mkeys

G = keys.AGENTS
OBS, ACT, NODE = (G, keys.OBSERVATION), (G, keys.ACTION), (G, keys.NODE_STATE)
Q = (G, mkeys.STATE_ACTION_VALUE)


def _batch(n, b=5):
    torch.manual_seed(0)
    return TensorDict(
        {
            OBS: torch.randn(b, n, 6),
            ACT: torch.rand(b, n, 2),
            NODE: torch.randn(b, n, 4),
            (G, mkeys.GN_HIDDEN): torch.randn(b, n, 8),
        },
        [b],
    )


def _critic(view, n, share_params):
    torch.manual_seed(1)
    embedding = GNEmbedding(GNModule(4, 4), {G: n}) if view == "gn_maddpg" else None
    return make_critic(view, G, dims={G: (n, 6, 2)}, share_params=share_params, embedding=embedding)


def _changed(critic, td, key, j):
    """Which agents' Q changes when agent j's entry ``key`` changes."""
    base = critic(td.clone())[Q]
    other = td.clone()
    other[key][:, j] += 1.0
    return (critic(other)[Q] - base).abs().amax(dim=(0, 2)) > 1e-6


@pytest.mark.parametrize("share_params", [True, False])
@pytest.mark.parametrize("n", [2, 3])
def test_ddpg_critic_of_i_sees_only_agent_i(n, share_params):
    critic, td = _critic("ddpg", n, share_params), _batch(n)
    for j in range(n):
        for key in (OBS, ACT):
            assert _changed(critic, td, key, j).tolist() == [i == j for i in range(n)]
        assert not _changed(critic, td, NODE, j).any()


@pytest.mark.parametrize("share_params", [True, False])
@pytest.mark.parametrize("n", [2, 3])
def test_maddpg_critic_of_i_sees_every_agent(n, share_params):
    critic, td = _critic("maddpg", n, share_params), _batch(n)
    for j in range(n):
        for key in (OBS, ACT):
            assert _changed(critic, td, key, j).all()


@pytest.mark.parametrize("share_params", [True, False])
@pytest.mark.parametrize("n", [2, 3])
def test_gn_critic_sees_other_agents_only_through_the_embedding(n, share_params):
    critic, td = _critic("gn_maddpg", n, share_params), _batch(n)
    for j in range(n):
        for key in (OBS, ACT):  # other agents' observations and actions do not reach Q_i
            assert _changed(critic, td, key, j).tolist() == [i == j for i in range(n)]
        assert _changed(critic, td, NODE, j).all()  # every node state reaches every Q_i via E
    # and only via E: with E given, node states and hidden graphs change nothing
    head = critic[1:]
    td = critic[0](td.clone())
    other = td.clone()
    other[NODE] += 1.0
    other[G, mkeys.GN_HIDDEN] += 1.0
    assert torch.equal(head(td.clone())[Q], head(other)[Q])


def test_maddpg_sees_every_group():
    dims = {"adversaries": (3, 6, 2), "agents": (1, 4, 2)}
    critic = make_critic("maddpg", "adversaries", dims=dims, share_params=False)
    td = TensorDict(
        {
            ("adversaries", keys.OBSERVATION): torch.randn(4, 3, 6),
            ("adversaries", keys.ACTION): torch.rand(4, 3, 2),
            ("agents", keys.OBSERVATION): torch.randn(4, 1, 4),
            ("agents", keys.ACTION): torch.rand(4, 1, 2),
        },
        [4],
    )
    q = ("adversaries", mkeys.STATE_ACTION_VALUE)
    base = critic(td.clone())[q]
    td["agents", keys.ACTION] += 0.5
    assert ((critic(td)[q] - base).abs().amax(dim=(0, 2)) > 1e-6).all()


def test_unknown_view_and_missing_embedding_are_named():
    with pytest.raises(ValueError, match="unknown critic view 'iddpg'"):
        make_critic("iddpg", G, dims={G: (3, 6, 2)}, share_params=True)
    with pytest.raises(ValueError, match="gn_maddpg critic needs a GNEmbedding"):
        make_critic("gn_maddpg", G, dims={G: (3, 6, 2)}, share_params=True)


def test_maddpg_input_written_once_equals_the_concatenation_bit_for_bit():
    from marl_gn.modules.critic import CriticView

    groups = {"a": (2, 6, 5), "b": (3, 4, 2)}
    data = {(g, keys.OBSERVATION): torch.randn(7, n, o) for g, (n, o, _) in groups.items()}
    data |= {(g, keys.ACTION): torch.rand(7, n, a) for g, (n, _, a) in groups.items()}
    view = CriticView("maddpg", "b", list(groups))
    fast = view(TensorDict(data, [7]))["b", mkeys.CRITIC_INPUT]  # no gradient: written once
    grad = {k: v.clone().requires_grad_() for k, v in data.items()}
    cat = view(TensorDict(grad, [7]))["b", mkeys.CRITIC_INPUT]  # the concatenation
    assert cat.requires_grad and not fast.requires_grad
    assert torch.equal(fast, cat.detach())
    expected = torch.cat(
        [data["b", keys.OBSERVATION], data["b", keys.ACTION]]
        + [
            torch.cat([data[g, keys.OBSERVATION], data[g, keys.ACTION]], -1)
            .flatten(-2)
            .unsqueeze(-2)
            .expand(7, 3, -1)
            for g in groups
        ],
        -1,
    )
    assert torch.equal(fast, expected)


def test_a_critic_with_agent_ids_reads_the_one_hot_after_its_view():
    torch.manual_seed(0)
    dims = {G: (3, 6, 5)}
    critic = make_critic("maddpg", G, dims=dims, share_params=True, agent_id=True, num_cells=8)
    head = critic.module[-1].module
    assert head.net[0].in_features == (6 + 5) + 3 * (6 + 5) + 3  # own, joint, the one-hot
    td = TensorDict(
        {OBS: torch.randn(2, 1, 6).expand(2, 3, 6), ACT: torch.rand(2, 1, 5).expand(2, 3, 5)}, [2]
    )
    q = critic(td)[Q]  # every agent sees the same: only the id tells them apart
    assert q.shape == (2, 3, 1) and not torch.allclose(q[:, 0], q[:, 1])
    x = td[G, mkeys.CRITIC_INPUT]
    assert torch.equal(q, head.net(torch.cat([x, torch.eye(3).expand(2, 3, 3)], -1)))
