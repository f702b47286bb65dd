"""Training a predictor from a recipe: data, model, loop, evaluation, outputs (``marl-gn predict``).

:func:`train_predictor` takes what :func:`marl_gn.control.train` takes (the recipe, the run
folder, whether to resume, whether to show progress), sets up the runtime and the metric logger
itself, and returns a result that says what it did. It reads top to bottom:

1. **build** (:func:`build_prediction`, the run's state :class:`PredictionRun`): the simulators,
   the data policy, the first training data and the held-out set, the model and Adam; on resume
   the state of ``predict_checkpoint.pt`` (:mod:`marl_gn.prediction.checkpoint`);
2. **loop**: the paper's (section 5.2): batches of windows sampled from trajectories that are
   replaced by fresh ones every ``refresh_every`` iterations, log, evaluate on a held-out set
   from its own seed, checkpoint; SIGINT/SIGTERM end it after a checkpoint;
3. **finish**: the final evaluation (one-step and rollout errors, the baselines), the outputs,
   ``predictor.pt``, and the last metrics row.

Determinism: the checkpoint holds every random state the loop draws from (torch, NumPy, Python,
the window sampler's generator, the training simulator's own), the data trained on and the
counters, so a run resumed from it continues exactly as the uninterrupted run would have.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor
from tqdm.auto import tqdm

from marl_gn.config import RecipeConfig, RecipeError, check_predict, recipe_to_dict
from marl_gn.errors import FileFormatError
from marl_gn.graph.checkpoint import EMBEDDING_MEAN, EMBEDDING_STD, save_predictor
from marl_gn.prediction.checkpoint import (
    CHECKPOINT_FILE,
    FINISHED_METRIC,
    check_iterations_left,
    describe_load_error,
    env_random_state,
    load_prediction_checkpoint,
    save_prediction_checkpoint,
    set_env_random_state,
)
from marl_gn.prediction.data import Trajectories, collect_trajectories, make_data_policy
from marl_gn.prediction.evaluate import (
    action_metrics,
    reference_models,
    rollout_all,
    state_metrics,
)
from marl_gn.prediction.models import Predictor, embedding_statistics, model_kwargs, state_step
from marl_gn.prediction.report import write_outputs
from marl_gn.prediction.rollout import HORIZONS, rollout
from marl_gn.runs.metrics import MetricLogger, run_tags
from marl_gn.runs.run_dir import PREDICTOR_FILE
from marl_gn.runs.seeding import global_random_states, set_global_random_states, setup_runtime
from marl_gn.runs.signals import StopOnSignal

log = logging.getLogger("marl_gn")

STATS_EPISODES = 64
"""Episodes of the current training data over which a ``gn`` model's embedding statistics are
computed at each save (at most; one pass of the model per step, without gradients)."""


@dataclass
class PredictionSetup:
    """What the recipe's prediction task reads and predicts (derived, never written back)."""

    target: str
    inputs: str
    num_agents: int
    in_features: int
    out_features: int


def action_features(setup: PredictionSetup, data: Trajectories) -> tuple[Tensor, Tensor]:
    """Inputs and expert actions of every step for action prediction, ``[E, T, N, F]``."""
    x = data.state if setup.inputs == "node_state" else data.observation
    return x, data.action


def model_inputs(setup: PredictionSetup, data: Trajectories) -> Tensor:
    """What the model reads at every step of ``data``, ``[E, T, N, in_features]``: ``[s_t, a_t]``
    for state prediction, the action predictor's inputs (:func:`action_features`) otherwise."""
    if setup.target == "state":
        return torch.cat([data.state, data.action], dim=-1)
    return action_features(setup, data)[0]


def embedding_meta(predictor: Predictor, setup: PredictionSetup, data: Trajectories) -> dict:
    """The statistics of a ``gn`` model's embedding ``E`` over (at most :data:`STATS_EPISODES`
    episodes of) its training data, as checkpoint ``meta`` entries; empty for the other models.

    The control layer reads them to standardize ``E`` (``control.embedding.normalize:
    checkpoint``). They come from the data alone, with no random draw, so they change nothing of
    the training."""
    if not predictor.recurrent:
        return {}
    mean, std = embedding_statistics(predictor, model_inputs(setup, data)[:STATS_EPISODES])
    return {EMBEDDING_MEAN: mean.tolist(), EMBEDDING_STD: std.tolist()}


