"""Training a predictor from a recipe: data, model, loop, evaluation, outputs (``marl-gn predict``).

:func:`train_predictor` takes what :func:`marl_gn.control.train` takes (the recipe, the run
folder, whether to show progress), sets up the runtime and the metric logger itself, and returns
a result that says what it did. The loop follows the paper (section 5.2): Adam, batches of
windows sampled from trajectories that are replaced by fresh ones every ``refresh_every``
iterations; a held-out set from its own seed measures one-step and rollout errors.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor
from tqdm.auto import tqdm

from marl_gn.config import RecipeConfig, RecipeError, check_predict, recipe_to_dict
from marl_gn.graph.checkpoint import EMBEDDING_MEAN, EMBEDDING_STD, save_predictor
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
from marl_gn.runs.seeding import setup_runtime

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
    cfg: RecipeConfig, run_dir: str | Path, *, progress: bool | None = None
) -> PredictResult:
    """Train and evaluate the recipe's predictor; write its outputs to ``run_dir``.

    Sets the recipe's runtime (seed, threads) and logs to ``run_dir/metrics.csv`` (and W&B or
    TensorBoard as ``logger`` says), with the job type ``predict_<target>_<model>``.

    Args:
        cfg (RecipeConfig): The resolved recipe.
        run_dir (str | Path): The run folder (:func:`marl_gn.runs.create_run_dir`).
        progress (bool | None): Show a progress bar; default ``predict.progress``.

    Returns:
        PredictResult: The final metrics and the paths written.
    """
    check_predict(cfg)
    setup_runtime(cfg)
    with _logger(cfg, Path(run_dir)) as logger:
        show = cfg.predict.progress if progress is None else progress
        return _train(cfg, Path(run_dir), logger, show)


def _logger(cfg: RecipeConfig, run_dir: Path) -> MetricLogger:
    from marl_gn.envs import get_task

    e, p = cfg.env, cfg.predict
    job = f"predict_{p.target}_{p.model.name}"  # e.g. predict_state_gn: one job type per model
    n = e.num_agents if e.num_agents is not None else get_task(e.task).default_num_agents
    return MetricLogger(
        run_dir,
        cfg.logger,
        name=cfg.name,
        hparams=recipe_to_dict(cfg),
        job_type=job,
        tags=run_tags(e.task, job, backend=e.backend, num_agents=n),
    )


def _train(cfg: RecipeConfig, run_dir: Path, logger: MetricLogger, progress: bool) -> PredictResult:
    p = cfg.predict
    start = time.perf_counter()
    train_env, eval_env = _make_envs(cfg)
    policy = make_data_policy(p.policy, train_env, expert=p.expert)
    eval_policy = make_data_policy(p.policy, eval_env, expert=p.expert)
    data = collect_trajectories(train_env, policy)
    eval_data = collect_trajectories(eval_env, eval_policy, num_steps=p.horizon)
    n, obs_dim, act_dim = data.num_agents, data.observation.shape[-1], data.action.shape[-1]
    if p.target == "state":
        in_features, out_features = 4 + act_dim, 4
    else:
        in_features, out_features = (4 if p.inputs == "node_state" else obs_dim), act_dim
    setup = PredictionSetup(p.target, p.inputs, n, in_features, out_features)
    scale = (data.next_state - data.state).std(dim=(0, 1, 2)).clamp_min(1e-6)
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
    optimizer = torch.optim.Adam(predictor.parameters(), lr=p.lr)
    meta = {
        "task": cfg.env.task,
        "backend": cfg.env.backend,
        "num_agents": n,
        "target": p.target,
        "inputs": p.inputs,
        "scale": scale.tolist(),
    }
    log.info(
        "predictor %s: %d parameters",
        predictor.name,
        sum(x.numel() for x in predictor.parameters()),
    )
    logger.log({"time/setup_s": time.perf_counter() - start}, step=0)

    def evaluate(full: bool) -> dict[str, Any]:
        predictor.eval()
        if p.target == "state":
            horizon = p.horizon if full else min(20, p.horizon)
            out = state_metrics(
                rollout_all(state_step(predictor, scale), eval_data, horizon), eval_data, horizon
            )
        else:
            out = action_metrics(predictor, *action_features(setup, eval_data))
        predictor.train()
        return out

    def save(iterations: int) -> Path:
        stats = embedding_meta(predictor, setup, data)  # over the data it trains on now
        return save_predictor(
            run_dir / PREDICTOR_FILE,
            predictor.net,
            model_name=predictor.name,
            model_kwargs=kwargs,
            meta={**meta, "iterations": iterations, **stats},
        )

    generator = torch.Generator().manual_seed(cfg.seed)
    bar = tqdm(range(1, p.iterations + 1), disable=not progress, desc="predict", unit="it")
    running, last_log = 0.0, time.perf_counter()
    for it in bar:
        if it > 1 and (it - 1) % p.refresh_every == 0:
            data = collect_trajectories(train_env, policy)
        batch = data.sample_windows(p.batch_size, p.window, generator)
        if p.target == "state":
            loss = rollout_loss(predictor, scale, batch, p.train_protocol)
        else:
            loss = window_loss(predictor, *action_features(setup, batch))
        if not torch.isfinite(loss):
            raise FloatingPointError(f"prediction loss is {loss.item()} at iteration {it}")
        optimizer.zero_grad()
        loss.backward()
        if p.grad_clip is not None:
            torch.nn.utils.clip_grad_norm_(predictor.parameters(), p.grad_clip)
        optimizer.step()
        running += loss.item()
        if it % p.log_every == 0 or it == p.iterations:
            now = time.perf_counter()
            count = p.log_every if it % p.log_every == 0 else it % p.log_every
            metrics = {
                "predict/train_loss": running / count,
                "time/iterations_per_s": count / (now - last_log),
            }
            running, last_log = 0.0, now
            logger.log(metrics, step=it)
            bar.set_postfix(loss=f"{metrics['predict/train_loss']:.4g}")
        if it % p.eval_every == 0 and it != p.iterations:
            logger.log(_scalars(evaluate(full=False)), step=it)
        if it % p.checkpoint_every == 0:
            save(it)
    bar.close()

    final = evaluate(full=True)
    logger.log(_scalars(final), step=p.iterations)
    path = save(p.iterations)
    result = PredictResult(run_dir, path, _scalars(final))
    if p.target == "state":
        predictor.eval()
        models = {predictor.name: state_step(predictor, scale), **reference_models(cfg.env.backend)}
        rollouts = {name: rollout_all(fn, eval_data, p.horizon) for name, fn in models.items()}
        errors = {name: state_metrics(r, eval_data, p.horizon) for name, r in rollouts.items()}
        result.outputs = write_outputs(run_dir, eval_data, rollouts, errors, p.horizon)
        for name in reference_models(cfg.env.backend):
            logger.log(
                _scalars(errors[name], prefix=f"predict/baseline/{name}/"), step=p.iterations
            )
    logger.log({"time/total_s": time.perf_counter() - start}, step=p.iterations)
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
