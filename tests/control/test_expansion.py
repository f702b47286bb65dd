"""Model-based value expansion: the imagined targets, checked against the environment itself."""

import pytest
import torch

from marl_gn import keys
from marl_gn.config import RecipeError, check_control
from marl_gn.config.model import MODEL_TASKS
from marl_gn.control.algorithm import build_algorithm
from marl_gn.control.builders import build_env, build_optimizers
from marl_gn.control.expansion import model_batch, model_errors
from marl_gn.control.update import update_step
from marl_gn.envs.imagined import IMAGINED_TASKS
from marl_gn.envs.torch_env import TorchMPEEnv
from marl_gn.modules import keys as mkeys

MAX_STEPS = 4  # episodes of 4 steps: a horizon of 3 crosses an episode's end


def expanded_overrides(algorithm, horizon, kind="simulator", *extra):
    return [
        f"control.algorithm={algorithm}",
        "env.backend=torch",
        f"env.max_steps={MAX_STEPS}",
        "control.frames_per_batch=40",
        f"control.model.kind={kind}",
        f"control.model.horizon={horizon}",
        *extra,
    ]


def expanded_setup(tiny, rollout, algorithm, horizon, kind="simulator", *extra):
    torch.manual_seed(0)
    cfg = tiny(*expanded_overrides(algorithm, horizon, kind, *extra))
    algo = build_algorithm(cfg, build_env(cfg))
    for loss in algo.losses.values():  # targets unlike the online networks
        for p in loss.target_actor_network_params.values(True, True):
            p.data.add_(0.1 * torch.randn_like(p))
        for p in loss.target_value_network_params.values(True, True):
            p.data.add_(0.1 * torch.randn_like(p))
    return cfg, algo, rollout(cfg, algo, frames=40).reshape(-1)


def hand_rolled_target(cfg, algo, batch, horizon):
    """y_i of every transition through a torch environment, one transition at a time."""
    loss, gamma, g = algo.losses["agents"], cfg.control.gamma, "agents"
    env = TorchMPEEnv("simple_spread", num_agents=3, num_envs=1, max_steps=100, seed=0)
    targets, expansions = [], []
    for i in range(batch.numel()):
        row = batch[i : i + 1]
        nxt = row.get(keys.NEXT)
        s = nxt.get((g, keys.NODE_STATE))
        td = env.set_state(pos=s[..., 2:], vel=s[..., :2], landmark_pos=nxt.get(keys.LANDMARK_POS))
        if algo.embedding is not None:
            td.set((g, mkeys.GN_HIDDEN), nxt.get((g, mkeys.GN_HIDDEN)))
        done = bool(nxt.get(keys.DONE).any())
        h = 0 if done else min(horizon, MAX_STEPS - int(nxt.get("step_count")))
        y = nxt.get((g, keys.REWARD)).clone()
        for k in range(1, h + 1):
            td = target_policy(algo, loss, td)
            hidden = td.get((keys.NEXT, g, mkeys.GN_HIDDEN), None)
            out = env.step(td.select(*td.keys()).exclude(keys.NEXT)).get(keys.NEXT)
            y = y + gamma**k * out.get((g, keys.REWARD))
            td = out.exclude((g, keys.REWARD))
            if hidden is not None:
                td.set((g, mkeys.GN_HIDDEN), hidden)
        td = target_policy(algo, loss, td)
        with loss.target_value_network_params.to_module(loss.value_network):
            q = loss.value_network(td).get((g, mkeys.STATE_ACTION_VALUE))
        targets.append(y + gamma ** (h + 1) * q)
        expansions.append(h)
    return torch.cat(targets), expansions


def target_policy(algo, loss, td):
    with torch.no_grad(), loss.target_actor_network_params.to_module(loss.actor_network):
        td = loss.actor_network(td)
    if algo.embedding is not None:
        algo.embedding(td)
    return td


@pytest.mark.parametrize(
    "algorithm,horizon", [("maddpg", 1), ("maddpg", 3), ("gn_maddpg", 3), ("ddpg", 3)]
)
def test_simulator_target_equals_the_environment_rolled_by_hand(tiny, rollout, algorithm, horizon):
    cfg, algo, batch = expanded_setup(tiny, rollout, algorithm, horizon)
    before = batch.clone()
    out = algo.expansion(algo, batch)
    assert (batch == before).all()  # the replayed transitions are kept as they were
    with torch.no_grad():
        _, meta = algo.losses["agents"].loss_value(out)
    expected, h = hand_rolled_target(cfg, algo, batch, horizon)
    assert sorted(set(h)) == sorted({0, *range(1, horizon + 1)})  # ends inside the horizon too
    steps = out.get(("agents", mkeys.STEPS_TO_NEXT_OBS))[:, 0, 0]
    assert steps.tolist() == [x + 1 for x in h]
    torch.testing.assert_close(meta["target_value"].reshape(-1), expected.reshape(-1))