def window_loss(predictor: Predictor, x: Tensor, y: Tensor) -> Tensor:
    """Mean squared error over a batch of windows ``[B, W, N, F]``, hidden carried through."""
    hidden, loss = None, x.new_zeros(())
    for w in range(x.shape[1]):
        out, hidden = predictor(x[:, w], hidden)
        loss = loss + (out - y[:, w]).pow(2).mean()
    return loss / x.shape[1]


def rollout_loss(predictor: Predictor, scale: Tensor, batch: Trajectories, protocol: str) -> Tensor:
    """Mean squared error of a window's predicted states under ``protocol``, in units of ``scale``.

    With ``one_step`` this is the error of the predicted change ``(s_{t+1} - s_t) / scale``;
    ``recursive`` backpropagates through the model's own predictions over the window.
    """
    states = batch.states_through_time()
    predicted = rollout(state_step(predictor, scale), states, batch.action, protocol=protocol)
    return ((predicted[:, 1:] - states[:, 1:]) / scale).pow(2).mean()


def _make_envs(cfg: RecipeConfig):
    from marl_gn.envs import make_env

    env = cfg.env
    common = dict(
        num_agents=env.num_agents,
        backend=env.backend,
        max_steps=env.max_steps,
        device="cpu",
        **env.task_kwargs,
    )
    try:
        train_env = make_env(
            env.task, num_envs=cfg.predict.episodes_per_refresh, seed=cfg.seed, **common
        )
        eval_env = make_env(
            env.task, num_envs=cfg.predict.eval_episodes, seed=cfg.predict.eval_seed, **common
        )
    except ValueError as err:  # a size or task argument the simulator refuses, as in train
        raise RecipeError(str(err), source="env") from None
    return train_env, eval_env


@dataclass
class PredictResult:
    """What a call to :func:`train_predictor` did.

    Attributes:
        run_dir (Path): The run folder.
        predictor (Path): The predictor checkpoint (``predictor.pt``).
        metrics (dict[str, float]): The final evaluation, by metric name.
        outputs (dict[str, str]): Tables, rollouts and plots written (state prediction).
    """

    run_dir: Path
    predictor: Path
    metrics: dict[str, float] = field(default_factory=dict)
    outputs: dict[str, str] = field(default_factory=dict)

    def report(self) -> list[str]:
        """What ``marl-gn predict`` prints at the end: the folder, final metrics, the files."""
        lines = [f"run folder: {self.run_dir}"]
        lines += [f"  {name}: {value:.4g}" for name, value in self.metrics.items()]
        lines += [f"{what}: {where}" for what, where in self.outputs.items()]
        return [*lines, f"predictor: {self.predictor}"]


def train_predictor(
    cfg: RecipeConfig,
    run_dir: str | Path,
    *,
    resume: bool = False,
    progress: bool | None = None,
    on_iteration: Callable[[int], None] | None = None,
) -> PredictResult:
    """Train and evaluate the recipe's predictor; write its outputs to ``run_dir``.

    Sets the recipe's runtime (seed, threads) and logs to ``run_dir/metrics.csv`` (and W&B or
    TensorBoard as ``logger`` says), with the job type ``predict_<target>_<model>``. The whole
    state of the run goes to ``run_dir/predict_checkpoint.pt`` every ``predict.checkpoint_every``
    iterations, at the last one and when SIGINT or SIGTERM comes
    (:mod:`marl_gn.prediction.checkpoint`); ``resume`` continues from it exactly.

    Args:
        cfg (RecipeConfig): The resolved recipe.
        run_dir (str | Path): The run folder (:func:`marl_gn.runs.create_run_dir`).
        resume (bool, default False): Continue from ``run_dir/predict_checkpoint.pt`` (its
            ``metrics.csv`` from the checkpoint's iteration on).
        progress (bool | None): Show a progress bar; default ``predict.progress``.
        on_iteration (Callable[[int], None] | None): Called with the iteration after each one
            (before its checkpoint, when it writes one).

    Returns:
        PredictResult: The final metrics and the paths written.

    Raises:
        KeyboardInterrupt: SIGINT or SIGTERM in the loop, once the iteration it came in is
            checkpointed (elsewhere, at once).
        MissingFileError, FileFormatError: ``resume`` without a checkpoint, or with another
            run's.
        RecipeError: ``resume`` of a finished run, or with fewer iterations than it has done.
    """
    check_predict(cfg)
    setup_runtime(cfg)
    started = time.perf_counter()
    run_dir = Path(run_dir)
    state = load_prediction_checkpoint(run_dir / CHECKPOINT_FILE) if resume else None
    if state is not None:
        check_iterations_left(cfg, run_dir, int(state["counters"]["iteration"]))
    with _logger(cfg, run_dir, state) as logger:
        run = build_prediction(cfg, run_dir, state)  # build (and restore)
        started -= run.counters["elapsed_s"]
        if state is None:
            logger.log({"time/setup_s": time.perf_counter() - started}, step=0)
        show = cfg.predict.progress if progress is None else progress
        if _loop(run, logger, started, show, on_iteration):  # stopped by a signal
            raise KeyboardInterrupt
        return _finish(run, logger, started)


