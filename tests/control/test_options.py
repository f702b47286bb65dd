"""Training-loop options checked by their effect: each test fails when its option does nothing.

Gradient clipping (``control.max_grad_norm``, in the update and the dynamics model's warm-up),
the exploration noise's annealing, prioritized replay's priorities and importance weights, the
deterministic evaluation of a Gumbel-softmax policy, the weights of the actor regularization and
of the GN auxiliary loss, ``control.updates_per_batch``, the reward scale of value expansion and
the scale of TD3's target smoothing.
A run resumed equal to an uninterrupted one passes when both are broken the same way: these read
the effect itself.
"""

import pytest
import torch

from marl_gn import keys
from marl_gn.control import trainer
from marl_gn.control.builders import build_optimizers
from marl_gn.control.diagnostics import exploration_scales
from marl_gn.control.evaluation import Evaluator
from marl_gn.control.update import PRIORITY_WEIGHT, update_step, warm_up_dynamics
from marl_gn.modules import keys as mkeys
from marl_gn.runs import read_metrics

G = keys.AGENTS
UNCLIPPED = 1e9  # a clip no gradient reaches
TINY_CLIP = 1e-5  # a clip every gradient of these networks exceeds
MODEL = [  # a GN dynamics model trained in the update (value expansion on the torch backend)
    "env.backend=torch",
    "control.model.kind=gn",
    "control.model.horizon=1",
]


def _record_steps(optimizers):
    """Wrap every optimizer's ``step`` to keep, per call, each parameter group's gradients as
    the step reads them (after clipping): ``{name: [[[grad, ...] per group] per step]}``."""
    seen = {name: [] for name in optimizers}
    for name, opt in optimizers.items():

        def step(*args, _real=opt.step, _opt=opt, _seen=seen[name], **kwargs):
            _seen.append([[_grad(p) for p in group["params"]] for group in _opt.param_groups])
            return _real(*args, **kwargs)

        opt.step = step
    return seen


def _grad(p: torch.Tensor) -> torch.Tensor:
    return torch.zeros_like(p) if p.grad is None else p.grad.detach().clone()


def _norm(grads) -> float:
    return float(torch.linalg.vector_norm(torch.stack([g.norm() for g in grads])))


def _update_grads(built, algorithm, *overrides, **kwargs):
    """The gradients each optimizer stepped with in one update of a freshly built learner."""
    cfg, algo, batch = built(algorithm, *overrides)
    optimizers = build_optimizers(cfg, algo)
    seen = _record_steps(optimizers)
    update_step(algo, optimizers, batch.clone(), **kwargs)
    return {name: steps[0] for name, steps in seen.items()}  # the one step of each


# --- gradient clipping ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("algorithm", "overrides"),
    [("maddpg", []), ("gn_maddpg", []), ("maddpg", MODEL)],
    ids=["maddpg", "gn_maddpg", "maddpg_model"],
)
def test_clipping_scales_each_parameter_group_to_max_grad_norm(built, algorithm, overrides):
    """clip_grad_norm_ per parameter group: every group's gradient as stepped is the unclipped
    one times max_grad_norm / its norm (actors, critics, the GN module's own group, the model)."""
    raw = _update_grads(built, algorithm, *overrides, max_grad_norm=UNCLIPPED)
    clipped = _update_grads(built, algorithm, *overrides, max_grad_norm=TINY_CLIP)
    expected = {"actor", "critic"} | ({"model"} if overrides else set())
    assert set(raw) == set(clipped) == expected
    if algorithm == "gn_maddpg":
        assert len(clipped["critic"]) == 2  # the critics and the GN module, clipped apart
    for name in expected:
        for unclipped, stepped in zip(raw[name], clipped[name], strict=True):
            norm = _norm(unclipped)
            assert norm > 10 * TINY_CLIP, name  # the clip binds
            coef = TINY_CLIP / (norm + 1e-6)  # torch's clip_grad_norm_
            assert _norm(stepped) == pytest.approx(coef * norm, rel=1e-4), name
            for a, b in zip(unclipped, stepped, strict=True):
                torch.testing.assert_close(b, a * coef, rtol=1e-4, atol=1e-12)


def test_the_training_loop_clips_at_the_recipe_s_max_grad_norm(tiny, rollout, tmp_path):
    cfg = tiny("control.algorithm=maddpg", f"control.max_grad_norm={TINY_CLIP}")
    run = trainer.build_training(cfg, tmp_path)
    seen = _record_steps(run.optimizers)
    metrics = trainer._learn(run, rollout(cfg, run.algo, frames=100), started=0.0)
    assert run.counters["updates"] == 1
    assert metrics["train/agents/critic_grad_norm"] > 10 * TINY_CLIP  # before clipping
    assert metrics["train/agents/actor_grad_norm"] > 10 * TINY_CLIP
    for name in ("actor", "critic"):
        (step,) = seen[name]
        assert all(_norm(group) <= TINY_CLIP * (1 + 1e-5) for group in step), name


