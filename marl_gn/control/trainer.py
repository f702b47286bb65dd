"""The training loop of the DDPG family, in four named steps: build, restore, loop, finish.

:func:`train` reads top to bottom:

1. **build** (:func:`~marl_gn.control.training.build_training`, with the run's state
   :class:`~marl_gn.control.training.Training`): seed and runtime, the environment, the learner
   (:func:`~marl_gn.control.algorithm.build_algorithm`), the replay buffer, the optimizers, the
   evaluator and the video recorder;
2. **restore**, on resume: the training state of ``checkpoint.pt``
   (:func:`~marl_gn.control.checkpoint.restore_training`);
3. **loop**: for every collected batch, store it and run a round of updates
   (:func:`~marl_gn.control.update.update_step`), evaluate and log, checkpoint
   (:func:`~marl_gn.control.checkpoint.save_training`); SIGINT/SIGTERM end it after a checkpoint;
4. **finish**: the final evaluation on ``control.eval.final_episodes`` episodes (logged as
   ``final/...``; not after an interrupt; a signal during it raises ``KeyboardInterrupt``, and a
   resume runs it), the W&B summary, the collector shut down.

Evaluation runs after every ``control.eval.every_frames`` frames and at the end (and with
``control.eval.video`` writes ``run_dir/videos/eval_<frames>.gif``, logged as ``eval/video``).
The W&B run is grouped by recipe, has the algorithm as job type and ends with a summary. The
logged update and every evaluation add the diagnostics of :mod:`marl_gn.control.diagnostics`
(and of a dynamics model, :func:`~marl_gn.control.expansion.model_errors`).

Determinism: each collection batch starts new episodes from seeds given by the batch index
(PettingZoo and torch backends), and checkpoints are written between batches with every random
state, so a run resumed from a checkpoint continues exactly as the uninterrupted run would have.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector

from marl_gn import keys
from marl_gn.config import RecipeConfig, check_control, recipe_to_dict
from marl_gn.control.checkpoint import (
    set_rng_state,
)
from marl_gn.control.diagnostics import critic_values, exploration_scales
from marl_gn.control.evaluation import Evaluator
from marl_gn.control.expansion import model_errors
from marl_gn.control.progress import progress_bar, show_batch
from marl_gn.control.result import TrainResult
from marl_gn.control.training import TIME_SPLIT, Training, build_training
from marl_gn.control.update import NonFiniteLossError, update_step, warm_up_dynamics
from marl_gn.runs.metrics import FINAL_EVALUATION, MetricLogger, run_tags
from marl_gn.runs.run_dir import VIDEO_DIR
from marl_gn.runs.signals import StopOnSignal
from marl_gn.runs.video import write_video

__all__ = ["NonFiniteLossError", "TrainResult", "Training", "build_training", "train"]

log = logging.getLogger("marl_gn")


def train(
    cfg: RecipeConfig,
    run_dir: str | Path,
    *,
    resume: bool = False,
    progress: bool = False,
    on_batch: Callable[[int], None] | None = None,
) -> TrainResult:
    """Train ``cfg.control.algorithm`` on ``cfg.env``; write metrics and checkpoints to ``run_dir``.

    Args:
        cfg (RecipeConfig): The resolved recipe.
        run_dir (str | Path): The run folder (:func:`marl_gn.runs.create_run_dir`).
        resume (bool, default False): Continue from ``run_dir/checkpoint.pt``.
        progress (bool, default False): Show a tqdm bar (frames, fps, return).
        on_batch (Callable[[int], None] | None): Called with the frame count after every batch.

    Returns:
        TrainResult: Counters, whether it was interrupted, and the last evaluation.

    Raises:
        RecipeError: Settings that do not fit together.
        NonFiniteLossError: A NaN or Inf loss (the last good checkpoint is kept).
    """
    check_control(cfg)
    run = build_training(cfg, run_dir, warm_start=not resume)  # build
    rng = run.restore() if resume else None  # restore
    remaining = cfg.control.total_frames - run.counters["frames"]
    collector = _collector(run, remaining)
    if rng is not None:
        set_rng_state(rng)
    run.reseed()
    logger = _logger(run, resume)
    result = TrainResult(run.run_dir, run.counters["frames"], run.counters["updates"])
    bar = progress_bar(progress, cfg.control.total_frames, run.counters["frames"])
    started = time.perf_counter() - run.counters["elapsed_s"]
    with logger, StopOnSignal() as stop:
        for batch in _batches(run, collector) if remaining > 0 else ():  # loop
            metrics = _learn(run, batch, started)
            done = run.counters["frames"] >= cfg.control.total_frames
            _evaluate_and_log(run, batch, metrics, result, logger, final=done)
            if on_batch is not None:
                on_batch(run.counters["frames"])
            run.reseed()
            run.wandb_id = logger.wandb_run_id
            if _crossed(run, batch, cfg.control.checkpoint.every_frames) or done or stop.requested:
                with stop.protect(), run.timed("checkpoint_s"):  # a 2nd Ctrl-C waits for the file
                    run.save(time.perf_counter() - started)
            show_batch(bar, batch.numel(), metrics)
            if done or stop.requested:
                break
        stop.release()  # after the last checkpoint a signal interrupts at once (a resume: the rest)
        result.interrupted = stop.requested
        if run.counters["frames"] >= cfg.control.total_frames and not stop.requested:  # finish
            _final_evaluation(run, logger, result)
        _finish(run, logger, result, time.perf_counter() - started)
    bar.close()
    collector.shutdown()
    return result


def _crossed(run: Training, batch: TensorDictBase, every: int) -> bool:
    """Whether the last batch crossed a multiple of ``every`` frames."""
    frames = run.counters["frames"]
    return frames // every > (frames - batch.numel()) // every


def _episode_return(batch: TensorDictBase, groups) -> float:
    done = batch.get((keys.NEXT, keys.DONE)).squeeze(-1)
    per_group = [batch.get((keys.NEXT, g, keys.EPISODE_REWARD)).mean((-2, -1)) for g in groups]
    ret = torch.stack(per_group).mean(0)[done]
    return float(ret.mean()) if ret.numel() else math.nan


def _collector(run: Training, remaining: int) -> Collector:
    """TorchRL's collector of the run's batches, without the per-step work the loop never reads:
    it writes each batch into buffers it allocated once and hands the same TensorDict back every
    time (the loop stores and reads a batch before asking for the next), tracks no trajectory
    ids (the replay buffer drops ``"collector"``), and is told that policy, environment and
    storage share the environment's device (without it, the collector casts every step's
    TensorDict to the environment's device: 7% of a step at N = 3)."""
    c = run.cfg.control
    return Collector(
        run.env,
        run.algo.collector_policy,
        frames_per_batch=c.frames_per_batch,
        total_frames=max(remaining, c.frames_per_batch),
        reset_at_each_iter=True,
        auto_register_policy_transforms=False,
        use_buffers=True,
        return_same_td=True,
        track_traj_ids=False,
        device=run.env.device,
    )