def _logger(cfg: RecipeConfig, run_dir: Path, state: dict[str, Any] | None) -> MetricLogger:
    from marl_gn.envs import get_task

    e, p = cfg.env, cfg.predict
    job = f"predict_{p.target}_{p.model.name}"  # e.g. predict_state_gn: one job type per model
    n = e.num_agents if e.num_agents is not None else get_task(e.task).default_num_agents
    return MetricLogger(
        run_dir,
        cfg.logger,
        name=cfg.name,
        hparams=recipe_to_dict(cfg),
        resume_step=None if state is None else state["counters"]["iteration"],
        wandb_id=None if state is None else state["wandb_id"],
        job_type=job,
        tags=run_tags(e.task, job, backend=e.backend, num_agents=n),
    )


@dataclass
class PredictionRun:
    """The state of a prediction run: what it is built from, and what its checkpoint holds.

    Attributes:
        cfg (RecipeConfig): The recipe.
        run_dir (Path): The run folder.
        env: The training simulator (:func:`marl_gn.envs.make_env`, ``episodes_per_refresh``).
        policy (Callable): The data policy acting in it.
        setup (PredictionSetup): What the model reads and predicts.
        kwargs (dict): The model's constructor arguments.
        predictor (Predictor): The model.
        optimizer (Optimizer): Adam over its parameters.
        sampler (torch.Generator): The generator of the training windows.
        data (Trajectories): The episodes trained on now (replaced every ``refresh_every``).
        eval_data (Trajectories): The held-out episodes (from ``eval_seed``).
        scale (Tensor): ``[4]``, the state change's standard deviation in the first data.
        counters (dict): ``iteration`` (done), ``refreshes`` (collections of training data),
            ``logged_at`` (the iteration of the last loss logged), ``running_loss`` (the sum of
            the losses since), ``elapsed_s``.
        wandb_id (str | None): The W&B run to continue.
    """

    cfg: RecipeConfig
    run_dir: Path
    env: Any
    policy: Callable
    setup: PredictionSetup
    kwargs: dict[str, Any]
    predictor: Predictor
    optimizer: torch.optim.Optimizer
    sampler: torch.Generator
    data: Trajectories
    eval_data: Trajectories
    scale: Tensor
    counters: dict[str, Any]
    wandb_id: str | None = None

    def refresh(self) -> None:
        """Replace the training data by fresh episodes of the data policy."""
        self.data = collect_trajectories(self.env, self.policy)
        self.counters["refreshes"] += 1

    def step(self, it: int) -> float:
        """One Adam step on a batch of windows of the data; its loss."""
        p = self.cfg.predict
        batch = self.data.sample_windows(p.batch_size, p.window, self.sampler)
        if p.target == "state":
            loss = rollout_loss(self.predictor, self.scale, batch, p.train_protocol)
        else:
            loss = window_loss(self.predictor, *action_features(self.setup, batch))
        if not torch.isfinite(loss):
            raise FloatingPointError(f"prediction loss is {loss.item()} at iteration {it}")
        self.optimizer.zero_grad()
        loss.backward()
        if p.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(self.predictor.parameters(), p.grad_clip)
        self.optimizer.step()
        return loss.item()

    def evaluate(self, full: bool) -> dict[str, Any]:
        """Errors on the held-out episodes: 20-step rollouts, or ``horizon``-step when ``full``."""
        p, predictor = self.cfg.predict, self.predictor
        predictor.eval()
        if p.target == "state":
            horizon = p.horizon if full else min(20, p.horizon)
            step = state_step(predictor, self.scale)
            out = state_metrics(rollout_all(step, self.eval_data, horizon), self.eval_data, horizon)
        else:
            out = action_metrics(predictor, *action_features(self.setup, self.eval_data))
        predictor.train()
        return out

    def save_predictor(self, iterations: int) -> Path:
        """Write ``predictor.pt``: the model, its arguments, and meta (E's statistics over the
        data it trains on now)."""
        c = self.cfg
        meta = {
            "task": c.env.task,
            "backend": c.env.backend,
            "num_agents": self.setup.num_agents,
            "target": c.predict.target,
            "inputs": c.predict.inputs,
            "scale": self.scale.tolist(),
            "iterations": iterations,
            **embedding_meta(self.predictor, self.setup, self.data),
        }
        return save_predictor(
            self.run_dir / PREDICTOR_FILE,
            self.predictor.net,
            model_name=self.predictor.name,
            model_kwargs=self.kwargs,
            meta=meta,
        )

    def save(self, elapsed_s: float) -> Path:
        """Write the checkpoint (:mod:`marl_gn.prediction.checkpoint`) of the run as it is."""
        state = {
            "model": self.predictor.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "counters": {**self.counters, "elapsed_s": elapsed_s},
            "rng": global_random_states(),
            "sampler": self.sampler.get_state(),
            "env": env_random_state(self.env),
            "data": self.data.to_dict(),
            "eval_data": self.eval_data.to_dict(),
            "scale": self.scale,
            "wandb_id": self.wandb_id,
        }
        return save_prediction_checkpoint(self.run_dir / CHECKPOINT_FILE, state)

    def restore(self, state: dict[str, Any]) -> None:
        """Load what :meth:`save` wrote into a run built from the same recipe, random states
        last (once everything that draws while it is built exists).

        Raises:
            FileFormatError: The checkpoint's contents do not fit the recipe's objects.
        """
        try:
            self.predictor.load_state_dict(state["model"])
            self.optimizer.load_state_dict(state["optimizer"])
            self.sampler.set_state(state["sampler"])
            set_env_random_state(self.env, state["env"])
            self.counters = dict(state["counters"])
            self.wandb_id = state["wandb_id"]
            set_global_random_states(state["rng"])
        except (KeyError, TypeError, ValueError, RuntimeError) as err:  # another run's, or damaged
            raise FileFormatError(
                self.run_dir / CHECKPOINT_FILE,
                f"does not fit the run's recipe.yaml ({describe_load_error(err)}); another run "
                "wrote it, or it was changed: put back this run's own checkpoint, or start a new "
                "run with `marl-gn predict`",
            ) from None


