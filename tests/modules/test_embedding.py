"""The GN embedding: recurrent hidden graph carried through rollouts, loading modes."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import TransformedEnv

from marl_gn import keys
from marl_gn.envs import RandomPolicy, make_env
from marl_gn.graph import GNModule
from marl_gn.graph.checkpoint import save_predictor
from marl_gn.modules import (
    GNEmbedding,
    build_gn_model,
    detach_embedding,
    gn_hidden_primer,
    make_actor,
)
from marl_gn.modules import keys as mkeys

G = keys.AGENTS
HID, NEXT_HID = (G, mkeys.GN_HIDDEN), (keys.NEXT, G, mkeys.GN_HIDDEN)


def test_embedding_equals_the_gn_module_hidden_state():
    model = GNModule(4, 4)
    gn = GNEmbedding(model, {G: 3})
    x, h = torch.randn(2, 3, 4), torch.randn(2, 3, 8)
    td = gn(TensorDict({(G, keys.NODE_STATE): x, HID: h}, [2]))
    assert torch.equal(td[G, mkeys.EMBEDDING], model(x, h)[1])


@pytest.mark.parametrize("detach", [True, False])
def test_a_policy_reads_the_embedding_detached_without_training_the_gn_module(detach):
    torch.manual_seed(0)
    gn = GNEmbedding(GNModule(4, 4), {G: 3})
    env = make_env("simple_spread", num_agents=3, num_envs=2, backend="torch", seed=0)
    actor = make_actor(
        G,
        obs_dim=18,
        action_spec=env.action_spec[G, keys.ACTION],
        n_agents=3,
        share_params=True,
        embedding_dim=8,
    )
    middle = [detach_embedding(G)] if detach else []
    policy = TensorDictSequential(gn, *middle, actor)
    td = TensorDict(
        {
            (G, keys.OBSERVATION): torch.randn(5, 3, 18),
            (G, keys.NODE_STATE): torch.randn(5, 3, 4),
            HID: torch.randn(5, 3, 8),
        },
        [5],
    )
    out = policy(td.clone())
    plain = TensorDictSequential(gn, actor)(td.clone())
    assert torch.equal(out[G, keys.ACTION], plain[G, keys.ACTION])  # the same values
    out[G, keys.ACTION].sum().backward()
    assert all(p.grad is not None for p in actor.parameters())
    reached = [p.grad is not None for p in gn.parameters()]  # (its decoder never is)
    assert any(reached) != detach


def test_groups_form_one_graph_and_are_split_back():
    gn = GNEmbedding(GNModule(4, 4), {"adversaries": 2, "agents": 1})
    td = TensorDict(
        {
            ("adversaries", keys.NODE_STATE): torch.randn(5, 2, 4),
            ("agents", keys.NODE_STATE): torch.randn(5, 1, 4),
            ("adversaries", mkeys.GN_HIDDEN): torch.zeros(5, 2, 8),
            ("agents", mkeys.GN_HIDDEN): torch.zeros(5, 1, 8),
        },
        [5],
    )
    base = gn(td.clone())["adversaries", mkeys.EMBEDDING]
    td["agents", keys.NODE_STATE] += 1.0  # the other group's node reaches E of this group
    assert not torch.allclose(gn(td)["adversaries", mkeys.EMBEDDING], base)


def test_hidden_graph_is_carried_across_steps_reset_and_stored_in_the_buffer():
    env = make_env("simple_spread", num_agents=3, num_envs=2, max_steps=5, seed=0)
    env = TransformedEnv(env, gn_hidden_primer({G: 3}, 8, 2))
    gn = GNEmbedding(GNModule(4, 4), {G: 3})
    policy = TensorDictSequential(gn, RandomPolicy(env.action_spec))
    collector = Collector(
        env, policy, frames_per_batch=20, total_frames=20, auto_register_policy_transforms=False
    )
    batch = next(iter(collector))
    collector.shutdown()
    first = batch[:, 0::5]  # first step of each episode: zero hidden graph
    assert torch.equal(first[HID], torch.zeros_like(first[HID]))
    within = ~batch[keys.NEXT, keys.DONE].squeeze(-1)[:, :-1]  # t and t + 1 in one episode
    assert torch.equal(batch[HID][:, 1:][within], batch[NEXT_HID][:, :-1][within])
    with torch.no_grad():  # recomputing E from the stored (node_state, hidden) gives it back
        again = gn(batch.reshape(-1).select(*gn.in_keys).clone())
    assert torch.allclose(again[G, mkeys.EMBEDDING], batch.reshape(-1)[G, mkeys.EMBEDDING])
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(100), batch_size=8)
    buffer.extend(batch.reshape(-1))
    sample = buffer.sample()
    assert sample[HID].shape == sample[NEXT_HID].shape == (8, 3, 8)


def test_make_tensordict_primer_is_the_gn_hidden_primer_and_torchrl_finds_it():
    from torchrl.modules.utils import get_primers_from_module

    groups = {"adversaries": 3, "agents": 1}
    gn = GNEmbedding(GNModule(4, 4, hidden_size=6), groups)
    policy = TensorDictSequential(gn, RandomPolicy(make_env("simple_tag", num_envs=3).action_spec))
    found = get_primers_from_module(policy)  # TorchRL's lookup of a policy's recurrent states
    env = TransformedEnv(make_env("simple_tag", num_envs=3, seed=0), found)
    ref = TransformedEnv(make_env("simple_tag", num_envs=3, seed=0), gn_hidden_primer(groups, 6, 3))
    for g, n in groups.items():
        key = (g, mkeys.GN_HIDDEN)
        assert env.observation_spec[key] == ref.observation_spec[key]
        assert env.observation_spec[key].shape == (3, n, 6)
    td = env.reset()
    for g in groups:
        td[g, mkeys.GN_HIDDEN] = torch.ones(3, groups[g], 6)
    td[keys.RESET] = torch.tensor([[True], [False], [True]])  # a partial reset of envs 0 and 2
    td = env.reset(td)
    for g in groups:
        assert td[g, mkeys.GN_HIDDEN][[0, 2]].eq(0).all() and td[g, mkeys.GN_HIDDEN][1].eq(1).all()
    rollout = env.rollout(3, policy)  # the step carries h^t to t + 1
    assert torch.equal(rollout[HID][:, 1:], rollout[NEXT_HID][:, :-1])


def _state_action_td(n=3, batch=4, act=5):
    torch.manual_seed(0)
    return TensorDict(
        {
            (G, keys.NODE_STATE): torch.randn(batch, n, 4),
            (G, keys.ACTION): torch.rand(batch, n, act),
            HID: torch.randn(batch, n, 8),
        },
        [batch],
    )


def test_an_embedding_on_actions_reads_every_agents_action():
    model = GNModule(9, 4, num_steps=2)
    gn = GNEmbedding(model, {G: 3})
    assert gn.with_action and (G, keys.ACTION) in gn.in_keys
    td = _state_action_td()
    e = gn(td.clone())[G, mkeys.EMBEDDING]
    x = torch.cat([td[G, keys.NODE_STATE], td[G, keys.ACTION]], -1)
    assert torch.equal(e, model(x, td[HID])[1])
    moved = td.clone()
    moved[G, keys.ACTION][:, 0] += 1.0  # agent 0's action changes every agent's E (messages)
    changed = gn(moved)[G, mkeys.EMBEDDING]
    assert bool(((changed - e).abs().flatten(2).amax(-1) > 0).all())


def test_own_embedding_takes_agent_is_action_from_the_policy_and_the_others_replayed():
    """E_i in the actor loss of openai/maddpg: one batched pass equals N separate ones."""
    model = GNModule(9, 4, num_steps=2)
    gn = GNEmbedding(model, {G: 3})
    td = _state_action_td()
    policy = torch.rand(4, 3, 5, requires_grad=True)
    own = gn(td.clone().set((G, mkeys.POLICY_ACTION), policy))
    e_own = own[G, mkeys.EMBEDDING]
    for i in range(3):
        mixed = td.clone()
        action = mixed[G, keys.ACTION].clone()
        action[:, i] = policy[:, i]
        mixed[G, keys.ACTION] = action
        expected = gn(mixed)[G, mkeys.EMBEDDING][:, i]
        torch.testing.assert_close(e_own[:, i], expected)
    # the hidden graph carried to t + 1 stays the one of the replayed actions
    assert torch.equal(own[NEXT_HID], gn(td.clone())[NEXT_HID])
    # E_i's gradient reaches agent i's policy action only
    e_own[:, 1].sum().backward()
    per_agent = policy.grad.abs().sum((0, 2))
    assert per_agent[1] > 0 and per_agent[0] == 0 and per_agent[2] == 0


def test_a_state_predictor_loads_as_an_embedding_on_actions(tmp_path):
    kwargs = {"in_features": 9, "out_features": 4, "hidden_size": 6}
    saved = GNModule(**kwargs)
    path = save_predictor(tmp_path / "gn.pt", saved, model_name="gn", model_kwargs=kwargs)
    model = build_gn_model("frozen", checkpoint=path)
    assert GNEmbedding(model, {G: 3}).with_action
    with pytest.raises(ValueError, match=r"node states and actions \(4 \+ 2\)"):
        build_gn_model("frozen", checkpoint=path, action_dim=2)
    new = build_gn_model("joint", inputs="node_state_action")
    assert new.in_features == 9 and GNEmbedding(new, {G: 3}).with_action


def _scene(batch=4, n=6, seed=0):
    gen = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, n, 4, generator=gen)
    h = torch.randn(batch, n, 8, generator=gen)
    return TensorDict({(G, keys.NODE_STATE): x, HID: h}, [batch])


@pytest.mark.parametrize("edge_features", [False, True])
@pytest.mark.parametrize(
    "whole, part",
    [
        ({"graph": "knn", "k": 5}, {"graph": "knn", "k": 2}),  # k = N - 1, and fewer
        ({"graph": "radius", "radius": 100.0}, {"graph": "radius", "radius": 0.5}),
    ],
    ids=["knn", "radius"],
)
def test_a_sparse_graph_that_reaches_everyone_is_the_full_graph(edge_features, whole, part):
    torch.manual_seed(0)
    model = GNModule(4, 4, num_steps=2, edge_in_features=3 if edge_features else 0)
    full = GNEmbedding(model, {G: 6}, edge_features=edge_features)
    td = _scene()
    expected = full(td.clone())[G, mkeys.EMBEDDING]
    reaching = GNEmbedding(model, {G: 6}, **whole, edge_features=edge_features)
    torch.testing.assert_close(reaching(td.clone())[G, mkeys.EMBEDDING], expected)
    fewer = GNEmbedding(model, {G: 6}, **part, edge_features=edge_features)
    assert not torch.allclose(fewer(td.clone())[G, mkeys.EMBEDDING], expected)


@pytest.mark.parametrize("graph, k", [("full", None), ("knn", 2)])
def test_sparse_and_full_embeddings_are_permutation_equivariant(graph, k):
    torch.manual_seed(0)
    gn = GNEmbedding(
        GNModule(4, 4, edge_in_features=3), {G: 6}, graph=graph, k=k, edge_features=True
    )
    td = _scene(seed=1)
    perm = torch.tensor([3, 0, 5, 1, 4, 2])
    shuffled = TensorDict(
        {(G, keys.NODE_STATE): td[G, keys.NODE_STATE][:, perm], HID: td[HID][:, perm]}, [4]
    )
    torch.testing.assert_close(
        gn(shuffled)[G, mkeys.EMBEDDING], gn(td)[G, mkeys.EMBEDDING][:, perm]
    )


def test_with_one_neighbour_an_agent_hears_only_its_nearest():
    """k-NN, one message step: agent 0's E depends on agent 1 (its nearest), not on far agents."""
    torch.manual_seed(0)
    gn = GNEmbedding(GNModule(4, 4), {G: 4}, graph="knn", k=1)
    pos = torch.tensor([[0.0, 0.0], [0.1, 0.0], [5.0, 5.0], [-5.0, 5.0]])
    x = torch.cat([torch.randn(4, 2), pos], -1).unsqueeze(0)
    td = TensorDict({(G, keys.NODE_STATE): x, HID: torch.zeros(1, 4, 8)}, [1])
    e = gn(td.clone())[G, mkeys.EMBEDDING]
    far = td.clone()
    far[G, keys.NODE_STATE][0, 2, :2] += 3.0  # a far agent's velocity
    assert torch.equal(gn(far)[G, mkeys.EMBEDDING][0, 0], e[0, 0])
    near = td.clone()
    near[G, keys.NODE_STATE][0, 1, :2] += 3.0  # the nearest agent's velocity
    assert not torch.allclose(gn(near)[G, mkeys.EMBEDDING][0, 0], e[0, 0])


