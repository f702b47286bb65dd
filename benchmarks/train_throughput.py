"""Training throughput: marl_gn's DDPG family against the plain TorchRL wiring of MADDPG.

For each N, rows for the plain wiring (TorchRL's documentation: ``PettingZooWrapper`` over mpe2
simple_spread, ``Collector``, ``MultiAgentMLP`` actors ending in ``TanhDelta``, a centralized
``MultiAgentMLP`` critic, ``DDPGLoss`` with ``set_keys``) and for marl_gn's ``ddpg``, ``maddpg``
and ``gn_maddpg`` on the PettingZoo backend (``num_envs`` environments in one TensorDict) and on
VMAS. Columns:

* ``collect_fps``: frames per second of a ``Collector`` with the exploration policy;
* ``updates_s``: gradient updates per second (every group's actor and critic, soft update) on
  batches of ``--batch-size`` from a replay buffer;
* ``e2e_fps``: end-to-end frames per second of training at ``--updates-per-frame`` (openai/maddpg:
  0.01), ``1 / (1 / collect_fps + updates_per_frame / updates_s)``;
* ratios of each to the plain wiring at the same N.

Each number is the best of ``--repeats`` timings (other jobs share the CPU). Torch uses one thread.

With ``--updates-only`` it times only the updates (PettingZoo data): the hand-fused eager MADDPG
update (:func:`fused_maddpg`, the speed limit: the same networks and update with no TensorDict and
no TorchRL) and marl_gn's ``--algorithms``, with each row's rate relative to the fused one and
MADDPG's cost over the row's (docs/control.md, issue 14).

Usage:
    python benchmarks/train_throughput.py --ns 3 10 30 --frames 2000
    python benchmarks/train_throughput.py --updates-only --ns 3 10 --updates 8 --repeats 3
"""

from __future__ import annotations

import argparse
import itertools
import time
import warnings

import torch

warnings.filterwarnings("ignore")


def _best(fn, repeats: int) -> float:
    return max(fn() for _ in range(repeats))


def _collect_fps(collector, batches: int) -> float:
    it = iter(collector)
    next(it)  # warm-up batch
    start, frames = time.perf_counter(), 0
    for _ in range(batches):
        frames += next(it).numel()
    return frames / (time.perf_counter() - start)


def _updates_s(step, iters: int) -> float:
    step()
    start = time.perf_counter()
    for _ in range(iters):
        step()
    return iters / (time.perf_counter() - start)