def _logger(run: Training, resume: bool) -> MetricLogger:
    """The run's metric logger, with the warm start's metrics at frame 0 (a new run's)."""
    cfg, c = run.cfg, run.cfg.control
    logger = MetricLogger(
        run.run_dir,
        cfg.logger,
        name=cfg.name,
        hparams=recipe_to_dict(cfg),
        resume_step=run.counters["frames"] if resume else None,
        wandb_id=run.wandb_id,
        job_type=c.algorithm,
        tags=run_tags(
            cfg.env.task,
            c.algorithm,
            backend=cfg.env.backend,
            num_agents=sum(len(a) for a in run.env.base_env.group_map.values()),
        ),
    )
    if run.warm_start:
        logger.log(run.warm_start, step=0)
    return logger


def _batches(run: Training, collector: Collector) -> Iterator[TensorDictBase]:
    """The collector's batches, the time spent waiting for each counted as collection."""
    batches = iter(collector)
    while True:
        with run.timed("collect_s"):
            batch = next(batches, None)
        if batch is None:
            return
        yield batch


def _learn(run: Training, batch: TensorDictBase, started: float) -> dict[str, float]:
    """Store ``batch``, then the round of updates once warm-up is over; the training metrics."""
    with run.timed("update_s"):
        return _store_and_update(run, batch, started)


def _store_and_update(run: Training, batch: TensorDictBase, started: float) -> dict[str, float]:
    c, algo, t0 = run.cfg.control, run.algo, time.perf_counter()
    frames = _store(run, batch)
    logged = _logged(run, batch)
    metrics: dict[str, float] = {}
    if frames >= c.warmup_frames and len(run.buffer) >= c.batch_size:
        metrics = _update_round(run, logged)
    elapsed = time.perf_counter() - started
    metrics.update(
        {
            "train/episode_return": _episode_return(batch, algo.groups),
            "train/updates": run.counters["updates"],
            "train/updates_per_frame": c.updates_per_batch / c.frames_per_batch,
            "time/elapsed_s": elapsed,
            "time/fps": frames / max(elapsed, 1e-9),
            "time/update_s": time.perf_counter() - t0,
            **exploration_scales(algo),
            **(model_errors(algo, run.buffer, c.model.horizon) if logged else {}),
        }
    )
    return metrics