class _FixedReplay:
    """A replay buffer that always gives the same batch (``sample`` is all the warm-up asks)."""

    def __init__(self, batch):
        self.batch = batch

    def sample(self):
        return self.batch.clone()


@pytest.mark.parametrize("clip", [UNCLIPPED, TINY_CLIP])
def test_the_dynamics_warm_up_makes_its_updates_clipped_at_max_grad_norm(built, clip):
    cfg, algo, batch = built(
        "maddpg", *MODEL, "control.model.warmup_updates=3", f"control.max_grad_norm={clip}"
    )
    optimizers = build_optimizers(cfg, algo)
    seen = _record_steps(optimizers)
    warm_up_dynamics(cfg, algo, optimizers, _FixedReplay(batch[:64]))
    assert len(seen["model"]) == 3 and not seen["actor"] and not seen["critic"]
    norms = [_norm(group) for (group,) in seen["model"]]
    if clip == UNCLIPPED:
        assert min(norms) > 10 * TINY_CLIP
    else:
        assert max(norms) <= TINY_CLIP and min(norms) > 0.99 * TINY_CLIP


# --- exploration annealing -----------------------------------------------------------------------

ANNEALING = [
    "control.exploration.sigma_init=0.5",
    "control.exploration.sigma_end=0.1",
]


def _linear(batches: int, steps: int) -> float:
    """The noise scale after ``batches`` batches, annealed over ``steps``: 0.5 down to 0.1."""
    return 0.5 - (0.5 - 0.1) * min(batches, steps) / steps


@pytest.mark.parametrize("kind", ["gaussian", "ou"])
def test_the_noise_scale_falls_linearly_from_sigma_init_to_sigma_end(built, kind):
    # annealing_frames 400 in batches of 50 frames: 8 annealing steps, one per batch
    _, algo, _ = built(
        "ddpg",
        f"control.exploration.kind={kind}",
        *ANNEALING,
        "control.exploration.annealing_frames=400",
    )
    for batches in range(11):
        scale = exploration_scales(algo)["train/agents/exploration_scale"]
        assert scale == pytest.approx(_linear(batches, 8), abs=1e-6), batches
        algo.step_exploration()
    assert scale == pytest.approx(0.1, abs=1e-6)  # it stays at sigma_end