def test_bad_graph_settings_are_refused():
    with pytest.raises(
        ValueError, match=r"embedding.k: a k-NN graph of 3 agents needs 1 <= k <= 2"
    ):
        GNEmbedding(GNModule(4, 4), {G: 3}, graph="knn", k=3)
    with pytest.raises(ValueError, match="embedding.graph: unknown 'ring'"):
        GNEmbedding(GNModule(4, 4), {G: 3}, graph="ring")
    with pytest.raises(ValueError, match="embedding.radius: a radius graph needs radius > 0"):
        GNEmbedding(GNModule(4, 4), {G: 3}, graph="radius", radius=0.0)
    with pytest.raises(ValueError, match="edge_in_features=3, this one has 0"):
        GNEmbedding(GNModule(4, 4), {G: 3}, edge_features=True)


@pytest.mark.parametrize("graph", [{"graph": "knn", "k": 1}, {"graph": "radius", "radius": 1.0}])
def test_the_own_action_embedding_uses_the_same_sparse_graph(graph):
    torch.manual_seed(0)
    model = GNModule(9, 4, edge_in_features=3)
    gn = GNEmbedding(model, {G: 3}, **graph, edge_features=True)
    td = _state_action_td()
    policy = torch.rand(4, 3, 5)
    e_own = gn(td.clone().set((G, mkeys.POLICY_ACTION), policy))[G, mkeys.EMBEDDING]
    for i in range(3):
        mixed = td.clone()
        action = mixed[G, keys.ACTION].clone()
        action[:, i] = policy[:, i]
        mixed[G, keys.ACTION] = action
        torch.testing.assert_close(e_own[:, i], gn(mixed)[G, mkeys.EMBEDDING][:, i])


