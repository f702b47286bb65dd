"""One gradient update: the critic loss falls, targets move by tau, bad losses stop it."""

from contextlib import nullcontext

import pytest
import torch

from marl_gn import keys
from marl_gn.control.builders import build_optimizers
from marl_gn.control.trainer import NonFiniteLossError, update_step

ALGORITHMS = ["ddpg", "maddpg", "gn_maddpg"]


def _critic_loss(algo, batch):
    return sum(loss(batch.clone())["loss_value"].mean() for loss in algo.losses.values()).item()


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_one_update_decreases_the_critic_loss_on_a_fixed_batch(built, algorithm):
    cfg, algo, batch = built(algorithm, "control.critic_lr=0.001", "control.actor_lr=0.001")
    optimizers = build_optimizers(cfg, algo)
    before = _critic_loss(algo, batch)
    update_step(algo, optimizers, batch.clone(), max_grad_norm=10.0)
    assert _critic_loss(algo, batch) < before


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_targets_move_by_tau_towards_the_online_networks(built, algorithm):
    cfg, algo, batch = built(algorithm, "control.tau=0.1")
    optimizers = build_optimizers(cfg, algo)
    loss = algo.losses[keys.AGENTS]
    pairs = [
        (loss.value_network_params, loss.target_value_network_params),
        (loss.actor_network_params, loss.target_actor_network_params),
    ]
    old_targets = [t.clone() for _, t in pairs]
    update_step(algo, optimizers, batch.clone(), max_grad_norm=10.0)
    for (online, target), old in zip(pairs, old_targets, strict=True):
        online, target, old = (x.data.flatten_keys() for x in (online, target, old))
        for name in target.keys(True, True):
            assert torch.allclose(target[name], 0.9 * old[name] + 0.1 * online[name], atol=1e-6)
        assert any(
            not torch.equal(target[k], old[k]) for k in target.keys(True, True)
        )  # they did move


def test_actor_critic_and_gn_parameters_have_separate_optimizers(built):
    cfg, algo, batch = built("gn_maddpg")
    gn_before = [p.clone() for p in algo.embedding.parameters()]
    actor = algo.actor_parameters(keys.AGENTS)
    optimizers = build_optimizers(cfg, algo)
    in_critic = {id(p) for g in optimizers["critic"].param_groups for p in g["params"]}
    in_actor = {id(p) for g in optimizers["actor"].param_groups for p in g["params"]}
    assert not in_actor & in_critic
    assert {id(p) for p in actor} == in_actor
    assert {id(p) for p in algo.embedding.parameters()} <= in_critic  # joint: trained by critic
    update_step(algo, optimizers, batch.clone(), max_grad_norm=10.0)
    assert any(
        not torch.equal(a, b) for a, b in zip(gn_before, algo.embedding.parameters(), strict=True)
    )


def test_auxiliary_state_prediction_loss_is_reported(built):
    cfg, algo, batch = built("gn_maddpg")
    out, priority = update_step(
        algo, build_optimizers(cfg, algo), batch.clone(), max_grad_norm=1.0, aux_weight=1.0
    )
    assert out["train/loss_aux"] > 0
    assert priority.shape == (batch.numel(),) and (priority >= 0).all()


def test_a_nan_loss_stops_before_any_parameter_changes(built):
    cfg, algo, batch = built("maddpg")
    batch[keys.NEXT, keys.AGENTS, keys.REWARD][0] = float("nan")
    before = {k: v.clone() for k, v in algo.state_dict().items()}
    with pytest.raises(NonFiniteLossError, match="train/loss_value=nan"):
        update_step(algo, build_optimizers(cfg, algo), batch, max_grad_norm=1.0)
    assert all(torch.equal(before[k], v) for k, v in algo.state_dict().items())


def test_actor_regularization_pulls_the_pre_tanh_outputs_towards_zero(built):
    cfg, algo, batch = built("gn_maddpg", "control.actor_lr=0.01")
    optimizers = build_optimizers(cfg, algo)
    before = algo.actor_param("agents", batch).square().mean()
    out, _ = update_step(algo, optimizers, batch.clone(), max_grad_norm=10.0, actor_reg=100.0)
    assert out["train/actor_reg"] == pytest.approx(before.item(), rel=1e-5)
    assert algo.actor_param("agents", batch).square().mean() < before


