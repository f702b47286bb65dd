"""The GN embedding of a recipe in the learner: the map of E (normalize), the auxiliary loss's
units, and their refusals."""

import pytest
import torch
from tensordict import TensorDict

from marl_gn import keys
from marl_gn.config import RecipeError
from marl_gn.control.algorithm import build_algorithm
from marl_gn.control.builders import build_env, build_optimizers
from marl_gn.control.update import update_step
from marl_gn.graph.checkpoint import load_predictor, save_predictor
from marl_gn.graph.module import GNModule
from marl_gn.modules import keys as mkeys

G = keys.AGENTS
HID, NEXT_HID = (G, mkeys.GN_HIDDEN), (keys.NEXT, G, mkeys.GN_HIDDEN)


def _build(tiny, *overrides):
    torch.manual_seed(0)
    cfg = tiny("control.algorithm=gn_maddpg", *overrides)
    return cfg, build_algorithm(cfg, build_env(cfg))


def _loaded(path, mode="frozen"):
    return [f"control.embedding.mode={mode}", f"control.embedding.checkpoint={path}"]


def test_with_checkpoint_statistics_the_critic_sees_standardized_e_on_the_predictors_data(
    tiny, tmp_path, tiny_predictor
):
    path, data = tiny_predictor(tmp_path / "gn.pt")
    _, algo = _build(tiny, *_loaded(path), "control.embedding.normalize=checkpoint")
    _, plain = _build(tiny, *_loaded(path))
    assert plain.embedding.normalize is None  # none: no module, today's embedding
    assert list(algo.state_dict()) == list(plain.state_dict())  # the map holds no state
    critic, actor, model = algo.losses[G].value_network, algo.actors[G], algo.embedding.model
    hidden, seen = torch.zeros(4, 3, 8), []
    with torch.no_grad():
        for t in range(data.num_steps):
            td = TensorDict(
                {
                    (G, keys.OBSERVATION): data.observation[:, t],
                    (G, keys.NODE_STATE): data.state[:, t],
                    (G, keys.ACTION): data.action[:, t],
                    HID: hidden,
                },
                [4],
            )
            # the policy of an embedding on actions reads h^{t-1}, mapped as E
            read = actor(td.clone())[G, mkeys.ACTOR_INPUT][..., -8:]
            assert torch.equal(read, algo.embedding.normalize(hidden))
            td = critic(td)
            raw = model(torch.cat([data.state[:, t], data.action[:, t]], -1), hidden)[1]
            assert torch.equal(td[NEXT_HID], raw)  # carried to t + 1 as the GN module gives it
            seen.append(td[G, mkeys.CRITIC_INPUT][..., -8:])  # the critic's [o_i, a_i, E_i]
            hidden = raw
    e = torch.stack(seen).reshape(-1, 8)
    torch.testing.assert_close(e.mean(0), torch.zeros(8), atol=1e-3, rtol=0)
    torch.testing.assert_close(e.std(0, correction=0), torch.ones(8), atol=1e-3, rtol=0)


def test_the_environment_carries_the_unmapped_hidden_graph(tiny, tmp_path, tiny_predictor):
    path, _ = tiny_predictor(tmp_path / "gn.pt")
    cfg, algo = _build(tiny, *_loaded(path), "control.embedding.normalize=checkpoint")
    env = build_env(cfg, hidden_size=8)
    with torch.no_grad():
        td = env.rollout(4, algo.collector_policy, break_when_any_done=False)
        x = torch.cat([td[G, keys.NODE_STATE], td[G, keys.ACTION]], -1)
        raw = algo.embedding.model(x, td[HID])[1]  # all steps at once: equal to float precision
    torch.testing.assert_close(td[NEXT_HID], raw)
    assert torch.equal(td[HID][:, 1:], td[NEXT_HID][:, :-1])  # h^t read at t + 1, unmapped
    assert torch.equal(td[G, mkeys.EMBEDDING], algo.embedding.normalize(td[NEXT_HID]))