@pytest.mark.parametrize(
    "device",
    [
        "cpu",
        pytest.param(
            "cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA-only")
        ),
    ],
)
@pytest.mark.parametrize(
    "algorithm,kind", [("maddpg", "simulator"), ("maddpg", "gn"), ("gn_maddpg", "in")]
)
def test_a_learner_built_on_a_device_expands_as_the_first_one(
    tiny, rollout, device, algorithm, kind
):
    """A second learner of the same recipe on ``device``, given the first one's weights, computes
    the same expanded targets from the same batch (on CUDA: the imagined world, the model and the
    rollout on the GPU), and its whole update runs there."""
    _cfg, algo, batch = expanded_setup(tiny, rollout, algorithm, 3, kind)
    other_cfg = tiny(*expanded_overrides(algorithm, 3, kind), f"device={device}")
    other = build_algorithm(other_cfg, build_env(other_cfg))
    other.load_state_dict(algo.state_dict())
    on_device = batch.to(device)
    with torch.no_grad():
        _, expected = algo.losses["agents"].loss_value(algo.expansion(algo, batch))
        out = other.expansion(other, on_device)
        _, got = other.losses["agents"].loss_value(out)
    assert got["target_value"].device.type == device
    steps = out.get(("agents", mkeys.STEPS_TO_NEXT_OBS))[:, 0, 0]
    assert steps.max() == 4  # expanded by the whole horizon somewhere
    torch.testing.assert_close(
        got["target_value"].cpu(), expected["target_value"], rtol=1e-4, atol=1e-4
    )
    metrics, _ = update_step(
        other, build_optimizers(other_cfg, other), on_device[:32], max_grad_norm=0.5
    )
    assert ("train/model/loss" in metrics) == (kind != "simulator")
    assert all(torch.isfinite(torch.as_tensor(v)) for v in metrics.values())


def test_an_imagined_termination_does_not_bootstrap(tiny, rollout):
    _cfg, algo, batch = expanded_setup(
        tiny, rollout, "maddpg", 2, "simulator", "env.task_kwargs={terminate_on_success: true}"
    )
    nxt = batch.get(keys.NEXT)
    landmarks = nxt.get(keys.LANDMARK_POS)
    state = torch.cat([torch.zeros_like(landmarks), landmarks], dim=-1)  # at rest on them
    nxt.set(("agents", keys.NODE_STATE), state)
    nxt.set("step_count", torch.ones_like(nxt.get("step_count")))
    for key in (keys.DONE, keys.TERMINATED, keys.TRUNCATED):
        nxt.set(key, torch.zeros_like(nxt.get(key)))
        nxt.set(("agents", key), torch.zeros_like(nxt.get(("agents", key))))
    out = algo.expansion(algo, batch)
    steps = out.get(("agents", mkeys.STEPS_TO_NEXT_OBS))[:, 0, 0]
    assert out.get((keys.NEXT, keys.TERMINATED)).all()  # imagined at the first step
    assert (steps == 2).all()  # one imagined step, then no bootstrap


def test_horizon_zero_is_the_model_free_target(tiny, rollout):
    _cfg, algo, batch = expanded_setup(tiny, rollout, "maddpg", 0, "gn")
    assert algo.expansion(algo, batch) is batch
    none = tiny("control.algorithm=maddpg")
    plain = build_algorithm(none, build_env(none))
    assert plain.dynamics is None and plain.expansion is None
    assert not any(k.startswith("dynamics") for k in plain.state_dict())
    assert any(k.startswith("dynamics") for k in algo.state_dict())