def _store(run: Training, batch: TensorDictBase) -> int:
    """Count ``batch``, store what the update reads of it, anneal the noise; the frames so far."""
    frames = run.counters["frames"] = run.counters["frames"] + batch.numel()
    run.counters["batches"] += 1
    stored = batch if run.returns is None else run.returns(batch)  # [env, time]
    if run.store_views:  # the local views at t and t + 1, once per transition
        stored = run.algo.store_views(stored)
    dropped = run.algo.replay_exclude(keep_views=run.store_views)
    run.buffer.extend(stored.reshape(-1).exclude("collector", *dropped))
    run.algo.step_exploration()
    return frames


def _update_round(run: Training, logged: bool) -> dict[str, float]:
    """``control.updates_per_batch`` updates on replayed batches (the dynamics model warmed up
    before the first); the metrics of the last, with its diagnostics when ``logged``."""
    c, algo = run.cfg.control, run.algo
    if run.counters["updates"] == 0:  # the dynamics model first (control.model)
        warm_up_dynamics(run.cfg, algo, run.optimizers, run.buffer)
    cross_group = algo.cross_group_targets  # a critic reads other groups' actions
    metrics: dict[str, float] = {}
    for i in range(c.updates_per_batch):
        sample = run.buffer.sample()
        metrics, priority = update_step(
            algo,
            run.optimizers,
            sample,
            max_grad_norm=c.max_grad_norm,
            aux_weight=c.embedding.aux_weight,
            actor_reg=c.actor_reg,
            cross_group_targets=cross_group,
            diagnostics=logged and i == c.updates_per_batch - 1,  # the update logged
        )
        if c.replay.prioritized:
            run.buffer.update_priority(sample.get("index"), priority)
        for name, scheduler in run.schedulers.items():
            scheduler.step()
            metrics[f"train/lr_{name}"] = scheduler.get_last_lr()[0]  # the next update's
        run.counters["updates"] += 1
    return metrics


def _logged(run: Training, batch: TensorDictBase) -> bool:
    """Whether the metrics of the last batch are logged (:func:`_evaluate_and_log`)."""
    c = run.cfg.control
    crossed = _crossed(run, batch, c.eval.every_frames) or _crossed(run, batch, c.log_every_frames)
    return crossed or run.counters["frames"] >= c.total_frames


def _evaluate_and_log(
    run: Training,
    batch: TensorDictBase,
    metrics: dict[str, float],
    result: TrainResult,
    logger: MetricLogger,
    *,
    final: bool,
) -> None:
    """Evaluate (every ``eval.every_frames`` and at the end), log, and record a video."""
    c, frames = run.cfg.control, run.counters["frames"]
    evaluate = _crossed(run, batch, c.eval.every_frames) or final
    if evaluate:
        with run.timed("eval_s"):
            policy, critics = run.algo.policy, critic_values(run.algo)
            result.final_eval = run.evaluator.evaluate(policy, critics=critics)
        metrics.update(result.final_eval)
    if _logged(run, batch):
        logger.log({**metrics, **run.time_split()}, step=frames)
    if evaluate and run.recorder is not None:
        with run.timed("eval_s"):
            video = run.run_dir / VIDEO_DIR / f"eval_{frames}.gif"
            episodes = run.recorder.record(run.algo.policy)
        logger.log_video("eval/video", write_video(episodes, video), frames)


def _final_evaluation(run: Training, logger: MetricLogger, result: TrainResult) -> None:
    """The policy on ``control.eval.final_episodes`` episodes from the evaluation seeds, logged as
    ``final/...`` at the last frame (after the last checkpoint: nothing of it is saved)."""
    if (episodes := run.cfg.control.eval.final_episodes) == 0:
        return
    hidden = run.algo.embedding.hidden_size if run.algo.embedding is not None else None
    log.info("final evaluation: %d episodes", episodes)
    with run.timed("eval_s"):
        evaluator = Evaluator(run.cfg, hidden_size=hidden, episodes=episodes)
        out = evaluator.evaluate(run.algo.policy, critics=critic_values(run.algo))
    result.final = {FINAL_EVALUATION + k.removeprefix("eval/"): v for k, v in out.items()}
    result.final_episodes = episodes
    logger.log(result.final, step=run.counters["frames"])


def _finish(run: Training, logger: MetricLogger, result: TrainResult, elapsed_s: float) -> None:
    result.frames, result.updates = run.counters["frames"], run.counters["updates"]
    result.elapsed_s = elapsed_s
    result.time_split = {part: run.counters[part] for part in TIME_SPLIT}
    logger.set_summary(
        {
            **result.final_eval,
            **result.final,
            "train/frames": run.counters["frames"],
            "train/updates": run.counters["updates"],
            "time/elapsed_s": elapsed_s,
            **run.time_split(),
        }
    )
