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
from marl_gn.modules import GNEmbedding, build_gn_model, gn_hidden_primer
from marl_gn.modules import keys as mkeys

G = keys.AGENTS
HID, NEXT_HID = (G, mkeys.GN_HIDDEN), (keys.NEXT, G, mkeys.GN_HIDDEN)


def test_embedding_equals_the_gn_module_hidden_state():
    model = GNModule(4, 4)
    gn = GNEmbedding(model, {G: 3})
    x, h = torch.randn(2, 3, 4), torch.randn(2, 3, 8)
    td = gn(TensorDict({(G, keys.NODE_STATE): x, HID: h}, [2]))
    assert torch.equal(td[G, mkeys.EMBEDDING], model(x, h)[1])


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


@pytest.mark.parametrize("mode", ["frozen", "finetune"])
def test_loads_a_predictor_checkpoint(tmp_path, mode):
    kwargs = {"in_features": 4, "out_features": 4, "hidden_size": 6}
    saved = GNModule(**kwargs)
    path = save_predictor(tmp_path / "gn.pt", saved, model_name="gn", model_kwargs=kwargs)
    model = build_gn_model(mode, checkpoint=path)
    x = torch.randn(3, 3, 4)
    assert torch.equal(model(x)[1], saved(x)[1])
    trainable = [p.requires_grad for p in model.parameters()]
    assert all(trainable) if mode == "finetune" else not any(trainable)


def test_checkpoint_of_another_model_or_missing_is_an_error(tmp_path):
    from marl_gn.graph import MLPModel

    kwargs = {"num_nodes": 3, "in_features": 4, "out_features": 4}
    path = save_predictor(
        tmp_path / "mlp.pt", MLPModel(**kwargs), model_name="mlp", model_kwargs=kwargs
    )
    with pytest.raises(ValueError, match="holds a 'mlp' model"):
        build_gn_model("frozen", checkpoint=path)
    with pytest.raises(ValueError, match="needs a predictor checkpoint"):
        build_gn_model("finetune")
    with pytest.raises(ValueError, match="unknown mode 'fixed'"):
        build_gn_model("fixed")