@pytest.mark.parametrize("actor_update", ["own", "joint"])
def test_the_actor_regularization_reads_the_actor_loss_pass(built, monkeypatch, actor_update):
    # openai/maddpg's p_reg reads the policy pass of its loss; TorchRL's joint DDPGLoss gives no
    # such output, so that update runs the actors once more
    cfg, algo, batch = built("maddpg", f"control.actor_update={actor_update}")
    optimizers = build_optimizers(cfg, algo)
    before = algo.actor_param("agents", batch).square().mean().item()
    calls = []
    actor_param = algo.actor_param
    monkeypatch.setattr(algo, "actor_param", lambda *a: calls.append(a) or actor_param(*a))
    out, _ = update_step(algo, optimizers, batch.clone(), max_grad_norm=10.0, actor_reg=1.0)
    assert out["train/actor_reg"] == pytest.approx(before, rel=1e-6)
    assert len(calls) == (0 if actor_update == "own" else 1)


@pytest.mark.parametrize(
    ("setting", "expected"),
    [(["control.embedding.lr=null"], 0.01), (["control.embedding.lr=0.0005"], 5e-4)],
)
def test_the_gn_module_learns_at_its_own_rate_when_set(built, setting, expected):
    cfg, algo, _ = built("gn_maddpg", "control.critic_lr=0.01", *setting)
    groups = build_optimizers(cfg, algo)["critic"].param_groups
    gn = {id(p) for p in algo.embedding.parameters()}
    (gn_group,) = [g for g in groups if {id(p) for p in g["params"]} == gn]
    assert gn_group["lr"] == pytest.approx(expected)
    assert all(g["lr"] == pytest.approx(0.01) for g in groups if g is not gn_group)


def _count_gn_passes(algo):
    calls = []
    algo.embedding.model.register_forward_hook(lambda *_: calls.append(1))
    return calls


@pytest.mark.parametrize(
    ("overrides", "shared", "alone"),
    [
        # critic loss and target actor; the target critic and the actor loss reuse them (the
        # actor regularization reads the actor loss's pass)
        ((), 2, 5),
        # E on actions: the actor's own-action E is its own batched pass; the policy reads h
        (("control.embedding.inputs=node_state_action",), 3, 4),
    ],
)
def test_an_update_runs_the_gn_once_per_distinct_input_with_the_same_result(
    built, monkeypatch, overrides, shared, alone
):
    runs = {}
    for name in ("shared", "alone"):
        cfg, algo, batch = built("gn_maddpg", *overrides)
        if name == "alone":
            monkeypatch.setattr(type(algo), "shared_passes", lambda self: nullcontext())
            monkeypatch.setattr(type(algo), "replayed_views", lambda self, batch: nullcontext())
        calls = _count_gn_passes(algo)
        metrics, priority = update_step(
            algo, build_optimizers(cfg, algo), batch.clone(), max_grad_norm=0.5, actor_reg=1e-3
        )
        runs[name] = (len(calls), metrics, priority, algo.state_dict())
    assert runs["shared"][0] == shared and runs["alone"][0] == alone
    assert runs["shared"][1] == runs["alone"][1]  # bit for bit
    assert torch.equal(runs["shared"][2], runs["alone"][2])
    after, before = runs["shared"][3], runs["alone"][3]
    assert after.keys() == before.keys()
    assert all(torch.equal(after[k], before[k]) for k in after)