def test_layernorm_gives_each_agents_e_zero_mean_and_unit_variance(built):
    _, algo, batch = built("gn_maddpg", "control.embedding.normalize=layernorm")
    with torch.no_grad():
        td = algo.losses[G].value_network(batch.clone())
        raw = algo.embedding.model(batch[G, keys.NODE_STATE], batch[HID])[1]
    e = td[G, mkeys.CRITIC_INPUT][..., -8:]
    torch.testing.assert_close(e.mean(-1), torch.zeros(e.shape[:-1]), atol=1e-5, rtol=0)
    torch.testing.assert_close(e.var(-1, correction=0), torch.ones(e.shape[:-1]), atol=1e-3, rtol=0)
    assert torch.equal(td[NEXT_HID], raw)


@pytest.mark.parametrize("mode", ["joint", "finetune"])
def test_the_auxiliary_loss_is_in_the_predictors_units(built, tmp_path, tiny_predictor, mode):
    path, _ = tiny_predictor(tmp_path / "gn.pt")
    loaded = _loaded(path, mode) if mode == "finetune" else []
    cfg, algo, batch = built("gn_maddpg", *loaded, "control.embedding.aux_weight=1.0")
    now, nxt = batch[G, keys.NODE_STATE], batch[keys.NEXT, G, keys.NODE_STATE]
    with torch.no_grad():  # by hand: the decoder's output against the change it was taught
        x = torch.cat([now, batch[G, keys.ACTION]], -1) if mode == "finetune" else now
        pred = algo.embedding.model(x, batch[HID])[0]
    if mode == "finetune":  # marl-gn predict's target: (s_{t+1} - s_t) / scale
        scale = torch.tensor(load_predictor(path)[1]["meta"]["scale"])
        expected = (pred - (nxt - now) / scale).square().mean()
        assert not torch.allclose(expected, (pred - (nxt - now)).square().mean(), rtol=0.1)
    else:  # a new module learns the change itself
        expected = (pred - (nxt - now)).square().mean()
    out, _ = update_step(
        algo, build_optimizers(cfg, algo), batch.clone(), max_grad_norm=1.0, aux_weight=1.0
    )
    assert out["train/loss_aux"] == pytest.approx(expected.item(), rel=1e-6)


def test_an_action_predictor_or_an_unknown_scale_refuses_the_auxiliary_loss(
    tiny, tmp_path, tiny_predictor
):
    action, _ = tiny_predictor(tmp_path / "action.pt", target="action")
    with pytest.raises(RecipeError, match="holds an action predictor") as info:
        _build(tiny, *_loaded(action, "finetune"), "control.embedding.aux_weight=0.5")
    assert info.value.key == "control.embedding.aux_weight"
    kwargs = {"in_features": 9, "out_features": 4}  # a GN state model without marl-gn's meta
    bare = save_predictor(
        tmp_path / "bare.pt", GNModule(**kwargs), model_name="gn", model_kwargs=kwargs
    )
    with pytest.raises(RecipeError, match="needs the scale") as info:
        _build(tiny, *_loaded(bare, "finetune"), "control.embedding.aux_weight=0.5")
    assert info.value.key == "control.embedding.aux_weight"


def test_a_checkpoint_without_statistics_loads_but_refuses_normalize_checkpoint(
    tiny, tmp_path, tiny_predictor
):
    old, _ = tiny_predictor(tmp_path / "old.pt", stats=False)  # before they were stored
    assert _build(tiny, *_loaded(old))[1].embedding.normalize is None
    assert _build(tiny, *_loaded(old), "control.embedding.normalize=layernorm")[1].embedding
    with pytest.raises(RecipeError, match="old.pt holds none") as info:
        _build(tiny, *_loaded(old), "control.embedding.normalize=checkpoint")
    assert info.value.key == "control.embedding.normalize"