def test_a_radius_graph_has_its_own_edges_per_world_and_an_agent_alone_hears_nothing():
    torch.manual_seed(0)
    gn = GNEmbedding(GNModule(4, 4), {G: 3}, graph="radius", radius=0.5)
    pos = torch.tensor(
        [[[0.0, 0.0], [0.2, 0.0], [3.0, 3.0]], [[0.0, 0.0], [2.0, 0.0], [3.0, 3.0]]]
    )  # world 0: agents 0 and 1 are neighbours; world 1: everyone is alone
    x = torch.cat([torch.randn(2, 3, 2), pos], -1)
    td = TensorDict({(G, keys.NODE_STATE): x, HID: torch.zeros(2, 3, 8)}, [2])
    e = gn(td.clone())[G, mkeys.EMBEDDING]
    moved = td.clone()
    moved[G, keys.NODE_STATE][:, 1, :2] += 3.0  # agent 1's velocity, in both worlds
    e2 = gn(moved)[G, mkeys.EMBEDDING]
    assert not torch.allclose(e2[0, 0], e[0, 0])  # world 0: agent 0 hears agent 1
    assert torch.equal(e2[1, 0], e[1, 0])  # world 1: agent 0 is alone
    assert torch.equal(e2[:, 2], e[:, 2])  # the far agent hears nobody