def test_a_learnt_model_in_the_update_trains_and_lowers_its_error(tiny, rollout):
    cfg, algo, _ = expanded_setup(tiny, rollout, "maddpg", 2, "gn", "control.model.lr=3e-3")
    batch = rollout(cfg, algo, frames=400).reshape(-1)
    optimizers = build_optimizers(cfg, algo)
    assert set(optimizers) == {"actor", "critic", "model"}

    class Replay:  # the replay buffer's storage, in collection order
        storage = batch

        def __len__(self):
            return batch.numel()

    first = model_errors(algo, Replay(), horizon=2)
    weights = [p.detach().clone() for p in algo.dynamics.parameters()]
    metrics, _ = update_step(algo, optimizers, batch[:64], max_grad_norm=0.5)
    assert metrics["train/model/loss"] > 0  # the update trains the model
    assert any(
        not torch.equal(w, p) for w, p in zip(weights, algo.dynamics.parameters(), strict=False)
    )
    losses = []
    for _ in range(300):  # the model's own part of the update, alone
        sample = batch[torch.randint(0, batch.numel(), (64,))]
        loss = algo.dynamics.loss(*model_batch(algo, sample))
        optimizers["model"].zero_grad()
        loss.backward()
        optimizers["model"].step()
        losses.append(loss.item())
    last = model_errors(algo, Replay(), horizon=2)
    assert set(first) == {"train/model/position_error_1", "train/model/position_error_2"}
    assert sum(losses[-10:]) < 0.5 * sum(losses[:10])
    assert last["train/model/position_error_1"] < 0.5 * first["train/model/position_error_1"]


@pytest.mark.parametrize(
    "overrides,key",
    [
        (["control.model.horizon=2"], "control.model.horizon"),
        (["control.model.kind=gn", "env.task=simple_push"], "control.model.kind"),
        (["control.model.kind=gn", "env.backend=vmas"], "control.model.kind"),
        (["control.model.kind=gn", "control.n_step=3"], "control.model.kind: .* control.n_step"),
        (["control.model.kind=simulator", "control.model.checkpoint=x.pt"], "checkpoint"),
        (["control.model.kind=gn", "control.model.train=false"], "control.model.train"),
    ],
)
def test_settings_that_do_not_fit_are_refused(tiny, overrides, key):
    with pytest.raises(RecipeError, match=key):
        check_control(tiny(*overrides))


def test_the_recipe_tasks_are_the_imagined_ones():
    assert MODEL_TASKS == IMAGINED_TASKS


def test_a_missing_model_checkpoint_is_a_recipe_error(tiny, tmp_path):
    cfg = tiny("control.model.kind=in", f"control.model.checkpoint={tmp_path / 'none.pt'}")
    with pytest.raises(RecipeError, match="control.model.checkpoint"):
        build_algorithm(cfg, build_env(cfg))


def test_model_errors_skip_starts_that_cross_an_episode(tiny, rollout):
    cfg, algo, _ = expanded_setup(tiny, rollout, "maddpg", 2, "mlp")
    batch = rollout(cfg, algo, frames=40)  # [env, time]: env rows follow each other

    class Replay:
        storage = batch.reshape(-1)

        def __len__(self):
            return batch.numel()

    assert set(model_errors(algo, Replay(), horizon=MAX_STEPS)) == {
        "train/model/position_error_1",
        f"train/model/position_error_{MAX_STEPS}",
    }
    # no trajectory of 5 steps fits in episodes of 4
    assert model_errors(algo, Replay(), horizon=MAX_STEPS + 1) == {}


def test_a_predict_checkpoint_starts_the_model_and_must_be_its_kind(tiny, tmp_path):
    from marl_gn.graph.checkpoint import save_predictor
    from marl_gn.modules import Predictor, model_kwargs

    kwargs = model_kwargs("in", num_agents=3, in_features=9, out_features=4, hidden_size=16)
    predictor = Predictor("in", kwargs)
    meta = {"target": "state", "scale": [0.3, 0.3, 0.03, 0.03]}
    path = save_predictor(
        tmp_path / "p.pt", predictor.net, model_name="in", model_kwargs=kwargs, meta=meta
    )
    cfg = tiny("control.model.kind=in", f"control.model.checkpoint={path}", "env.backend=torch")
    algo = build_algorithm(cfg, build_env(cfg))
    loaded = dict(algo.dynamics.predictor.net.state_dict())
    assert all(torch.equal(v, loaded[k]) for k, v in predictor.net.state_dict().items())
    assert algo.dynamics.scale.tolist() == pytest.approx(meta["scale"])
    frozen = tiny(
        "control.model.kind=in", f"control.model.checkpoint={path}", "control.model.train=false"
    )
    algo = build_algorithm(frozen, build_env(frozen))
    assert "model" not in build_optimizers(frozen, algo)
    assert not any(p.requires_grad for p in algo.dynamics.parameters())
    other = tiny("control.model.kind=gn", f"control.model.checkpoint={path}")
    with pytest.raises(RecipeError, match="holds the 'in' model, reading 9"):
        build_algorithm(other, build_env(other))
