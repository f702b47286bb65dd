"""The training loop of the DDPG family: collect, store, sample, update, log, checkpoint.

:func:`train` reads top to bottom; everything it uses is built by ``marl_gn.control.builders`` and
:func:`~marl_gn.control.algorithm.build_algorithm`. :func:`update_step` is one gradient update of
every group (``loss_actor + loss_value`` summed explicitly, separate Adam optimizers, gradient
clipping, soft target update).

Determinism: each collection batch starts new episodes from seeds given by the batch index
(PettingZoo backend), and checkpoints are written between batches with every random state, so a
run resumed from a checkpoint continues exactly as the uninterrupted run would have.
"""

from __future__ import annotations

import logging
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector

from marl_gn import keys
from marl_gn.config import RecipeConfig, recipe_to_dict
from marl_gn.control.algorithm import MultiAgentDDPG, build_algorithm
from marl_gn.control.builders import (
    build_env,
    build_optimizers,
    build_replay_buffer,
    check_control,
)
from marl_gn.control.checkpoint import (
    CHECKPOINT_FILE,
    buffer_state,
    load_buffer_state,
    load_checkpoint,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from marl_gn.control.evaluation import Evaluator
from marl_gn.control.recording import EpisodeRecorder
from marl_gn.modules import gn_hidden_primer
from marl_gn.tools import MetricLogger, setup_runtime
from marl_gn.tools.metrics import run_tags
from marl_gn.tools.run_dir import VIDEO_DIR
from marl_gn.tools.video import write_video

log = logging.getLogger("marl_gn")
PRIORITY_WEIGHT = "priority_weight"  # written by TorchRL's prioritized replay buffer


class NonFiniteLossError(RuntimeError):
    """A loss became NaN or Inf; the run stops and keeps its last good checkpoint."""


@dataclass
class TrainResult:
    """What a call to :func:`train` did.

    Attributes:
        run_dir (Path): The run folder.
        frames (int): Frames collected in all (resumed runs included).
        updates (int): Gradient updates in all.
        interrupted (bool): Stopped by SIGINT/SIGTERM after writing a checkpoint.
        final_eval (dict[str, float]): The last evaluation.
    """

    run_dir: Path
    frames: int = 0
    updates: int = 0
    interrupted: bool = False
    final_eval: dict[str, float] = field(default_factory=dict)


class _StopOnSignal:
    """SIGINT/SIGTERM set a flag (the loop checkpoints and stops); a second one interrupts."""

    def __init__(self) -> None:
        self.requested = False
        self._old: dict[int, object] = {}

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        log.warning("signal %d: writing a checkpoint, then stopping", signum)

    def __enter__(self) -> _StopOnSignal:
        if threading.current_thread() is not threading.main_thread():
            return self  # signal handlers can only be set in the main thread
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)


def update_step(
    algo: MultiAgentDDPG,
    optimizers: dict[str, torch.optim.Optimizer],
    batch: TensorDictBase,
    *,
    max_grad_norm: float,
    aux_weight: float = 0.0,
    actor_reg: float = 0.0,
    cross_group_targets: bool = False,
) -> tuple[dict[str, float], torch.Tensor]:
    """One gradient update of every group's actor and critic on ``batch``, then the soft update.

    Args:
        algo (MultiAgentDDPG): The learner.
        optimizers (dict[str, Optimizer]): ``actor`` and ``critic`` (one parameter group each per
            group, plus the GN embedding in ``critic``).
        batch (TensorDictBase): Transitions ``[batch_size]`` from the replay buffer.
        max_grad_norm (float): Clip of each parameter group's gradient norm.
        aux_weight (float, default 0.0): Weight of the GN one-step state-prediction loss.
        actor_reg (float, default 0.0): Weight of ``mean(p^2)`` of the actors' pre-tanh outputs.
        cross_group_targets (bool, default False): Write every group's target action at ``t + 1``
            first (MADDPG critics that see several groups).

    Returns:
        (dict[str, float], Tensor): The metrics ``train/loss_actor``, ``train/loss_value``
        (summed over groups), ``train/loss_aux`` when used and ``train/td_error``; and the squared
        TD error of every transition ``[batch_size]`` (mean over agents and groups), the priority
        of prioritized replay.

    Raises:
        NonFiniteLossError: A loss is NaN or Inf (nothing is updated).
    """
    if cross_group_targets:
        algo.write_next_target_actions(batch)
    weight = batch.get(PRIORITY_WEIGHT, None)  # importance weights of prioritized replay

    def reduce(x: torch.Tensor) -> torch.Tensor:  # [batch, N] -> scalar
        return x.mean() if weight is None else (x * weight.unsqueeze(-1)).mean()

    outs = {g: loss(batch) for g, loss in algo.losses.items()}
    loss_actor = sum(reduce(out["loss_actor"]) for out in outs.values())
    loss_value = sum(reduce(out["loss_value"]) for out in outs.values())
    metrics = {"train/loss_actor": loss_actor, "train/loss_value": loss_value}
    total = loss_actor + loss_value
    if actor_reg > 0:
        params = [algo.actor_param(g, batch).square().mean() for g in algo.groups]
        metrics["train/actor_reg"] = sum(params)
        total = total + actor_reg * metrics["train/actor_reg"]
    if aux_weight > 0 and algo.embedding is not None:
        pred, _ = algo.embedding.step(batch)
        now = torch.cat([batch.get((g, keys.NODE_STATE)) for g in algo.groups], dim=-2)
        nxt = torch.cat([batch.get((keys.NEXT, g, keys.NODE_STATE)) for g in algo.groups], -2)
        metrics["train/loss_aux"] = (pred - (nxt - now)).square().mean()
        total = total + aux_weight * metrics["train/loss_aux"]
    bad = [k for k, v in metrics.items() if not torch.isfinite(v)]
    if bad:
        shown = ", ".join(f"{k}={metrics[k].item()}" for k in bad)
        raise NonFiniteLossError(f"non-finite loss: {shown}")
    for opt in optimizers.values():
        opt.zero_grad(set_to_none=True)
    total.backward()
    for opt in optimizers.values():
        for group in opt.param_groups:
            torch.nn.utils.clip_grad_norm_(group["params"], max_grad_norm)
        opt.step()
    algo.soft_update()
    td_error = torch.stack([out["td_error"].mean(-1) for out in outs.values()]).mean(0)
    metrics = {k: v.item() for k, v in metrics.items()}
    metrics["train/td_error"] = td_error.mean().item()
    return metrics, td_error