def test_a_radius_embedding_is_permutation_equivariant():
    torch.manual_seed(0)
    gn = GNEmbedding(
        GNModule(4, 4, edge_in_features=3), {G: 6}, graph="radius", radius=1.5, edge_features=True
    )
    td = _scene(seed=2)
    perm = torch.tensor([2, 5, 0, 4, 1, 3])
    shuffled = TensorDict(
        {(G, keys.NODE_STATE): td[G, keys.NODE_STATE][:, perm], HID: td[HID][:, perm]}, [4]
    )
    expected = gn(td)[G, mkeys.EMBEDDING][:, perm]
    torch.testing.assert_close(gn(shuffled)[G, mkeys.EMBEDDING], expected)


def test_a_normalized_embedding_maps_e_and_carries_the_hidden_graph_as_it_is():
    from marl_gn.modules import EmbeddingNorm

    model = GNModule(9, 4)
    norm = EmbeddingNorm("checkpoint", 8, mean=torch.randn(8), std=torch.rand(8) + 0.5)
    td = _state_action_td()
    plain = GNEmbedding(model, {G: 3})(td.clone())
    normed = GNEmbedding(model, {G: 3}, normalize=norm)(td.clone())
    assert torch.equal(normed[NEXT_HID], plain[NEXT_HID])  # h^t, read at t + 1: unchanged
    assert torch.equal(
        plain[NEXT_HID],
        model(torch.cat([td[G, keys.NODE_STATE], td[G, keys.ACTION]], -1), td[HID])[1],
    )
    assert torch.equal(normed[G, mkeys.EMBEDDING], norm(plain[G, mkeys.EMBEDDING]))
    policy = torch.rand(4, 3, 5)  # the actor loss's own-action pass is mapped the same way
    own = td.clone().set((G, mkeys.POLICY_ACTION), policy)
    plain_own = GNEmbedding(model, {G: 3})(own.clone())[G, mkeys.EMBEDDING]
    normed_own = GNEmbedding(model, {G: 3}, normalize=norm)(own.clone())[G, mkeys.EMBEDDING]
    assert torch.equal(normed_own, norm(plain_own))
    with pytest.raises(ValueError, match="embedding.normalize: a map of size 4"):
        GNEmbedding(model, {G: 3}, normalize=EmbeddingNorm("layernorm", 4))