@pytest.mark.parametrize("algorithm", ["ddpg", "maddpg"])
def test_a_compiled_update_gives_the_eager_losses(built, monkeypatch, algorithm):
    # inductor needs minutes on two CPU cores; aot_eager traces the same graphs (TorchDynamo and
    # AOTAutograd, forward and backward) and runs them eagerly
    compile_ = torch.compile
    monkeypatch.setattr(torch, "compile", lambda m, **kw: compile_(m, backend="aot_eager", **kw))
    runs = []
    for flag in ("false", "true"):
        cfg, algo, batch = built(algorithm, f"control.compile={flag}")
        optimizers = build_optimizers(cfg, algo)
        runs.append(
            [update_step(algo, optimizers, batch.clone(), max_grad_norm=0.5)[0] for _ in range(2)]
        )
        runs[-1].append(algo.state_dict())
    (*eager, eager_state), (*compiled, compiled_state) = runs
    for a, b in zip(eager, compiled, strict=True):
        assert a.keys() == b.keys()
        assert all(b[k] == pytest.approx(a[k], rel=1e-4, abs=1e-6) for k in a)
    assert all(torch.allclose(eager_state[k], compiled_state[k], atol=1e-5) for k in eager_state)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_the_flat_soft_update_is_torchrl_soft_update_bit_for_bit(built, algorithm):
    from torchrl.objectives import SoftUpdate

    _, algo, _ = built(algorithm, "control.tau=0.3")
    updater = algo.updaters[keys.AGENTS]
    with torch.no_grad():
        for p in algo.losses[keys.AGENTS].parameters():  # online networks away from the targets
            p.add_(torch.randn_like(p))
    want = {}
    for key, source in updater._sources.items():
        target = updater._targets.get(f"target_{key}").data.clone()
        SoftUpdate._step(updater, source, target)  # TorchRL's own step on a copy
        want[key] = target
    updater.step()
    for key, target in want.items():
        got = updater._targets.get(f"target_{key}").data
        assert sorted(got.keys(True, True)) == sorted(target.keys(True, True))
        assert all(torch.equal(got[k], target[k]) for k in target.keys(True, True))
        assert not all(
            torch.equal(got[k], updater._sources[key][k]) for k in target.keys(True, True)
        )


QUICKSTART = [  # the quickstart's critics: TD3's twin heads, delayed policy, E read by the policy
    "control.policy_obs=local",
    "control.policy_sees_embedding=true",
    "control.td3.twin_critics=true",
    "control.td3.target_noise=0.1",
    "control.td3.target_noise_clip=0.25",
    "control.td3.policy_delay=2",
    "control.actor_reg=0.001",
]


def test_a_gn_maddpg_update_runs_the_gn_module_once_at_t_and_once_at_t_plus_1(built, monkeypatch):
    """Twin critics, the value and actor losses, the target actor and the target critics share
    the GN module's passes: one on the replayed states, one on the next states, on the delayed
    updates (critics alone) and on those that train the actors too."""
    from marl_gn.modules import GNEmbedding

    cfg, algo, batch = built("gn_maddpg", *QUICKSTART)
    optimizers = build_optimizers(cfg, algo)
    inputs = []
    real = GNEmbedding.step

    def counted(self, tensordict):
        inputs.append(tensordict.get((keys.AGENTS, keys.NODE_STATE)))
        return real(self, tensordict)

    monkeypatch.setattr(GNEmbedding, "step", counted)
    for actors in (False, True):  # policy_delay 2: the first update trains the critics alone
        assert algo.actor_update_due() == actors
        inputs.clear()
        update_step(algo, optimizers, batch.clone(), max_grad_norm=10.0, actor_reg=0.001)
        now, nxt = (
            batch.get((keys.AGENTS, keys.NODE_STATE)),
            batch.get((keys.NEXT, keys.AGENTS, keys.NODE_STATE)),
        )
        assert len(inputs) == 2, actors
        assert {torch.equal(x, now) for x in inputs} == {True, False}
        assert any(torch.equal(x, nxt) for x in inputs)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_an_update_runs_each_network_once_per_input_it_needs(built, monkeypatch, algorithm):
    """TD3's update, for every algorithm: the critic head Q1 at t (value loss), at t + 1
    (target) and at t again (actor loss, on the updates that train the actors); the twin at t and
    t + 1; the actor at t + 1 (target) and at t (actor loss, whose pass also gives the actor
    regularization). Nothing else is recomputed."""
    from marl_gn.modules import keys as mkeys

    cfg, algo, batch = built(algorithm, *QUICKSTART)
    optimizers = build_optimizers(cfg, algo)
    loss = algo.losses[keys.AGENTS]
    twin = loss.twin_value_network
    counts = {}

    def count(name):
        def hook(module, args, output):
            counts[name] = counts.get(name, 0) + 1

        return hook

    heads = [m for m in loss.value_network.modules() if hasattr(m, "out_keys")]
    (q1,) = [m for m in heads if m.out_keys == [(keys.AGENTS, mkeys.STATE_ACTION_VALUE)]]
    hooks = [q1.register_forward_hook(count("q1")), twin.register_forward_hook(count("twin"))]
    hooks.append(loss.actor_network.register_forward_hook(count("actor")))
    expected = {
        False: {"q1": 2, "twin": 2, "actor": 1},  # delayed: critics at t and t + 1
        True: {"q1": 3, "twin": 2, "actor": 2},
    }
    for actors in (False, True):
        counts.clear()
        update_step(algo, optimizers, batch.clone(), max_grad_norm=10.0, actor_reg=0.001)
        assert counts == expected[actors], actors
    for h in hooks:
        h.remove()