def _batch_seed(seed: int, batch_index: int, num_envs: int) -> int:
    return (seed * 1_000_003 + batch_index * num_envs) % 2**31


def _crossed(frames: int, batch_frames: int, every: int) -> bool:
    """Whether the last batch crossed a multiple of ``every`` frames."""
    return frames // every > (frames - batch_frames) // every


def _episode_return(batch: TensorDictBase, groups) -> float:
    done = batch.get((keys.NEXT, keys.DONE)).squeeze(-1)
    per_group = [batch.get((keys.NEXT, g, keys.EPISODE_REWARD)).mean((-2, -1)) for g in groups]
    ret = torch.stack(per_group).mean(0)[done]
    return float(ret.mean()) if ret.numel() else math.nan


def train(
    cfg: RecipeConfig,
    run_dir: str | Path,
    *,
    resume: bool = False,
    progress: bool = False,
    on_batch: Callable[[int], None] | None = None,
) -> TrainResult:
    """Train ``cfg.control.algorithm`` on ``cfg.env``; write metrics and checkpoints to ``run_dir``.

    Evaluates after every ``control.eval.every_frames`` frames and at the end; with
    ``control.eval.video`` each evaluation also writes ``run_dir/videos/eval_<frames>.gif``
    (:class:`~marl_gn.control.recording.EpisodeRecorder`), logged as ``eval/video``. The W&B run
    is grouped by recipe, has the algorithm as job type and ends with a summary: the last
    evaluation, ``train/frames``, ``train/updates`` and ``time/elapsed_s``.

    Args:
        cfg (RecipeConfig): The resolved recipe.
        run_dir (str | Path): The run folder (``marl_gn.tools.create_run_dir``).
        resume (bool, default False): Continue from ``run_dir/checkpoint.pt``.
        progress (bool, default False): Show a tqdm bar (frames, fps, return).
        on_batch (Callable[[int], None] | None): Called with the frame count after every batch
            (tests use it to interrupt a run).

    Returns:
        TrainResult: Counters, whether it was interrupted, and the last evaluation.

    Raises:
        RecipeError: Settings that do not fit together.
        NonFiniteLossError: A NaN or Inf loss (the last good checkpoint is kept).
    """
    check_control(cfg)
    c, run_dir = cfg.control, Path(run_dir)
    setup_runtime(cfg)  # seed, deterministic, threads
    env = build_env(cfg, init_tracker=c.exploration.kind == "ou")
    algo = build_algorithm(c, env)
    hidden = algo.embedding.hidden_size if algo.embedding is not None else None
    if hidden is not None:
        env.append_transform(gn_hidden_primer(algo.groups, hidden, env.num_envs))
    buffer = build_replay_buffer(cfg)
    optimizers = build_optimizers(cfg, algo)
    evaluator = Evaluator(cfg, hidden_size=hidden)
    recorder = None
    if c.eval.video:
        recorder = EpisodeRecorder(cfg, hidden_size=hidden, episodes=c.eval.video_episodes)
    counters = {"frames": 0, "updates": 0, "batches": 0, "elapsed_s": 0.0}
    wandb_id = None
    ckpt_path = run_dir / CHECKPOINT_FILE
    if resume:
        state = load_checkpoint(ckpt_path)
        algo.load_state_dict(state["algo"])
        for name, opt in optimizers.items():
            opt.load_state_dict(state["optimizers"][name])
        if state["buffer"] is not None:
            load_buffer_state(buffer, state["buffer"])
        counters, wandb_id = state["counters"], state["wandb_id"]
        log.info("resuming %s at frame %d", run_dir, counters["frames"])
    remaining = c.total_frames - counters["frames"]
    collector = Collector(
        env,
        algo.collector_policy,
        frames_per_batch=c.frames_per_batch,
        total_frames=max(remaining, c.frames_per_batch),
        reset_at_each_iter=True,
        auto_register_policy_transforms=False,
    )
    if resume:
        set_rng_state(state["rng"])
    reseed = cfg.env.backend == "pettingzoo"  # VMAS seeds the global torch RNG instead
    if reseed:
        env.set_seed(_batch_seed(cfg.seed, counters["batches"], cfg.env.num_envs))
    result = TrainResult(run_dir, counters["frames"], counters["updates"])
    logger = MetricLogger(
        run_dir,
        cfg.logger,
        name=cfg.name,
        hparams=recipe_to_dict(cfg),
        resume_step=counters["frames"] if resume else None,
        wandb_id=wandb_id,
        job_type=c.algorithm,
        tags=run_tags(
            cfg.env.task,
            c.algorithm,
            backend=cfg.env.backend,
            num_agents=sum(len(a) for a in env.base_env.group_map.values()),
        ),
    )
    bar = _progress(progress, c.total_frames, counters["frames"])
    cross = c.algorithm == "maddpg" and len(algo.groups) > 1
    started = time.perf_counter() - counters["elapsed_s"]

    def checkpoint() -> None:
        counters["elapsed_s"] = time.perf_counter() - started
        save_checkpoint(
            ckpt_path,
            {
                "algo": algo.state_dict(),
                "optimizers": {k: o.state_dict() for k, o in optimizers.items()},
                "counters": dict(counters),
                "rng": rng_state(),
                "wandb_id": logger.wandb_run_id,
                "buffer": buffer_state(buffer) if c.checkpoint.save_buffer else None,
            },
        )

    with logger, _StopOnSignal() as stop:
        for batch in collector if remaining > 0 else ():
            t0 = time.perf_counter()
            frames = counters["frames"] = counters["frames"] + batch.numel()
            counters["batches"] += 1
            buffer.extend(batch.reshape(-1).exclude("collector"))
            algo.step_exploration()
            metrics: dict[str, float] = {}
            if frames >= c.warmup_frames and len(buffer) >= c.batch_size:
                for _ in range(c.updates_per_batch):
                    sample = buffer.sample()
                    metrics, priority = update_step(
                        algo,
                        optimizers,
                        sample,
                        max_grad_norm=c.max_grad_norm,
                        aux_weight=c.embedding.aux_weight,
                        actor_reg=c.actor_reg,
                        cross_group_targets=cross,
                    )
                    if c.replay.prioritized:
                        buffer.update_priority(sample.get("index"), priority)
                    counters["updates"] += 1
            elapsed = time.perf_counter() - started
            metrics.update(
                {
                    "train/episode_return": _episode_return(batch, algo.groups),
                    "train/updates": counters["updates"],
                    "train/updates_per_frame": c.updates_per_batch / c.frames_per_batch,
                    "time/elapsed_s": elapsed,
                    "time/fps": frames / max(elapsed, 1e-9),
                    "time/update_s": time.perf_counter() - t0,
                }
            )
            done = frames >= c.total_frames
            evaluate = _crossed(frames, batch.numel(), c.eval.every_frames) or done
            if evaluate:
                result.final_eval = evaluator.evaluate(algo.policy)
                metrics.update(result.final_eval)
            if evaluate or _crossed(frames, batch.numel(), c.log_every_frames):
                logger.log(metrics, step=frames)
            if evaluate and recorder is not None:
                video = run_dir / VIDEO_DIR / f"eval_{frames}.gif"
                logger.log_video(
                    "eval/video", write_video(recorder.record(algo.policy), video), frames
                )
            if on_batch is not None:
                on_batch(frames)
            if reseed:
                env.set_seed(_batch_seed(cfg.seed, counters["batches"], cfg.env.num_envs))
            if _crossed(frames, batch.numel(), c.checkpoint.every_frames) or done or stop.requested:
                checkpoint()
            bar.update(batch.numel())
            bar.set_postfix(
                fps=f"{metrics['time/fps']:.0f}",
                ret=f"{metrics['train/episode_return']:.2f}",
                refresh=False,
            )
            if done or stop.requested:
                result.interrupted = stop.requested and not done
                break
        logger.set_summary(
            {
                **result.final_eval,
                "train/frames": counters["frames"],
                "train/updates": counters["updates"],
                "time/elapsed_s": time.perf_counter() - started,
            }
        )
    bar.close()
    collector.shutdown()
    result.frames, result.updates = counters["frames"], counters["updates"]
    return result


def _progress(enabled: bool, total: int, initial: int):
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        unit="frame",
        disable=not enabled,
        file=sys.stderr,
        dynamic_ncols=True,
    )