def test_the_loop_anneals_the_noise_once_per_batch_as_logged(tiny, tmp_path):
    # 300 frames in batches of 50, the scale logged after every batch; 200 frames = 4 batches
    cfg = tiny(
        "control.algorithm=ddpg",
        "control.warmup_frames=1000",  # no update: the noise alone
        *ANNEALING,
        "control.exploration.annealing_frames=200",
    )
    trainer.train(cfg, tmp_path)
    logged = read_metrics(tmp_path)["train/agents/exploration_scale"]
    assert [s for s, _ in logged] == [50, 100, 150, 200, 250, 300]
    assert [v for _, v in logged] == pytest.approx(
        [_linear(s // 50, 4) for s, _ in logged], abs=1e-6
    )
    assert logged[-1][1] == pytest.approx(0.1, abs=1e-6)


# --- prioritized replay --------------------------------------------------------------------------


def _tree(buffer, index):
    """The sum tree's entries at ``index``: ``(priority + eps) ** alpha`` (TorchRL)."""
    tree = buffer.sampler.state_dict()["_sum_tree"]
    return torch.as_tensor(tree[torch.as_tensor(index)], dtype=torch.float64)


def test_a_training_round_sets_the_sampled_priorities_to_their_td_errors(
    tiny, rollout, tmp_path, monkeypatch
):
    cfg = tiny(
        "control.algorithm=maddpg",
        "control.replay.prioritized=true",
        "control.replay.alpha=0.5",
        "control.replay.beta=0.7",
        "control.updates_per_batch=2",
    )
    run = trainer.build_training(cfg, tmp_path)
    calls = []
    real = trainer.update_step

    def recorded(algo, optimizers, batch, **kwargs):
        metrics, priority = real(algo, optimizers, batch, **kwargs)
        calls.append((batch.get("index").clone(), priority.detach().clone()))
        return metrics, priority

    monkeypatch.setattr(trainer, "update_step", recorded)
    trainer._learn(run, rollout(cfg, run.algo, frames=100), started=0.0)
    assert len(calls) == 2
    eps = run.buffer.sampler.state_dict()["_eps"]
    updated = torch.zeros(100, dtype=torch.bool)
    for index, priority in calls[::-1]:  # the last update's value stays where both sampled
        fresh = ~updated[index]
        got = _tree(run.buffer, index[fresh])
        want = (priority[fresh].double() + eps) ** 0.5
        torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-7)
        updated[index] = True
    initial = (1.0 + eps) ** 0.5  # the default priority of a new transition
    assert not torch.allclose(
        _tree(run.buffer, updated.nonzero().squeeze(-1)), torch.tensor(initial, dtype=torch.float64)
    )
    rest = _tree(run.buffer, (~updated).nonzero().squeeze(-1))
    torch.testing.assert_close(rest, torch.full_like(rest, initial))
    sample = run.buffer.sample()  # importance weights (p_i / p_min) ** -beta
    p, p_min = _tree(run.buffer, sample["index"]), _tree(run.buffer, torch.arange(100)).min()
    torch.testing.assert_close(
        sample[PRIORITY_WEIGHT].double(), (p / p_min) ** -0.7, rtol=1e-5, atol=0
    )


def test_the_importance_weights_weigh_every_transition_s_losses(built):
    cfg, algo, batch = built("maddpg")
    batch = batch[:32].clone()
    weight = torch.linspace(0.0, 2.0, 32)
    loss = algo.losses[G]
    with torch.no_grad():
        out = loss(batch.clone())  # [32, N] per transition and agent
    batch.set(PRIORITY_WEIGHT, weight)
    metrics, _ = update_step(algo, build_optimizers(cfg, algo), batch, max_grad_norm=1.0)
    for name in ("loss_value", "loss_actor"):
        per_row = out[name]
        assert per_row.shape == (32, 3)
        weighted = (per_row * weight.unsqueeze(-1)).mean().item()
        assert metrics[f"train/{name}"] == pytest.approx(weighted, rel=1e-5)
        assert weighted != pytest.approx(per_row.mean().item(), rel=1e-3)  # the weights matter


# --- deterministic evaluation of a Gumbel-softmax policy -----------------------------------------


class _Recorded:
    """A policy that keeps the action and the logits of every step it takes."""

    def __init__(self, policy):
        self.policy, self.steps = policy, []

    def __call__(self, td):
        td = self.policy(td)
        self.steps.append(td.select((G, keys.ACTION), (G, mkeys.ACTOR_PARAM)).clone())
        return td


def test_a_gumbel_softmax_policy_is_evaluated_on_the_softmax_of_its_logits(built):
    cfg, algo, _ = built("maddpg", "control.action=gumbel_softmax", "control.exploration.kind=none")
    evaluator = Evaluator(cfg)
    runs = []
    for seed in (1, 2):  # other global random streams: a sample would draw other actions
        torch.manual_seed(seed)
        policy = _Recorded(algo.policy)
        runs.append((evaluator.evaluate(policy), policy.steps))
    (first, steps), (second, again) = runs
    assert first == second
    assert len(steps) == cfg.env.max_steps
    for step, other in zip(steps, again, strict=True):
        action, logits = step.get((G, keys.ACTION)), step.get((G, mkeys.ACTOR_PARAM))
        torch.testing.assert_close(action, logits.softmax(-1), rtol=0, atol=1e-7)
        assert torch.equal(action, other.get((G, keys.ACTION)))
    assert not torch.allclose(action, action.new_full(action.shape, 0.2))  # logits, not zeros


# --- weights of the actor regularization and of the auxiliary GN loss -----------------------------


def _difference(a, b):
    return [[x - y for x, y in zip(ga, gb, strict=True)] for ga, gb in zip(a, b, strict=True)]


def _assert_linear_in_the_weight(grads, name):
    """grad(w) = grad(0) + w grad(term): grad(2) - grad(0) is twice grad(1) - grad(0), not 0."""
    one = _difference(grads[1.0][name], grads[0.0][name])
    two = _difference(grads[2.0][name], grads[0.0][name])
    assert any(bool(d.abs().max() > 1e-6) for group in one for d in group), name
    for g1, g2 in zip(one, two, strict=True):
        for d1, d2 in zip(g1, g2, strict=True):
            torch.testing.assert_close(d2, 2 * d1, rtol=1e-3, atol=1e-6)


def test_actor_reg_adds_its_weight_times_the_regularizer_s_gradient(built):
    grads = {
        w: _update_grads(built, "maddpg", max_grad_norm=UNCLIPPED, actor_reg=w)
        for w in (0.0, 1.0, 2.0)
    }
    _assert_linear_in_the_weight(grads, "actor")
    for w in (1.0, 2.0):  # the critics' gradient does not read it
        for a, b in zip(grads[w]["critic"], grads[0.0]["critic"], strict=True):
            assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


def test_aux_weight_adds_its_weight_times_the_auxiliary_loss_s_gradient(built):
    grads = {
        w: _update_grads(built, "gn_maddpg", max_grad_norm=UNCLIPPED, aux_weight=w)
        for w in (0.0, 1.0, 2.0)
    }
    _assert_linear_in_the_weight(grads, "critic")  # the GN module's group is the critics'


# --- the loop's round of updates -----------------------------------------------------------------


def test_the_loop_makes_updates_per_batch_updates_with_the_recipe_s_settings(
    tiny, rollout, tmp_path, monkeypatch
):
    cfg = tiny(
        "control.algorithm=gn_maddpg",
        "control.updates_per_batch=3",
        "control.max_grad_norm=0.75",
        "control.actor_reg=0.25",
        "control.embedding.aux_weight=0.5",
    )
    run = trainer.build_training(cfg, tmp_path)
    calls = []
    real = trainer.update_step

    def recorded(algo, optimizers, batch, **kwargs):
        calls.append((batch.get("index").clone(), kwargs))
        return real(algo, optimizers, batch, **kwargs)

    monkeypatch.setattr(trainer, "update_step", recorded)
    metrics = trainer._learn(run, rollout(cfg, run.algo, frames=100), started=0.0)
    assert len(calls) == 3 and run.counters["updates"] == 3 == metrics["train/updates"]
    for _, kwargs in calls:
        assert (kwargs["max_grad_norm"], kwargs["actor_reg"]) == (0.75, 0.25)
        assert kwargs["aux_weight"] == 0.5
    assert [kwargs["diagnostics"] for _, kwargs in calls] == [False, False, True]  # the last
    indices = [index for index, _ in calls]
    assert not torch.equal(indices[0], indices[1]) and not torch.equal(indices[1], indices[2])
    assert metrics["train/actor_reg"] > 0 and metrics["train/loss_aux"] > 0


# --- the reward scale of value expansion ---------------------------------------------------------


def test_value_expansion_scales_the_imagined_rewards_by_reward_scale(tiny, rollout):
    from marl_gn.control.algorithm import build_algorithm
    from marl_gn.control.builders import build_env

    expansion = ["control.algorithm=maddpg", "env.backend=torch", "env.max_steps=4"]
    expansion += ["control.frames_per_batch=40", "control.model.kind=simulator"]
    expansion += ["control.model.horizon=2"]
    out, batch = {}, None
    for scale in (1.0, 0.5):
        torch.manual_seed(0)
        cfg = tiny(*expansion, f"control.reward_scale={scale}")
        algo = build_algorithm(cfg, build_env(cfg))
        if batch is None:
            batch = rollout(cfg, algo, frames=40).reshape(-1)
        out[scale] = algo.expansion(algo, batch.clone())
    reward = batch.get((keys.NEXT, G, keys.REWARD))
    imagined = {s: o.get((keys.NEXT, G, keys.REWARD)) - reward for s, o in out.items()}
    assert bool((imagined[1.0].abs() > 1e-3).any())  # some targets are expanded
    torch.testing.assert_close(imagined[0.5], 0.5 * imagined[1.0])
    steps = (G, mkeys.STEPS_TO_NEXT_OBS)
    assert torch.equal(out[0.5].get(steps), out[1.0].get(steps))


# --- TD3's target policy smoothing at the recipe's scale -----------------------------------------


def _targets(params, network, td):
    with torch.no_grad(), params.to_module(network):
        network(td)
    return td


@pytest.mark.parametrize("sigma", [0.05, 0.3])
def test_the_target_actions_are_smoothed_by_the_recipe_s_target_noise(built, sigma):
    """y = r + gamma (1 - terminated) Q'(s', clamp(mu'(s') + sigma z)), z ~ N(0, 1), with a clip
    that no draw reaches: the noise's scale is ``control.td3.target_noise`` itself."""
    cfg, algo, batch = built(
        "ddpg", f"control.td3.target_noise={sigma}", "control.td3.target_noise_clip=10.0"
    )
    loss, td = algo.losses[G], batch[:8].clone()
    action_key, q_key = (G, keys.ACTION), (G, mkeys.STATE_ACTION_VALUE)
    nxt = _targets(loss.target_actor_network_params, loss.actor_network, td.get(keys.NEXT).clone())
    torch.manual_seed(7)  # the smoothing noise is the loss's one random draw
    action = nxt.get(action_key)
    nxt.set(action_key, (action + sigma * torch.randn_like(action)).clamp(0.0, 1.0))  # mpe2's box
    q = _targets(loss.target_value_network_params, loss.value_network, nxt).get(q_key)
    live = (~td.get((keys.NEXT, G, keys.TERMINATED))).float()
    reward = td.get((keys.NEXT, G, keys.REWARD))
    expected = (reward + cfg.control.gamma * live * q).squeeze(-1)
    torch.manual_seed(7)
    _, out = loss.loss_value(td.clone())
    torch.testing.assert_close(out["target_value"], expected)