def test_an_update_computes_the_local_view_once_at_t_and_once_at_t_plus_1(built, monkeypatch):
    """The quickstart's learner reads the local view in the actor and the critic, at t and
    t + 1 (targets): on both phases of the delayed policy it is computed once per input, and
    the update is the one without sharing, bit for bit."""
    from marl_gn.modules import local_obs

    extra = ["control.critic_obs=local", *QUICKSTART]
    calls = []
    real = local_obs.local_observation

    def counted(node_state, *args):
        calls.append(node_state)
        return real(node_state, *args)

    runs = {}
    for shared in (True, False):
        cfg, algo, batch = built("gn_maddpg", *extra)
        optimizers = build_optimizers(cfg, algo)
        if not shared:
            monkeypatch.setattr(type(algo), "shared_passes", lambda self: nullcontext())
            monkeypatch.setattr(type(algo), "replayed_views", lambda self, batch: nullcontext())
        monkeypatch.setattr(local_obs, "local_observation", counted)
        losses = []
        for _ in range(2):  # policy_delay 2: the critics alone, then the actors too
            calls.clear()
            metrics, _ = update_step(algo, optimizers, batch.clone(), max_grad_norm=10.0)
            losses.append(metrics)
            if shared:
                now = batch.get((keys.AGENTS, keys.NODE_STATE))
                assert len(calls) == 2
                assert sum(torch.equal(x, now) for x in calls) == 1
            else:
                assert len(calls) > 2  # the sharing is what removes the other passes
        runs[shared] = (losses, [p.detach().clone() for p in algo.parameters()])
        monkeypatch.undo()
    assert runs[True][0] == runs[False][0]
    for a, b in zip(runs[True][1], runs[False][1], strict=True):
        assert torch.equal(a, b)


def test_stored_local_views_are_taken_and_give_the_same_update(built, monkeypatch):
    """With the views at t and t + 1 stored with the transitions, an update computes no view
    of the replayed states, and it is the update that computes them, bit for bit."""
    from marl_gn.modules import local_obs

    extra = ["control.critic_obs=local", *QUICKSTART]
    calls = []
    real = local_obs.local_observation
    monkeypatch.setattr(local_obs, "local_observation", lambda *a: calls.append(1) or real(*a))
    runs = {}
    for stored in (True, False):
        cfg, algo, batch = built("gn_maddpg", *extra)
        optimizers = build_optimizers(cfg, algo)
        assert algo.view_keys()  # the actor's and critic's view, at t and t + 1
        if stored:
            batch = algo.store_views(batch)
            assert all(k in batch.keys(True, True) for k in algo.view_keys())
        losses = []
        for _ in range(2):  # policy_delay 2: the critics alone, then the actors too
            calls.clear()
            metrics, _ = update_step(algo, optimizers, batch.clone(), max_grad_norm=10.0)
            losses.append(metrics)
            assert (len(calls) == 0) if stored else (len(calls) == 2)
        runs[stored] = (losses, [p.detach().clone() for p in algo.parameters()])
    assert runs[True][0] == runs[False][0]
    for a, b in zip(runs[True][1], runs[False][1], strict=True):
        assert torch.equal(a, b)