def build_prediction(
    cfg: RecipeConfig, run_dir: Path, state: dict[str, Any] | None = None
) -> PredictionRun:
    """The run of ``cfg``: the simulators, the data policy, the first data and the held-out set,
    the model and its optimizer; with a checkpoint's ``state``, the run it saved (its data and
    held-out set are not collected again).

    Raises:
        RecipeError: A size or task argument the simulator refuses, an expert that does not fit.
        FileFormatError: A ``state`` that does not fit the recipe.
    """
    p = cfg.predict
    train_env, eval_env = _make_envs(cfg)
    policy = make_data_policy(p.policy, train_env, expert=p.expert)
    if state is None:
        eval_policy = make_data_policy(p.policy, eval_env, expert=p.expert)
        data = collect_trajectories(train_env, policy)
        eval_data = collect_trajectories(eval_env, eval_policy, num_steps=p.horizon)
        scale = (data.next_state - data.state).std(dim=(0, 1, 2)).clamp_min(1e-6)
    else:
        try:
            data, eval_data = Trajectories(**state["data"]), Trajectories(**state["eval_data"])
            scale = state["scale"]
        except (KeyError, TypeError) as err:
            raise FileFormatError(
                run_dir / CHECKPOINT_FILE, f"holds no training data ({describe_load_error(err)})"
            ) from None
    n, obs_dim, act_dim = data.num_agents, data.observation.shape[-1], data.action.shape[-1]
    if p.target == "state":
        in_features, out_features = 4 + act_dim, 4
    else:
        in_features, out_features = (4 if p.inputs == "node_state" else obs_dim), act_dim
    kwargs = model_kwargs(
        p.model.name,
        num_agents=n,
        in_features=in_features,
        out_features=out_features,
        hidden_size=p.model.hidden_size,
        num_layers=p.model.num_layers,
        message_passing_steps=p.model.message_passing_steps,
        aggregation=p.model.aggregation,
        edge_features=p.model.edge_features,
    )
    predictor = Predictor(p.model.name, kwargs)
    log.info(
        "predictor %s: %d parameters",
        predictor.name,
        sum(x.numel() for x in predictor.parameters()),
    )
    run = PredictionRun(
        cfg,
        run_dir,
        train_env,
        policy,
        PredictionSetup(p.target, p.inputs, n, in_features, out_features),
        kwargs,
        predictor,
        torch.optim.Adam(predictor.parameters(), lr=p.lr),
        torch.Generator().manual_seed(cfg.seed),
        data,
        eval_data,
        scale,
        counters={
            "iteration": 0,
            "refreshes": 1,
            "logged_at": 0,
            "running_loss": 0.0,
            "elapsed_s": 0.0,
        },
    )
    if state is not None:
        run.restore(state)
        log.info("resumed at iteration %d", run.counters["iteration"])
    return run