def plain_torchrl(n: int, args) -> tuple[float, float]:
    """The MADDPG wiring of TorchRL's multi-agent DDPG tutorial on PettingZooWrapper."""
    from mpe2 import simple_spread_v3
    from tensordict.nn import TensorDictModule, TensorDictSequential
    from torchrl.collectors import Collector
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
    from torchrl.envs import PettingZooWrapper
    from torchrl.modules import (
        AdditiveGaussianModule,
        MultiAgentMLP,
        ProbabilisticActor,
        TanhDelta,
    )
    from torchrl.objectives import DDPGLoss, SoftUpdate, ValueEstimators

    env = PettingZooWrapper(
        simple_spread_v3.parallel_env(N=n, continuous_actions=True, max_cycles=25), use_mask=False
    )
    g = "agent"
    obs = env.observation_spec[g, "observation"].shape[-1]
    spec = env.full_action_spec_unbatched[g, "action"]
    net = MultiAgentMLP(obs, 5, n, centralized=False, share_params=False, depth=2, num_cells=64)
    actor = ProbabilisticActor(
        TensorDictModule(net, in_keys=[(g, "observation")], out_keys=[(g, "param")]),
        spec=spec,
        in_keys=[(g, "param")],
        out_keys=[(g, "action")],
        distribution_class=TanhDelta,
        distribution_kwargs={"low": spec.space.low, "high": spec.space.high},
        return_log_prob=False,
    )
    noise = AdditiveGaussianModule(spec=spec, annealing_num_steps=10**6, action_key=(g, "action"))
    cat = TensorDictModule(
        lambda o, a: torch.cat([o, a], -1),
        in_keys=[(g, "observation"), (g, "action")],
        out_keys=[(g, "obs_action")],
    )
    qnet = MultiAgentMLP(obs + 5, 1, n, centralized=True, share_params=False, depth=2, num_cells=64)
    critic = TensorDictSequential(
        cat, TensorDictModule(qnet, in_keys=[(g, "obs_action")], out_keys=[(g, "q")])
    )
    loss = DDPGLoss(actor, critic, delay_actor=True, delay_value=True)
    loss.set_keys(
        state_action_value=(g, "q"),
        reward=(g, "reward"),
        done=(g, "done"),
        terminated=(g, "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=0.95)
    updater = SoftUpdate(loss, tau=0.01)
    opt_a = torch.optim.Adam(loss.actor_network_params.values(True, True), lr=1e-2)
    opt_c = torch.optim.Adam(loss.value_network_params.values(True, True), lr=1e-2)
    collector = Collector(
        env, TensorDictSequential(actor, noise), frames_per_batch=100, total_frames=-1
    )
    fps = _best(lambda: _collect_fps(collector, args.frames // 100), args.repeats)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(10_000), batch_size=args.batch_size)
    it = iter(collector)
    while len(buffer) < args.batch_size:
        buffer.extend(next(it).reshape(-1))
    collector.shutdown()

    def step():
        out = loss(buffer.sample())
        total = out["loss_actor"] + out["loss_value"]
        opt_a.zero_grad()
        opt_c.zero_grad()
        total.backward()
        opt_a.step()
        opt_c.step()
        updater.step()

    return fps, _best(lambda s=step: _updates_s(s, args.updates), args.repeats)


def fused_maddpg(n: int, args):
    """The speed limit: MADDPG's update as one hand-fused eager PyTorch function.

    The same networks and update as ``control.algorithm=maddpg`` with the recipe defaults (2x64 ReLU
    actors ending in tanh onto [0, 1], 2x64 ReLU critics on ``[o_i, a_i, o_1, a_1, ..., o_N,
    a_N]``, per-agent weights; TD(0) targets from the target actors and critics, gamma 0.95; the
    actor loss of openai/maddpg, -Q_i at agent i's policy action and the others' replayed, plus
    1e-3 mean(p^2); Adam lr 1e-2 for actors and critics; gradient norm clipped at 0.5; soft update
    tau 0.01), written with per-agent weights ``[N, in, out]`` as batched matmuls (``baddbmm``)
    on random data of mpe2 simple_spread's sizes (observation 6N, action 5). No TensorDict, no
    TorchRL. Returns the ``step`` function.
    """
    b, obs_dim, act = args.batch_size, 6 * n, 5
    d = (obs_dim + act) * (n + 1)
    gen = torch.Generator().manual_seed(0)

    def net(sizes):
        return [
            p
            for i, o in itertools.pairwise(sizes)
            for p in (
                (torch.randn(n, i, o, generator=gen) / i**0.5).requires_grad_(),
                torch.zeros(n, 1, o).requires_grad_(),
            )
        ]

    def apply(params, x):  # x [N, B, in]
        for k in range(0, len(params), 2):
            x = torch.baddbmm(params[k + 1], x, params[k])
            if k + 2 < len(params):
                x = x.relu()
        return x

    actor, critic = net([obs_dim, 64, 64, act]), net([d, 64, 64, 1])
    t_actor = [p.detach().clone() for p in actor]
    t_critic = [p.detach().clone() for p in critic]
    opt_a, opt_c = torch.optim.Adam(actor, lr=1e-2), torch.optim.Adam(critic, lr=1e-2)
    obs, nobs = torch.randn(n, b, obs_dim), torch.randn(n, b, obs_dim)
    action, reward = torch.rand(n, b, act), torch.randn(n, b, 1)
    not_done = torch.ones(n, b, 1)
    eye = torch.eye(n, dtype=torch.bool).view(n, 1, n, 1)

    def act_fn(params, o):
        p = apply(params, o)
        return p, (p.tanh() + 1) / 2

    def critic_in(o, a, own=None):  # [N, B, d]: own slot, then every agent's (o, a)
        joint = torch.cat([o, a], -1).transpose(0, 1)  # [B, N, o + a]
        rows = joint.reshape(1, b, -1).expand(n, b, -1)
        if own is not None:
            mine = torch.cat([o, own], -1)  # [N, B, o + a]
            rows = torch.where(eye, mine.unsqueeze(2), joint.unsqueeze(0)).reshape(n, b, -1)
            return torch.cat([mine, rows], -1)
        return torch.cat([torch.cat([o, a], -1), rows], -1)

    def step():
        with torch.no_grad():
            _, na = act_fn(t_actor, nobs)
            y = reward + 0.95 * not_done * apply(t_critic, critic_in(nobs, na))
        loss_value = (apply(critic, critic_in(obs, action)) - y).square().mean()
        p, own = act_fn(actor, obs)
        q = apply([c.detach() for c in critic], critic_in(obs, action, own))
        loss_actor = -q.mean() + 1e-3 * p.square().mean()
        opt_a.zero_grad(set_to_none=True)
        opt_c.zero_grad(set_to_none=True)
        (loss_value + loss_actor).backward()
        torch.nn.utils.clip_grad_norm_(actor, 0.5)
        torch.nn.utils.clip_grad_norm_(critic, 0.5)
        opt_a.step()
        opt_c.step()
        with torch.no_grad():
            torch._foreach_lerp_(t_actor, [p.detach() for p in actor], 0.01)
            torch._foreach_lerp_(t_critic, [p.detach() for p in critic], 0.01)

    return step


def learner(
    algorithm: str, n: int, backend: str, num_envs: int, batch_size: int, overrides=(), recipe=None
):
    """marl_gn's learner, its optimizers, a filled replay buffer and a collector (the defaults,
    or ``recipe``'s settings: a recipe name or a file).

    Returns:
        (MultiAgentDDPG, dict, TensorDictReplayBuffer, Collector, RecipeConfig)
    """
    from torchrl.collectors import Collector

    from marl_gn.config import load_recipe
    from marl_gn.control import build_algorithm, build_env, build_optimizers, build_replay_buffer
    from marl_gn.modules import gn_hidden_primer
    from marl_gn.runs import mark_absent_modules
    from marl_gn.runs.allocator import tune_allocator

    mark_absent_modules()  # as the trainer's setup_runtime does
    tune_allocator()
    cfg = load_recipe(
        recipe or {},
        [
            f"control.algorithm={algorithm}",
            f"env.num_agents={n}",
            f"env.backend={backend}",
            f"env.num_envs={num_envs}",
            f"control.batch_size={batch_size}",
            f"control.replay.size={2 * batch_size}",
            *overrides,
        ],
    )
    env = build_env(cfg)
    algo = build_algorithm(cfg, env)
    if algo.embedding is not None:
        env.append_transform(gn_hidden_primer(algo.groups, algo.embedding.hidden_size, num_envs))
    per_batch = 25 * num_envs * max(1, 400 // (25 * num_envs))
    collector = Collector(
        env,
        algo.collector_policy,
        frames_per_batch=per_batch,
        total_frames=-1,
        reset_at_each_iter=True,
        auto_register_policy_transforms=False,
    )
    buffer = build_replay_buffer(cfg)
    it = iter(collector)
    views = bool(algo.view_keys())  # stored as the trainer stores them (store_views)
    dropped = algo.replay_exclude(keep_views=views)
    while len(buffer) < batch_size:
        batch = algo.store_views(next(it)) if views else next(it)
        buffer.extend(batch.reshape(-1).exclude("collector", *dropped))
    return algo, build_optimizers(cfg, algo), buffer, collector, cfg


def update_fn(algo, optimizers, buffer, cfg):
    """One update as the trainer makes it (``update_step`` with the recipe's settings)."""
    from marl_gn.control.trainer import update_step

    c = cfg.control

    def step():
        update_step(
            algo,
            optimizers,
            buffer.sample(),
            max_grad_norm=c.max_grad_norm,
            aux_weight=c.embedding.aux_weight,
            actor_reg=c.actor_reg,
        )

    return step


def marl_gn(algorithm: str, n: int, backend: str, num_envs: int, args) -> tuple[float, float]:
    """marl_gn's learner on its own environment layer (recipe defaults, openai/maddpg sizes)."""
    algo, optimizers, buffer, collector, cfg = learner(
        algorithm, n, backend, num_envs, args.batch_size, args.override
    )
    fps = 0.0
    if not args.updates_only:
        batches = max(1, args.frames // collector.frames_per_batch)
        fps = _best(lambda: _collect_fps(collector, batches), args.repeats)
    collector.shutdown()
    step = update_fn(algo, optimizers, buffer, cfg)
    return fps, _best(lambda s=step: _updates_s(s, args.updates), args.repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ns", type=int, nargs="+", default=[3, 10, 30])
    parser.add_argument("--frames", type=int, default=2000, help="frames per collection timing")
    parser.add_argument("--updates", type=int, default=20, help="updates per update timing")
    parser.add_argument("--batch-size", type=int, default=1024)
    parser.add_argument("--updates-per-frame", type=float, default=0.01)
    parser.add_argument("--num-envs", type=int, default=16, help="PettingZoo backend batch")
    parser.add_argument("--vmas-envs", type=int, default=1024, help="VMAS batch")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument(
        "--updates-only",
        action="store_true",
        help="only the update rows (PettingZoo data, --num-envs): the hand-fused MADDPG update "
        "and marl_gn's --algorithms, with cost ratios",
    )
    parser.add_argument("--algorithms", nargs="+", default=["ddpg", "maddpg", "gn_maddpg"])
    parser.add_argument("--override", nargs="*", default=[], help="recipe overrides (all rows)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.updates_only:
        updates_table(args)
        return
    upf = args.updates_per_frame

    def e2e(fps: float, ups: float) -> float:
        return 1.0 / (1.0 / fps + upf / ups)

    header = (
        f"{'N':>3} {'wiring':<28} {'collect_fps':>11} {'updates_s':>9} {'e2e_fps':>9} "
        f"{'x_fps':>6} {'x_upd':>6} {'x_e2e':>6}"
    )
    print(f"batch {args.batch_size}, {upf} updates per frame, torch threads 1")
    print(header)
    for n in args.ns:
        base_fps, base_ups = plain_torchrl(n, args)
        base = e2e(base_fps, base_ups)
        rows = [("plain TorchRL maddpg", base_fps, base_ups)]
        for backend, envs in (("pettingzoo", args.num_envs), ("vmas", args.vmas_envs)):
            for algorithm in ("ddpg", "maddpg", "gn_maddpg"):
                fps, ups = marl_gn(algorithm, n, backend, envs, args)
                rows.append((f"{algorithm} {backend}[{envs}]", fps, ups))
        for name, fps, ups in rows:
            end = e2e(fps, ups)
            print(
                f"{n:>3} {name:<28} {fps:>11.0f} {ups:>9.1f} {end:>9.0f} "
                f"{fps / base_fps:>6.2f} {ups / base_ups:>6.2f} {end / base:>6.2f}",
                flush=True,
            )


def updates_table(args) -> None:
    """Updates per second of the hand-fused MADDPG update and of marl_gn's algorithms.

    At each N every row is built first; then the rows are timed in turn, ``--repeats`` rounds,
    and each keeps its best round, so that load from other jobs hits all rows alike.
    """
    print(f"batch {args.batch_size}, torch threads 1, updates only, overrides {args.override}")
    print(
        f"{'N':>3} {'update':<24} {'updates_s':>9} {'ms':>8} {'x_fused':>8} "
        f"{'maddpg_cost/cost':>16}"
    )
    for n in args.ns:
        steps = {}
        if "maddpg" in args.algorithms:
            steps["fused eager maddpg"] = fused_maddpg(n, args)
        for algorithm in args.algorithms:
            algo, optimizers, buffer, collector, cfg = learner(
                algorithm, n, "pettingzoo", args.num_envs, args.batch_size, args.override
            )
            collector.shutdown()
            steps[algorithm] = update_fn(algo, optimizers, buffer, cfg)
        best = dict.fromkeys(steps, 0.0)
        for _ in range(args.repeats):
            for name, step in steps.items():
                best[name] = max(best[name], _updates_s(step, args.updates))
        ref, base = best.get("fused eager maddpg"), best.get("maddpg")
        for name, ups in best.items():
            x_fused = f"{ups / ref:8.2f}" if ref else f"{'':>8}"
            x_maddpg = f"{ups / base:16.2f}" if base else f"{'':>16}"
            print(
                f"{n:>3} {name:<24} {ups:>9.2f} {1e3 / ups:>8.1f} {x_fused} {x_maddpg}", flush=True
            )


if __name__ == "__main__":
    main()
