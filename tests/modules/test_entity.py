"""The entity encoder: invariant to the order of landmarks and teammates, of a size free of N."""

import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torchrl.data import Bounded

from marl_gn import keys
from marl_gn.modules import (
    ENTITY_BLOCKS,
    EntityEncoder,
    EntitySetEncoder,
    entity_features,
    entity_observation,
    make_actor,
    make_critic,
)
from marl_gn.modules import keys as mkeys
from marl_gn.modules.entity import ENTITY_FEATURES

G = keys.AGENTS
OUT = (G, mkeys.ENTITY_EMBEDDING)


def _scene(batch, n, landmarks, seed=0):
    gen = torch.Generator().manual_seed(seed)
    return torch.randn(*batch, n, 4, generator=gen), torch.randn(
        *batch, landmarks, 2, generator=gen
    )


def _encode(encoder, state, landmarks):
    td = TensorDict(
        {(G, keys.NODE_STATE): state, keys.LANDMARK_POS: landmarks}, list(state.shape[:-2])
    )
    return encoder(td).get(encoder.out_keys[0])


def _encoder(block="attention", **kwargs):
    torch.manual_seed(0)
    return EntityEncoder(G, out_features=6, hidden_features=8, block=block, **kwargs)


@pytest.mark.parametrize("block", ENTITY_BLOCKS)
def test_reordering_landmarks_or_teammates_leaves_each_encoding_and_permutes_the_agents(block):
    encoder = _encoder(block)
    state, landmarks = _scene((3,), 5, 4)
    out = _encode(encoder, state, landmarks)
    same = _encode(encoder, state, landmarks[:, torch.tensor([2, 0, 3, 1])])
    torch.testing.assert_close(same, out, rtol=1e-5, atol=1e-6)
    perm = torch.tensor([3, 0, 4, 1, 2])
    torch.testing.assert_close(_encode(encoder, state[:, perm], landmarks), out[:, perm])
    # agent 0 fixed, its teammates in another order: agent 0's encoding unchanged
    others = torch.tensor([0, 4, 2, 3, 1])
    torch.testing.assert_close(_encode(encoder, state[:, others], landmarks)[:, 0], out[:, 0])


def test_one_shared_policy_runs_at_any_number_of_agents():
    encoder = _encoder()
    spec = Bounded(torch.zeros(5), torch.ones(5), (5,))
    actor = make_actor(
        G,
        obs_dim=keys.NODE_STATE_DIM + encoder.size,
        obs_key=mkeys.ENTITY_OBSERVATION,
        action_spec=spec,
        n_agents=3,
        share_params=True,
        num_cells=8,
    )
    policy = TensorDictSequential(entity_observation(encoder), actor)
    for n in (3, 6, 1):
        state, landmarks = _scene((2,), n, n)
        td = policy(TensorDict({(G, keys.NODE_STATE): state, keys.LANDMARK_POS: landmarks}, [2]))
        assert td[OUT].shape == (2, n, 6) and td[G, keys.ACTION].shape == (2, n, 5)
        obs = td[G, mkeys.ENTITY_OBSERVATION]
        torch.testing.assert_close(obs, torch.cat([state, td[OUT]], dim=-1))


@pytest.mark.parametrize("block", ["attention", "max"])
def test_an_entity_beyond_the_k_nearest_has_no_effect(block):
    state = torch.tensor([[[0.1, 0.0, 0.0, 0.0], [0.0, 0.2, 0.3, 0.0], [0.5, 0.5, 5.0, 5.0]]])
    landmarks = torch.tensor([[[0.0, 0.5], [0.4, 0.4], [-4.0, 4.0]]])
    near = _encoder(block, landmarks=2, agents=1)
    full = _encoder(block)
    moved_state, moved_landmarks = state.clone(), landmarks.clone()
    moved_state[0, 2] = torch.tensor([-1.0, 2.0, 6.0, -4.0])  # agent 2, still far from 0 and 1
    moved_landmarks[0, 2] = torch.tensor([3.0, -5.0])  # landmark 2, still the farthest
    for module, unchanged in ((near, True), (full, False)):
        a = _encode(module, state, landmarks)[0, :2]
        b = _encode(module, moved_state, moved_landmarks)[0, :2]
        assert torch.allclose(a, b) is unchanged


def test_batched_equals_unbatched():
    encoder = _encoder("mean", landmarks=2)
    state, landmarks = _scene((2, 3), 4, 3)
    out = _encode(encoder, state, landmarks)
    assert out.shape == (2, 3, 4, 6)
    for i in range(2):
        for j in range(3):
            one = _encode(encoder, state[i, j], landmarks[i, j])
            torch.testing.assert_close(one, out[i, j], rtol=1e-5, atol=1e-6)


