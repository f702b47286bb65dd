"""TD3 / MATD3 (``control.td3``): off changes nothing; on, the clipped double-Q target, the
smoothed target actions and the delayed actor updates against hand computations."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import DDPGLoss, ValueEstimators

from marl_gn import keys
from marl_gn.config import RecipeError, check_control
from marl_gn.control.builders import build_env, build_optimizers, network_bytes
from marl_gn.control.checkpoint import CHECKPOINT_FILE, load_checkpoint
from marl_gn.control.losses import OwnActionDDPGLoss
from marl_gn.control.td3 import OwnActionTD3Loss, TargetSmoothing, TD3DDPGLoss
from marl_gn.control.trainer import train
from marl_gn.control.update import update_step
from marl_gn.modules import keys as mkeys
from marl_gn.runs import read_metrics

G = keys.AGENTS
Q = keys.group_key(G, mkeys.STATE_ACTION_VALUE)
Q2 = keys.group_key(G, mkeys.TWIN_STATE_ACTION_VALUE)
ACTION = keys.group_key(G, keys.ACTION)
TD3_ON = [
    "control.td3.twin_critics=true",
    "control.td3.target_noise=0.1",
    "control.td3.policy_delay=2",
]


def _hand_batch(batch, n=6):
    """``n`` replayed transitions with rewards and terminations set by hand."""
    td = batch[:n].clone()
    reward = torch.arange(n * 3, dtype=torch.float32).reshape(n, 3, 1) / 10 - 0.5
    terminated = torch.zeros(n, 3, 1, dtype=torch.bool)
    terminated[:2] = True  # ended by the task: no bootstrap
    td.set((keys.NEXT, G, keys.REWARD), reward)
    td.set((keys.NEXT, G, keys.TERMINATED), terminated)
    td.set((keys.NEXT, G, keys.DONE), terminated.clone())
    return td, reward.squeeze(-1), (~terminated).squeeze(-1).float()


def _run(params, network, td):
    with torch.no_grad(), params.to_module(network):
        network(td)
    return td


def _loss(cls, actor, critic, gamma, **kwargs):
    """A group loss configured as :func:`~marl_gn.control.algorithm.make_group_loss` does."""
    loss = cls(
        actor,
        critic,
        delay_actor=True,
        delay_value=True,
        reduction="none",
        use_prioritized_weights=False,
        **kwargs,
    )
    loss.set_keys(
        state_action_value=Q,
        reward=(G, keys.REWARD),
        done=(G, keys.DONE),
        terminated=(G, keys.TERMINATED),
        priority=(G, mkeys.TD_ERROR),
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
    return loss


@pytest.mark.parametrize("update", ["own", "joint"])
def test_off_builds_the_ddpg_losses_and_no_extra_state(built, update):
    _, algo, _ = built("maddpg", f"control.actor_update={update}")
    assert type(algo.losses[G]) is (OwnActionDDPGLoss if update == "own" else DDPGLoss)
    assert not any("twin" in k or k == "update_count" for k in algo.state_dict())
    assert algo.actor_update_due()


@pytest.mark.filterwarnings("ignore:No target network updater")
@pytest.mark.parametrize("algorithm", ["maddpg", "gn_maddpg"])
@pytest.mark.parametrize("update", ["own", "joint"])
def test_the_td3_loss_with_neither_change_is_the_ddpg_loss_to_the_bit(built, algorithm, update):
    cfg, algo, batch = built(algorithm)
    net = algo.losses[G]
    kwargs = {"group": G} if update == "own" else {}
    plain = OwnActionDDPGLoss if update == "own" else DDPGLoss
    mine = OwnActionTD3Loss if update == "own" else TD3DDPGLoss
    gamma = cfg.control.gamma
    a = _loss(plain, net.actor_network, net.value_network, gamma, **kwargs)(batch.clone())
    b = _loss(mine, net.actor_network, net.value_network, gamma, **kwargs)(batch.clone())
    assert set(a.keys()) <= set(b.keys())
    for k in a.keys():  # noqa: SIM118 (iterating a TensorDict runs over its batch)
        assert torch.equal(a[k], b[k]), k


@pytest.mark.parametrize("update", ["own", "joint"])
def test_twin_critics_regress_on_r_plus_gamma_min_of_the_two_target_critics(built, update):
    cfg, algo, batch = built(
        "ddpg", "control.td3.twin_critics=true", f"control.actor_update={update}"
    )
    loss = algo.losses[G]
    td, reward, bootstrap = _hand_batch(batch)

    def target_q(twin_shift=0.0):
        with torch.no_grad():  # Q2' shifted by its output bias: the two cross on this batch
            list(loss.target_twin_value_network_params.values(True, True))[-1].add_(twin_shift)
        nxt = td.get(keys.NEXT).clone()
        _run(loss.target_actor_network_params, loss.actor_network, nxt)
        _run(loss.target_value_network_params, loss.value_network, nxt)
        _run(loss.target_twin_value_network_params, loss.twin_value_network, nxt)
        return nxt.get(Q).squeeze(-1), nxt.get(Q2).squeeze(-1)

    q1, q2 = target_q()
    q1, q2 = target_q((q1 - q2).median().item())
    assert (q1 < q2).any() and (q2 < q1).any()  # the minimum picks each of them somewhere
    expected = reward + cfg.control.gamma * bootstrap * torch.minimum(q1, q2)  # [6, N]

    now = td.clone()
    _run(loss.value_network_params, loss.value_network, now)
    _run(loss.twin_value_network_params, loss.twin_value_network, now)
    p1, p2 = now.get(Q).squeeze(-1), now.get(Q2).squeeze(-1)

    out = loss(td.clone())
    torch.testing.assert_close(out["target_value"], expected)
    torch.testing.assert_close(out["loss_value"], (p1 - expected) ** 2 + (p2 - expected) ** 2)
    torch.testing.assert_close(
        out["td_error"], torch.maximum((p1 - expected) ** 2, (p2 - expected) ** 2)
    )
    # the actor loss reads Q1 (ddpg: Q_i sees a_i alone, so own and joint agree)
    policy = td.clone()
    loss.actor_network(policy)
    _run(loss.value_network_params, loss.value_network, policy)
    torch.testing.assert_close(out["loss_actor"], -policy.get(Q).squeeze(-1))


def test_smoothing_noise_is_clipped_and_the_actions_stay_in_the_box():
    low, high = torch.zeros(5), torch.ones(5)
    smooth = TargetSmoothing(ACTION, low, high, sigma=2.0, clip=0.3)
    action = torch.rand(400, 3, 5)
    action[:10], action[10:20] = 0.0, 1.0
    torch.manual_seed(0)
    noise = smooth.noise(action)
    assert noise.abs().max() == pytest.approx(0.3)
    assert (noise.abs() == 0.3).float().mean() > 0.8  # sigma 2: most draws clipped
    torch.manual_seed(0)
    out = smooth(TensorDict({ACTION: action.clone()}, [400])).get(ACTION)
    assert torch.equal(out, (action + noise).clamp(low, high))
    assert bool((out >= 0).all() and (out <= 1).all())
    assert bool(((out - action).abs() <= 0.3 + 1e-6).all())
    assert (out[:10] == 0).any() and (out[10:20] == 1).any()  # clamped at the bounds
    assert not torch.equal(out, action.clamp(low, high))
    with pytest.raises(ValueError, match="td3"):
        TargetSmoothing(ACTION, low, high, sigma=0.0, clip=0.3)


def test_the_target_reads_the_smoothed_target_actions(built):
    cfg, algo, batch = built(
        "ddpg", "control.td3.target_noise=0.15", "control.td3.target_noise_clip=0.1"
    )
    loss = algo.losses[G]
    td, reward, bootstrap = _hand_batch(batch)
    spec = build_env(cfg).action_spec[G, keys.ACTION].space
    nxt = td.get(keys.NEXT).clone()
    _run(loss.target_actor_network_params, loss.actor_network, nxt)
    clean = nxt.clone()
    torch.manual_seed(7)
    action = nxt.get(ACTION)
    noise = (torch.randn_like(action) * 0.15).clamp(-0.1, 0.1)  # not TD3's default 0.2
    nxt.set(ACTION, (action + noise).clamp(spec.low[0], spec.high[0]))
    _run(loss.target_value_network_params, loss.value_network, nxt)
    _run(loss.target_value_network_params, loss.value_network, clean)
    expected = reward + cfg.control.gamma * bootstrap * nxt.get(Q).squeeze(-1)
    unsmoothed = reward + cfg.control.gamma * bootstrap * clean.get(Q).squeeze(-1)
    torch.manual_seed(7)  # the smoothing noise is the loss's one random draw
    _, out = loss.loss_value(td.clone())
    torch.testing.assert_close(out["target_value"], expected)
    assert not torch.allclose(out["target_value"], unsmoothed)


def _snapshot(params):
    return [p.detach().clone() for p in params]


def _moved(before, params):
    return any(not torch.equal(a, b) for a, b in zip(before, params, strict=True))


@pytest.mark.parametrize("update", ["own", "joint"])
def test_policy_delay_2_trains_the_actors_and_moves_the_targets_on_even_updates(built, update):
    cfg, algo, batch = built(
        "maddpg", "control.td3.policy_delay=2", "control.tau=0.1", f"control.actor_update={update}"
    )
    optimizers = build_optimizers(cfg, algo)
    loss = algo.losses[G]

    def targets():
        return [
            *loss.target_actor_network_params.values(True, True),
            *loss.target_value_network_params.values(True, True),
        ]

    for update_index in range(1, 5):
        even = update_index % 2 == 0
        actor, critic = algo.actor_parameters(G), algo.critic_parameters(G)
        before = _snapshot(actor), _snapshot(critic), _snapshot(targets())
        metrics, _ = update_step(
            algo, optimizers, batch.clone(), max_grad_norm=10.0, actor_reg=1e-3
        )
        assert _moved(before[0], actor) == even
        assert _moved(before[1], critic)  # the critics learn on every update
        assert _moved(before[2], targets()) == even
        assert ("train/loss_actor" in metrics) == even == ("train/actor_reg" in metrics)
        assert int(algo.update_count) == update_index
        steps = optimizers["actor"].state[actor[0]].get("step", 0)
        assert int(steps) == update_index // 2  # Adam counts the actor's own steps


def test_the_twin_reads_the_same_gn_embedding_which_the_critic_optimizer_holds_once(built):
    passes = {}
    for twin in ("false", "true"):
        cfg, algo, batch = built("gn_maddpg", f"control.td3.twin_critics={twin}")
        calls = []
        algo.embedding.model.register_forward_hook(lambda *_, calls=calls: calls.append(1))
        optimizers = build_optimizers(cfg, algo)
        gn_before = _snapshot(algo.embedding.parameters())
        update_step(algo, optimizers, batch.clone(), max_grad_norm=10.0)
        passes[twin] = len(calls)
        assert _moved(gn_before, list(algo.embedding.parameters()))
    assert passes["true"] == passes["false"]  # no GN pass of its own for Q2
    loss = algo.losses[G]
    in_critic = [id(p) for g in optimizers["critic"].param_groups for p in g["params"]]
    twin_ids = {id(p) for p in loss.twin_value_network_params.values(True, True)}
    gn_ids = {id(p) for p in algo.embedding.parameters()}
    assert twin_ids <= set(in_critic) and gn_ids <= set(in_critic)
    assert len(in_critic) == len(set(in_critic))  # each once


def test_the_memory_estimate_counts_the_twin_critic(built):
    cfg, _, _ = built("maddpg", "control.share_params=false")
    twin, _, _ = built("maddpg", "control.share_params=false", "control.td3.twin_critics=true")
    env = build_env(cfg)
    c = cfg.control
    n, cells, depth = 3, c.network.num_cells, c.network.depth
    critic_in = 18 + 5 + n * (18 + 5)
    head = critic_in * cells + (depth - 1) * cells * cells + cells
    assert network_bytes(twin, env) - network_bytes(cfg, env) == 5 * 4 * n * head


def test_target_noise_with_gumbel_softmax_actions_names_the_setting(tiny):
    cfg = tiny("control.action=gumbel_softmax", "control.exploration.kind=none")
    cfg.control.td3.target_noise = 0.1
    with pytest.raises(RecipeError, match="control.td3.target_noise"):
        check_control(cfg)


def _curves(run_dir):
    return {k: v for k, v in read_metrics(run_dir).items() if not k.startswith("time/")}


class _Crash(Exception):
    pass


@pytest.mark.parametrize("algorithm", ["ddpg", "maddpg", "gn_maddpg"])
def test_a_td3_run_trains_and_resumes_exactly(tiny, tmp_path, algorithm):
    cfg = tiny(
        f"control.algorithm={algorithm}",
        "deterministic=true",
        "control.total_frames=250",  # updates at frames 100, 150, 200, 250
        "control.eval.every_frames=250",  # the final evaluation alone
        *TD3_ON,
    )
    whole = train(cfg, tmp_path / "whole")

    def crash(frames):
        if frames == 150:  # after the checkpoint at 100, before the one at 200
            raise _Crash

    with pytest.raises(_Crash):
        train(cfg, tmp_path / "resumed", on_batch=crash)
    state = load_checkpoint(tmp_path / "resumed" / CHECKPOINT_FILE)
    assert state["counters"]["updates"] == int(state["algo"]["update_count"]) == 1  # mid-phase
    resumed = train(cfg, tmp_path / "resumed", resume=True)
    assert (resumed.frames, resumed.updates) == (whole.frames, whole.updates) == (250, 4)
    curves = _curves(tmp_path / "whole")
    assert len(curves["train/loss_actor"]) == 2 < len(curves["train/loss_value"])  # 2nd, 4th
    assert _curves(tmp_path / "resumed") == curves
    assert resumed.final_eval == whole.final_eval


@pytest.mark.parametrize("algorithm", ["ddpg", "gn_maddpg"])
def test_the_twin_critic_reads_the_entity_encoding_when_the_critic_does(built, algorithm):
    # critic_obs: entity replaces o_i in the critic input: the twin head reads that input too
    _, algo, batch = built(algorithm, "control.critic_obs=entity", "control.td3.twin_critics=true")
    out = algo.losses[G](batch)
    assert torch.isfinite(out["loss_value"]).all()
    q1 = out["pred_value"]
    assert q1.shape == (batch.shape[0], 3)