def _loop(
    run: PredictionRun,
    logger: MetricLogger,
    started: float,
    progress: bool,
    on_iteration: Callable[[int], None] | None,
) -> bool:
    """The iterations after the run's last one, to ``predict.iterations``: refresh, step, log,
    evaluate, checkpoint. Whether a signal stopped it (after its checkpoint)."""
    p, c = run.cfg.predict, run.counters
    first = c["iteration"] + 1
    bar = tqdm(
        range(first, p.iterations + 1),
        initial=first - 1,
        total=p.iterations,
        disable=not progress,
        desc="predict",
        unit="it",
    )
    last_log = time.perf_counter()
    with StopOnSignal() as stop:
        for it in bar:
            if it > 1 and (it - 1) % p.refresh_every == 0:
                run.refresh()
            c["running_loss"] += run.step(it)
            c["iteration"] = it
            if it % p.log_every == 0 or it == p.iterations:
                now, timed = time.perf_counter(), it - max(c["logged_at"], first - 1)
                loss = c["running_loss"] / (it - c["logged_at"])
                logger.log(
                    {"predict/train_loss": loss, "time/iterations_per_s": timed / (now - last_log)},
                    step=it,
                )
                c["running_loss"], c["logged_at"], last_log = 0.0, it, now
                bar.set_postfix(loss=f"{loss:.4g}")
            if it % p.eval_every == 0 and it != p.iterations:
                logger.log(_scalars(run.evaluate(full=False)), step=it)
            if it % p.checkpoint_every == 0:
                run.save_predictor(it)
            if on_iteration is not None:
                on_iteration(it)
            stopping = stop.requested  # once: a signal from here on stops the next iteration
            if it % p.checkpoint_every == 0 or it == p.iterations or stopping:
                run.wandb_id = logger.wandb_run_id
                with stop.protect():  # a second signal waits for the file
                    run.save(time.perf_counter() - started)
            if stopping:
                break
        stop.release()  # after the last checkpoint a signal interrupts at once (a resume: the rest)
    bar.close()
    return stop.requested  # (the checkpoint holds the last iteration, whenever it came)


def _finish(run: PredictionRun, logger: MetricLogger, started: float) -> PredictResult:
    """The final evaluation, ``predictor.pt`` and the outputs, then one last metrics row (which
    says the run is finished: :data:`~marl_gn.prediction.checkpoint.FINISHED_METRIC`)."""
    p = run.cfg.predict
    final = _scalars(run.evaluate(full=True))
    result = PredictResult(run.run_dir, run.save_predictor(p.iterations), final)
    metrics = dict(final)
    if p.target == "state":
        run.predictor.eval()
        models = {
            run.predictor.name: state_step(run.predictor, run.scale),
            **reference_models(run.cfg.env.backend),
        }
        rollouts = {name: rollout_all(fn, run.eval_data, p.horizon) for name, fn in models.items()}
        errors = {name: state_metrics(r, run.eval_data, p.horizon) for name, r in rollouts.items()}
        result.outputs = write_outputs(run.run_dir, run.eval_data, rollouts, errors, p.horizon)
        for name in reference_models(run.cfg.env.backend):
            metrics.update(_scalars(errors[name], prefix=f"predict/baseline/{name}/"))
    metrics[FINISHED_METRIC] = time.perf_counter() - started
    logger.log(metrics, step=p.iterations)
    logger.set_summary(result.metrics)
    return result


def _scalars(metrics: dict[str, Any], prefix: str = "predict/") -> dict[str, float]:
    """Flatten evaluation results to metric names: per-horizon tensors at the report horizons."""
    out = {}
    for name, value in metrics.items():
        if isinstance(value, Tensor) and value.dim() == 1:
            for h in HORIZONS:
                if h <= value.numel():
                    out[f"{prefix}{name}_h{h}"] = float(value[h - 1])
        else:
            out[f"{prefix}{name}"] = float(value)
    return out
