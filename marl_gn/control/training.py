"""The state of a training run: what :func:`~marl_gn.control.trainer.train` builds, restores,
advances and saves.

:func:`build_training` is the loop's build step (seed and runtime, the environment, the learner,
the replay buffer, the optimizers, the evaluator and the video recorder, in a fixed order: each
part draws from the seeded random streams as it is built); :class:`Training` holds them with the
run's counters and writes and reads its checkpoint.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from torchrl.data import TensorDictReplayBuffer
from torchrl.envs import TransformedEnv

from marl_gn.config import RecipeConfig
from marl_gn.config.checks import TRAINING_SEEDS
from marl_gn.control.algorithm import MultiAgentDDPG, build_algorithm
from marl_gn.control.builders import build_env, build_optimizers, build_replay_buffer, check_memory
from marl_gn.control.checkpoint import CHECKPOINT_FILE, restore_training, save_training
from marl_gn.control.evaluation import Evaluator
from marl_gn.control.imitation import imitate
from marl_gn.control.policy import init_weights
from marl_gn.control.recording import EpisodeRecorder
from marl_gn.control.returns import NStepReturns, build_returns
from marl_gn.control.schedules import build_schedulers, rebase
from marl_gn.modules.embedding import gn_hidden_primer
from marl_gn.runs.seeding import setup_runtime

__all__ = ["TIME_SPLIT", "Training", "batch_seed", "build_training"]

TIME_SPLIT = ("collect_s", "update_s", "eval_s", "checkpoint_s")
"""The parts of a run whose seconds are counted: collection (the collector's batches: the
environment steps and the exploration policy), updates (storing a batch and its round of
updates), evaluation (periodic, videos and the final one) and checkpoints. The rest of the
elapsed time is set-up and logging."""

log = logging.getLogger("marl_gn")


@dataclass
class Training:
    """Everything a training run holds: built once, restored on resume, advanced by the loop.

    Attributes:
        cfg (RecipeConfig): The recipe.
        run_dir (Path): The run folder.
        env (TransformedEnv): The training environments (with their transforms).
        algo (MultiAgentDDPG): The learner.
        buffer (TensorDictReplayBuffer): The replay buffer.
        optimizers (dict[str, Optimizer]): ``actor`` and ``critic``.
        evaluator (Evaluator): The deterministic evaluation.
        recorder (EpisodeRecorder | None): Evaluation videos (``control.eval.video``).
        schedulers (dict[str, LambdaLR]): Learning-rate schedules (``control.lr_schedule``).
        returns (NStepReturns | None): What the buffer stores (``control.n_step``, ``None``).
        counters (dict): ``frames``, ``updates``, ``batches``, ``elapsed_s`` and the cumulative
            seconds of each part of the run (:data:`TIME_SPLIT`: collection, updates,
            evaluation, checkpoints).
        wandb_id (str | None): The W&B run a resumed run continues.
        store_views (bool): The buffer stores the local views the update reads
            (:meth:`~marl_gn.control.learner.MultiAgentDDPG.store_views`); not for a buffer
            restored without them (a checkpoint written before they were stored).
    """

    cfg: RecipeConfig
    run_dir: Path
    env: TransformedEnv
    algo: MultiAgentDDPG
    buffer: TensorDictReplayBuffer
    optimizers: dict
    evaluator: Evaluator
    recorder: EpisodeRecorder | None = None
    schedulers: dict = field(default_factory=dict)
    returns: NStepReturns | None = None
    counters: dict = field(
        default_factory=lambda: {
            "frames": 0,
            "updates": 0,
            "batches": 0,
            "elapsed_s": 0.0,
            **dict.fromkeys(TIME_SPLIT, 0.0),
        }
    )
    wandb_id: str | None = None
    store_views: bool = False
    warm_start: dict = field(default_factory=dict)
    """The metrics of the warm start (``train/imitation/...``, :func:`~marl_gn.control.imitation.
    imitate`), logged at frame 0; empty without one."""

    @contextmanager
    def timed(self, part: str) -> Iterator[None]:
        """Add the seconds the block takes to ``counters[part]`` (a :data:`TIME_SPLIT` name)."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.counters[part] += time.perf_counter() - start

    def time_split(self) -> dict[str, float]:
        """The cumulative seconds of each part, as logged: ``time/split/<part>``."""
        return {f"time/split/{part}": self.counters[part] for part in TIME_SPLIT}

    @property
    def checkpoint_path(self) -> Path:
        """``run_dir/checkpoint.pt``."""
        return self.run_dir / CHECKPOINT_FILE

    def restore(self) -> dict:
        """Load ``checkpoint.pt``; returns the random states, to be set once all is built."""
        self.counters, self.wandb_id, rng = restore_training(
            self.checkpoint_path,
            algo=self.algo,
            optimizers=self.optimizers,
            buffer=self.buffer,
            schedulers=self.schedulers,
        )
        fresh = build_optimizers(self.cfg, self.algo)  # the recipe's rates, not the saved ones
        for name, opt in self.optimizers.items():
            for group, new in zip(opt.param_groups, fresh[name].param_groups, strict=True):
                group["lr"] = new["lr"]
        for scheduler in self.schedulers.values():  # the recipe's rates at the saved step
            rebase(scheduler)
        for part in TIME_SPLIT:  # a checkpoint written before the split was counted has none
            self.counters.setdefault(part, 0.0)
        self.store_views = self.store_views and self.buffer_holds_views()
        log.info("resuming %s at frame %d", self.run_dir, self.counters["frames"])
        return rng

    def buffer_holds_views(self) -> bool:
        """Whether every stored transition holds the local views the update reads (an empty
        buffer does; one restored from a checkpoint written before they were stored does not,
        and then keeps storing none, since rows without them would read as zeros)."""
        if len(self.buffer) == 0:
            return True
        held = {tuple(k) for k in self.buffer[0].keys(True, True)}
        return all(k in held for k in self.algo.view_keys())

    def save(self, elapsed_s: float) -> None:
        """Write ``checkpoint.pt`` (between batches: every random state is at a batch boundary)."""
        self.counters["elapsed_s"] = elapsed_s
        save_training(
            self.checkpoint_path,
            algo=self.algo,
            optimizers=self.optimizers,
            buffer=self.buffer,
            counters=self.counters,
            wandb_id=self.wandb_id,
            save_buffer=self.cfg.control.checkpoint.save_buffer,
            keep_free_mb=self.cfg.control.checkpoint.keep_free_mb,
            schedulers=self.schedulers,
        )

    def reseed(self) -> None:
        """Seed the next batch's episodes from its index (PettingZoo and torch backends, which
        seed environment k with seed + k; VMAS seeds torch's RNG)."""
        if self.cfg.env.backend in ("pettingzoo", "torch"):
            e, batches = self.cfg.env, self.counters["batches"]
            self.env.set_seed(batch_seed(self.cfg.seed, batches, e.num_envs))