def test_entity_rows_by_hand():
    # agent 0 at (0, 0) moving (1, 0), agent 1 at (3, 4) still; landmarks at (0, 2) and (5, 0)
    state = torch.tensor([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 3.0, 4.0]])
    landmarks = torch.tensor([[0.0, 2.0], [5.0, 0.0]])
    f = entity_features(state, landmarks, landmarks=1)
    assert f.shape == (2, 3, ENTITY_FEATURES)
    assert f[0].tolist() == [
        [0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0],  # itself: own position and velocity
        [0.0, 2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 2.0],  # the nearer landmark only
        [3.0, 4.0, -1.0, 0.0, 0.0, 0.0, 1.0, 5.0],  # agent 1 relative to agent 0
    ]
    assert f[1, 1].tolist() == pytest.approx([-3.0, -2.0, 0, 0, 0, 1, 0, math.sqrt(13.0)])
    assert entity_features(state[:1], landmarks).shape == (1, 3, 8)  # one agent: no teammate


def test_attention_is_single_head_attention_with_the_own_embedding_as_query():
    torch.manual_seed(0)
    enc = EntitySetEncoder(ENTITY_FEATURES, 3, hidden_features=4)
    x = torch.randn(2, 5, ENTITY_FEATURES)
    h = enc.phi(x)
    q = enc.query(h[:, 0])
    k = h @ enc.key.weight.T + torch.randn(4)  # any key bias: every score moves alike
    v = enc.value(h)
    alpha = torch.softmax(torch.einsum("bh,bmh->bm", q, k) / 2.0, dim=-1)
    expected = enc.rho(torch.cat([h[:, 0], torch.einsum("bm,bmh->bh", alpha, v)], dim=-1))
    torch.testing.assert_close(enc(x), expected)


@pytest.mark.parametrize("block", ["sum", "mean", "max"])
def test_dense_gn_step_is_the_gn_block_on_the_star_graph(block):
    torch.manual_seed(0)
    enc = EntitySetEncoder(ENTITY_FEATURES, 3, hidden_features=4, block=block)
    x = torch.randn(2, 3, 6, ENTITY_FEATURES, requires_grad=True)
    dense, graph = enc(x), enc.forward_graph(x)
    torch.testing.assert_close(dense, graph)
    grads = [torch.autograd.grad(y.square().sum(), x)[0] for y in (dense, graph)]
    torch.testing.assert_close(*grads)
    # by hand for sum: phi_v([sum_j phi_e([f_0, f_j]), f_0])
    if block == "sum":
        f0 = x[..., :1, :].expand(-1, -1, 5, -1)
        edges = enc.gn.phi_e(torch.cat([f0, x[..., 1:, :]], dim=-1)).sum(dim=-2)
        torch.testing.assert_close(dense, enc.gn.phi_v(torch.cat([edges, x[..., 0, :]], -1)))
    alone = enc(x[..., :1, :])  # no entity but itself: the messages sum to zeros
    torch.testing.assert_close(
        alone, enc.gn.phi_v(torch.cat([torch.zeros(2, 3, 4), x[..., 0, :]], -1))
    )


@pytest.mark.parametrize(("view", "extra"), [("ddpg", 0), ("maddpg", 3 * 11), ("gn_maddpg", 8)])
def test_a_critic_on_the_entity_encoding_reads_it_in_place_of_o_i(view, extra):
    from marl_gn.modules import GNEmbedding, build_gn_model

    encoder = EntityEncoder(G, out_features=6, out_key=mkeys.CRITIC_ENTITY_EMBEDDING)
    embedding = GNEmbedding(build_gn_model("joint", hidden_size=8), {G: 3})
    critic = make_critic(
        view, G, dims={G: (3, 18, 5)}, share_params=True, encoder=encoder, embedding=embedding
    )
    state, landmarks = _scene((4,), 3, 3)
    td = TensorDict(
        {
            (G, keys.NODE_STATE): state,
            keys.LANDMARK_POS: landmarks,
            (G, keys.ACTION): torch.rand(4, 3, 5),
            (G, mkeys.GN_HIDDEN): torch.zeros(4, 3, 8),
        },
        [4],
    )
    assert (G, keys.OBSERVATION) not in critic.in_keys
    td = critic(td)
    crit_in = td[G, mkeys.CRITIC_INPUT]
    assert crit_in.shape == (4, 3, 6 + 5 + extra)
    ent = td[G, mkeys.CRITIC_ENTITY_EMBEDDING]
    torch.testing.assert_close(crit_in[..., :11], torch.cat([ent, td[G, keys.ACTION]], dim=-1))
    with pytest.raises(ValueError, match="other groups"):
        make_critic(
            view, G, dims={G: (3, 18, 5), "b": (1, 4, 5)}, share_params=True, encoder=encoder
        )


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="entity.block"):
        EntityEncoder(G, block="median")
    with pytest.raises(ValueError, match="entity.agents"):
        EntityEncoder(G, agents=-1)