def _gn_checkpoint(path, *, target="action", hidden_size=8, meta=None):
    """A GN predictor checkpoint of ``target`` with ``meta`` (``None``: as marl-gn predict's)."""
    in_features, out_features = (4, 5) if target == "action" else (9, 4)
    kwargs = {"in_features": in_features, "out_features": out_features}
    kwargs |= {"hidden_size": hidden_size, "hidden_features": hidden_size}
    written = {"task": "simple_spread", "backend": "torch", "num_agents": 3, "target": target}
    meta = written if meta is None else meta
    return save_predictor(path, GNModule(**kwargs), model_name="gn", model_kwargs=kwargs, meta=meta)


def _fit(tiny, path, *overrides):
    from marl_gn.control.embedding import LoadedModel, check_loaded_model

    cfg = tiny("control.algorithm=gn_maddpg", *_loaded(path), *overrides)
    return check_loaded_model(cfg, LoadedModel.of_checkpoint(path))


def test_a_loaded_gn_module_that_fits_the_recipe_is_noted_where_it_reads_what_inputs_null_says(
    tiny, tmp_path
):
    action, state = (
        _gn_checkpoint(tmp_path / "a.pt"),
        _gn_checkpoint(tmp_path / "s.pt", target="state"),
    )
    assert _fit(tiny, action) == [
        f"control.embedding.inputs: node_state ({action} is an action predictor)"
    ]
    assert _fit(tiny, action, "control.embedding.inputs=node_state") == []  # what it says
    assert _fit(tiny, state, "control.embedding.inputs=node_state_action") == []
    assert _fit(
        tiny, state, "env.backend=pettingzoo", "control.embedding.inputs=node_state_action"
    ) == [
        f"env.backend: {state} was trained on torch, this run is on pettingzoo (the same "
        "simulator semantics)"
    ]


def test_a_loaded_gn_module_trained_with_another_n_is_noted_and_unrecorded_metadata_too(
    tiny, tmp_path
):
    six = _gn_checkpoint(
        tmp_path / "six.pt",
        meta={"task": "simple_spread", "backend": "torch", "num_agents": 6, "target": "action"},
    )
    (note,) = _fit(tiny, six, "control.embedding.inputs=node_state")
    assert note == (
        f"env.num_agents: {six} was trained with 6 agents, this run has 3 (the GN module is "
        "size-agnostic)"
    )
    bare = _gn_checkpoint(tmp_path / "bare.pt", meta={})
    (note,) = _fit(tiny, bare, "control.embedding.inputs=node_state")
    assert note.endswith("does not record its task, backend, target, num_agents (not checked)")


@pytest.mark.parametrize(
    ("checkpoint", "overrides", "key", "message"),
    [
        ({"hidden_size": 16}, [], "hidden_size", "8, but the GN module of {p} has hidden_size 16"),
        (
            {},
            ["control.embedding.hidden_features=16"],
            "hidden_features",
            "set control.embedding.hidden_features=8",
        ),
        (
            {},
            ["control.embedding.num_steps=2"],
            "num_steps",
            "2, but the GN module of {p} has num_steps 1",
        ),
        (
            {},
            ["control.embedding.inputs=node_state_action"],
            "inputs",
            "node_state_action, but {p} is an action predictor",
        ),
        (
            {"meta": {"task": "simple_tag"}},
            [],
            "checkpoint",
            "{p} predicts simple_tag, and this run's env.task is simple_spread",
        ),
        ({"meta": {"backend": "vmas"}}, [], "checkpoint", "{p} was trained on the vmas backend"),
        (
            {"meta": {"target": "state"}},
            [],
            "checkpoint",
            "{p} holds a predictor of target 'state' whose GN module reads node_state",
        ),
    ],
    ids=["hidden_size", "hidden_features", "num_steps", "inputs", "task", "backend", "target"],
)
def test_a_loaded_gn_module_that_cannot_be_what_the_recipe_says_is_refused(
    tiny, tmp_path, checkpoint, overrides, key, message
):
    path = _gn_checkpoint(tmp_path / "p.pt", **checkpoint)
    with pytest.raises(RecipeError) as info:
        _fit(tiny, path, *overrides)
    assert info.value.key == f"control.embedding.{key}"
    assert message.format(p=path) in info.value.message