def build_training(cfg: RecipeConfig, run_dir: str | Path, *, warm_start: bool = True) -> Training:
    """The build step of :func:`train`: runtime, env, learner, buffer, optimizers, evaluator.

    The order is fixed (each part draws from the seeded random streams as it is built).
    ``warm_start``: start the learner from ``control.init_from`` and ``control.imitation`` (a
    resumed run does not: its checkpoint holds the learner).
    """
    c = cfg.control
    if c.warmup_frames > c.total_frames:
        log.warning(
            "control.warmup_frames (%d) > control.total_frames (%d): this run collects and "
            "evaluates but makes no update",
            c.warmup_frames,
            c.total_frames,
        )
    setup_runtime(cfg)  # seed, deterministic, threads
    env = build_env(cfg, init_tracker=c.exploration.kind == "ou")
    log.info("replay buffer, networks and update: about %.1f MiB", check_memory(cfg, env) / 2**20)
    algo = build_algorithm(cfg, env)
    if c.init_from is not None and warm_start:
        init_weights(algo, c.init_from)
    hidden = algo.embedding.hidden_size if algo.embedding is not None else None
    if hidden is not None:
        env.append_transform(gn_hidden_primer(algo.groups, hidden, env.num_envs))
    warm = imitate(cfg, algo, env) if c.imitation.policy is not None and warm_start else {}
    if warm:
        log.info(
            "imitation of %s: mean squared error %.4f -> %.4f on %d frames",
            c.imitation.policy,
            warm["train/imitation/loss_start"],
            warm["train/imitation/loss"],
            warm["train/imitation/frames"],
        )
    buffer = build_replay_buffer(cfg)
    optimizers = build_optimizers(cfg, algo)
    evaluator = Evaluator(cfg, hidden_size=hidden)
    recorder = None
    if c.eval.video:
        recorder = EpisodeRecorder(cfg, hidden_size=hidden, episodes=c.eval.video_episodes)
    run = Training(cfg, Path(run_dir), env, algo, buffer, optimizers, evaluator, recorder)
    run.warm_start, run.store_views = warm, bool(algo.view_keys())
    run.schedulers, run.returns = (
        build_schedulers(cfg, optimizers),
        build_returns(cfg, algo.groups, algo.return_scale),
    )
    return run


def batch_seed(seed: int, batch_index: int, num_envs: int) -> int:
    """Seed of environment 0 of a training batch (environment k gets it + k): every (run seed,
    batch, environment) its own, all at or above :data:`~marl_gn.config.checks.TRAINING_SEEDS`,
    where no evaluation seed is (checked): training never replays an evaluation start."""
    return TRAINING_SEEDS + seed * 2**32 + batch_index * num_envs
