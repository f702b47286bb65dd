"""Checks of a recipe that relate settings to each other, beside the schema that types them.

The schema (:mod:`marl_gn.config.validate`) checks each value on its own: its type, bounds and
allowed names. The checks here relate settings (``control.frames_per_batch`` against
``env.num_envs * env.max_steps``, ``predict.horizon`` against ``env.max_steps``...).
:func:`~marl_gn.config.loader.load_recipe` runs them for the command it is given, so a recipe
that a command loaded is a valid one, and whatever validates a recipe (a command, a sweep) needs
this package alone.

A recipe serves one command: ``train`` (the control section) or ``predict`` (the prediction
section); :func:`recipe_command` tells which from the recipe, and a command may say it.

Example:
    >>> from marl_gn.config import load_recipe
    >>> cfg = load_recipe({}, ["env.num_envs=2", "control.frames_per_batch=50"], command="train")
    >>> load_recipe({}, ["control.frames_per_batch=30"], command="train")
    Traceback (most recent call last):
    ...
    marl_gn.config.errors.RecipeError: recipe: control.frames_per_batch: must be a multiple of \
env.num_envs * env.max_steps = 25 (every batch holds whole episodes), got 30
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

from marl_gn.config.algorithms import ALGORITHMS
from marl_gn.config.errors import RecipeError
from marl_gn.config.model import model_problems
from marl_gn.config.predict import PredictConfig
from marl_gn.config.schema import RecipeConfig

Command = Literal["train", "predict"]
"""What a recipe is for: ``train`` (``marl-gn train``, ``evaluate``) or ``predict``."""
LOCAL_OBS_TASKS = ("simple_spread",)
"""Tasks whose policies may read the local observation (``control.policy_obs: local``) or the
entity encoding (``control.policy_obs: entity``, ``control.critic_obs: entity``)."""
PREDICTION_TASKS = ("simple_spread",)
"""Tasks with prediction data (node states, the greedy expert)."""
TRAINING_SEEDS = 2**40
"""Training episodes are seeded at or above this (``seed * 2**32 + frame``-like offsets on top);
evaluation seeds stay below it, so the two sets of start states are disjoint by construction."""
VMAS_SEEDS = 2**32
"""VMAS seeds NumPy's global generator with a seed, which must lie below this."""


def recipe_command(config: RecipeConfig) -> Command:
    """``"predict"`` for a recipe whose ``predict`` section is off the defaults, else ``"train"``.

    Example:
        >>> from marl_gn.config import load_recipe
        >>> recipe_command(load_recipe("quickstart"))
        'train'
        >>> recipe_command(load_recipe("predict_state_in"))
        'predict'
    """
    return "predict" if config.predict != PredictConfig() else "train"


def check_control(cfg: RecipeConfig) -> None:
    """Check the relations between the settings of ``cfg.control`` and ``cfg.env``.

    Raises:
        RecipeError: Naming the first setting that does not fit.
    """
    c, e = cfg.control, cfg.env
    episode_frames = e.num_envs * e.max_steps
    problems = []
    if c.frames_per_batch % episode_frames:
        problems.append(
            (
                "control.frames_per_batch",
                f"must be a multiple of env.num_envs * env.max_steps = {episode_frames} "
                f"(every batch holds whole episodes), got {c.frames_per_batch}",
            )
        )
    if c.total_frames % c.frames_per_batch:
        lower = c.total_frames // c.frames_per_batch * c.frames_per_batch
        upper = lower + c.frames_per_batch
        fits = f"{lower} or {upper}" if lower else f"{upper}"
        problems.append(
            (
                "control.total_frames",
                f"must be a multiple of control.frames_per_batch = {c.frames_per_batch} (the "
                f"run collects whole batches, and would train {upper} frames), got "
                f"{c.total_frames}; use {fits}",
            )
        )
    if c.exploration.sigma_end > c.exploration.sigma_init:
        problems.append(
            ("control.exploration.sigma_end", "must not exceed control.exploration.sigma_init")
        )
    emb, pre = c.embedding, c.embedding.pretrain
    spec = ALGORITHMS[c.algorithm]  # the schema has checked the name
    if c.actor_update not in spec.actor_updates:
        problems.append(
            (
                "control.actor_update",
                f"{c.algorithm} takes {' or '.join(spec.actor_updates)}, got {c.actor_update!r}",
            )
        )
    if emb.edge_features and emb.mode != "joint":
        problems.append(
            (
                "control.embedding.edge_features",
                f"needs mode joint: a loaded ({emb.mode}) GN module has no edge inputs",
            )
        )
    if emb.normalize == "checkpoint" and emb.mode == "joint":
        problems.append(
            (
                "control.embedding.normalize",
                "'checkpoint' standardizes E with a predictor checkpoint's statistics and needs "
                "mode frozen or finetune; a new (joint) GN module has none: use layernorm",
            )
        )
    if emb.aux_weight > 0 and emb.mode == "frozen":
        problems.append(
            (
                "control.embedding.aux_weight",
                "trains the GN module, which mode frozen keeps fixed (the loss would change "
                "nothing); use mode finetune or joint, or aux_weight 0",
            )
        )
    if spec.has_embedding and emb.mode != "joint" and not emb.checkpoint and not pre.recipe:
        problems.append(
            (
                "control.embedding.checkpoint",
                f"mode {emb.mode!r} needs a checkpoint (or control.embedding.pretrain.recipe)",
            )
        )
    if pre.recipe and (not spec.has_embedding or emb.mode == "joint"):
        problems.append(
            (
                "control.embedding.pretrain.recipe",
                "pretrains the GN embedding (of gn_maddpg) in mode frozen or finetune",
            )
        )
    if emb.checkpoint and spec.has_embedding and emb.mode != "joint":
        path = Path(emb.checkpoint)
        if not path.is_file():
            what = "is a folder" if path.is_dir() else "does not exist"
            problems.append(
                (
                    "control.embedding.checkpoint",
                    f"{path} {what}; give the predictor.pt that `marl-gn predict` wrote",
                )
            )
    if pre.recipe and emb.checkpoint:
        problems.append(
            ("control.embedding.checkpoint", "is written by the pretraining; set one of the two")
        )
    if pre.expert and not pre.recipe:
        problems.append(("control.embedding.pretrain.expert", "needs pretrain.recipe"))
    episodes = max(c.eval.episodes, c.eval.final_episodes)  # seeds eval.seed + k, k < episodes
    if c.eval.seed + episodes > TRAINING_SEEDS:
        what = "episodes" if episodes == c.eval.episodes else "final_episodes"
        problems.append(
            (
                "control.eval.seed",
                f"must be at most 2**40 - control.eval.{what} = "
                f"{TRAINING_SEEDS - episodes} (seeds above are training's)",
            )
        )
    if e.backend == "vmas" and c.eval.seed >= VMAS_SEEDS:
        problems.append(
            (
                "control.eval.seed",
                f"must be below 2**32 with env.backend: vmas (VMAS seeds NumPy, which takes "
                f"seeds below 2**32), got {c.eval.seed}",
            )
        )
    if c.action == "gumbel_softmax" and c.exploration.kind != "none":
        problems.append(
            (
                "control.exploration.kind",
                "must be 'none' with control.action: gumbel_softmax (its sample explores)",
            )
        )
    if c.action == "gumbel_softmax" and c.td3.target_noise > 0:
        problems.append(
            (
                "control.td3.target_noise",
                "must be 0 with control.action: gumbel_softmax (its target actions are samples "
                "already, and Gaussian noise would take them off the simplex)",
            )
        )
    if c.replay.size < c.batch_size:
        problems.append(("control.replay.size", f"must be at least batch_size = {c.batch_size}"))
    if c.policy_obs == "local" and e.task not in LOCAL_OBS_TASKS:
        problems.append(
            (
                "control.policy_obs",
                f"'local' is defined for {', '.join(LOCAL_OBS_TASKS)} (landmarks and teammates); "
                f"{e.task}'s agents need their observation o_i",
            )
        )
    if c.imitation.policy is not None and e.task not in LOCAL_OBS_TASKS:
        problems.append(
            (
                "control.imitation.policy",
                f"the scripted policies are {', '.join(LOCAL_OBS_TASKS)}'s; {e.task} has none",
            )
        )
    if c.imitation.policy is not None and c.action != "tanh":
        problems.append(
            (
                "control.imitation.policy",
                "imitates the scripted actions with control.action: tanh only (a Gumbel-softmax "
                "policy's actions are samples)",
            )
        )
    local = "local" in (c.policy_obs, c.critic_obs)
    if local and c.local_obs.landmarks + c.local_obs.agents == 0:
        problems.append(("control.local_obs", "keeps no landmark and no teammate"))
    for key, value in (("control.policy_obs", c.policy_obs), ("control.critic_obs", c.critic_obs)):
        if value in ("entity", "local") and e.task not in LOCAL_OBS_TASKS:
            problems.append(
                (
                    key,
                    f"{value!r} is defined for {', '.join(LOCAL_OBS_TASKS)} (landmarks and "
                    f"teammates); {e.task}'s agents need their observation o_i",
                )
            )
    uses_entity = "entity" in (c.policy_obs, c.critic_obs)
    if uses_entity and c.entity.landmarks == 0 and c.entity.agents == 0:
        problems.append(("control.entity", "keeps no landmark and no other agent"))
    if cfg.device.startswith("cuda") and not _cuda_available():
        problems.append(
            ("device", f"{cfg.device!r}, but CUDA is not available on this machine; use cpu")
        )
    if c.compile and not spec.compilable:
        compilable = [name for name, a in ALGORITHMS.items() if a.compilable]
        problems.append(
            (
                "control.compile",
                f"is not offered for {c.algorithm}: the compiled loss gave the GN module another "
                f"gradient than the eager one (docs/control.md); use it with "
                f"{' or '.join(compilable)}",
            )
        )
    problems += _training_technique_problems(cfg) + model_problems(cfg)
    if problems:
        key, message = problems[0]
        raise RecipeError(message, source="recipe", key=key)


def _training_technique_problems(cfg: RecipeConfig) -> list[tuple[str, str]]:
    """``(key, message)`` of agent ids and n-step returns that do not fit the other settings."""
    c, problems = cfg.control, []
    if c.agent_id and not c.share_params:
        problems.append(
            (
                "control.agent_id",
                "needs control.share_params: true (per-agent networks tell the agents apart "
                "already)",
            )
        )
    if c.n_step > 1 and c.gamma == 0:
        problems.append(("control.n_step", "needs control.gamma > 0 (gamma 0 is TD(0))"))
    if c.n_step > 1 and ALGORITHMS[c.algorithm].has_embedding and c.embedding.aux_weight > 0:
        problems.append(
            (
                "control.n_step",
                "replaces the next state by the one n steps later, where "
                "control.embedding.aux_weight's one-step state prediction needs s_{t+1}; "
                "set one of the two",
            )
        )
    return problems


def _cuda_available() -> bool:
    import torch  # here, not at import: `marl-gn --help` loads no torch

    return torch.cuda.is_available()


def check_predict(cfg: RecipeConfig) -> None:
    """Check the relations between the settings of ``cfg.predict`` and ``cfg.env``.

    Raises:
        RecipeError: Naming the first setting that does not fit.
    """
    p = cfg.predict
    if cfg.env.task not in PREDICTION_TASKS:
        raise RecipeError(f"prediction runs on {', '.join(PREDICTION_TASKS)} only", key="env.task")
    if p.horizon > cfg.env.max_steps:
        raise RecipeError(
            f"episodes of env.max_steps={cfg.env.max_steps} steps are shorter than the horizon "
            f"{p.horizon}; set env.max_steps >= predict.horizon",
            key="predict.horizon",
        )
    if cfg.env.backend == "vmas" and p.eval_seed >= VMAS_SEEDS:
        raise RecipeError(
            f"must be below 2**32 with env.backend: vmas (VMAS seeds NumPy, which takes seeds "
            f"below 2**32), got {p.eval_seed}",
            key="predict.eval_seed",
        )
    if p.window > cfg.env.max_steps:
        raise RecipeError(f"must be <= env.max_steps={cfg.env.max_steps}", key="predict.window")
    if p.model.edge_features and p.model.name == "mlp":
        raise RecipeError("the MLP baseline has no edges", key="predict.model.edge_features")
    if p.target == "action" and p.policy == "random":
        raise RecipeError(
            "action prediction needs an expert policy (allowed: greedy, checkpoint)",
            key="predict.policy",
        )
    if p.policy == "checkpoint" and not p.expert:
        raise RecipeError("policy 'checkpoint' needs a training run folder", key="predict.expert")


CHECKS: dict[str, Callable[[RecipeConfig], None]] = {
    "train": check_control,
    "predict": check_predict,
}
"""The relation checks of each command's recipe."""


def check_recipe(cfg: RecipeConfig, command: Command | None = None) -> None:
    """Run the relation checks of ``command`` (default: :func:`recipe_command`) on ``cfg``.

    Raises:
        RecipeError: The first setting that does not fit, or an unknown ``command``.
    """
    command = recipe_command(cfg) if command is None else command
    if command not in CHECKS:
        raise RecipeError(f"unknown command {command!r} (allowed: {', '.join(CHECKS)})")
    CHECKS[command](cfg)


RESUMABLE = (
    "control.total_frames",
    "control.eval.",
    "control.checkpoint.every_frames",
    "control.checkpoint.keep_free_mb",
    "control.log_every_frames",
    "control.actor_lr",
    "control.critic_lr",
    "control.embedding.lr",
    "control.embedding.pretrain.overrides",
    "control.embedding.pretrain.expert_overrides",
    "logger.",
    "threads",
)
"""Settings a resumed run may change: how long it runs, what it evaluates and logs, its learning
rates, and the overrides of stages not run yet. Everything else would change the model, the task
or the data that the checkpoint holds."""


PREDICT_RESUMABLE = (
    "predict.iterations",
    "predict.eval_every",
    "predict.log_every",
    "predict.checkpoint_every",
    "predict.progress",
    "logger.",
    "threads",
)
"""Settings a resumed prediction run may change: how long it trains, how often it evaluates,
logs and checkpoints, and what it shows. Everything else would change the model, the task or the
data that the checkpoint holds."""


def recipe_changes(before: RecipeConfig, after: RecipeConfig) -> list[tuple[str, Any, Any]]:
    """``(dotted key, before, after)`` of every setting that differs, in schema order.

    Example:
        >>> from marl_gn.config import load_recipe
        >>> recipe_changes(load_recipe({}), load_recipe({}, ["seed=3", "control.actor_lr=0.5"]))
        [('seed', 0, 3), ('control.actor_lr', 0.01, 0.5)]
    """

    def flat(data: dict, prefix: str = "") -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in data.items():
            if isinstance(value, dict) and value and key != "task_kwargs":
                out.update(flat(value, f"{prefix}{key}."))
            else:
                out[f"{prefix}{key}"] = value
        return out

    a, b = flat(dataclasses.asdict(before)), flat(dataclasses.asdict(after))
    return [(k, a.get(k), b.get(k)) for k in dict.fromkeys([*a, *b]) if a.get(k) != b.get(k)]


def check_resume(
    before: RecipeConfig, after: RecipeConfig, resumable: tuple[str, ...] = RESUMABLE
) -> list[tuple[str, Any, Any]]:
    """The changes of a resumed run's recipe, refusing those it cannot honour.

    Args:
        before (RecipeConfig): The run's saved recipe.
        after (RecipeConfig): The recipe it resumes with.
        resumable (tuple[str, ...], default RESUMABLE): The settings that may change (a name,
            or a prefix ending in ``.``): :data:`RESUMABLE` for ``marl-gn train``,
            :data:`PREDICT_RESUMABLE` for ``marl-gn predict``.

    Returns:
        The allowed changes, to apply and record.

    Raises:
        RecipeError: Listing every change that would alter the model, the task or the data.
    """
    changes = recipe_changes(before, after)
    refused = [c for c in changes if not any(_resumable(c[0], p) for p in resumable)]
    if refused:
        listed = ", ".join(f"{k} ({a!r} -> {b!r})" for k, a, b in refused)
        raise RecipeError(
            f"a resumed run cannot change {listed}: the checkpoint holds a model, task and data "
            "made with the saved values; start a new run for these",
            source="--resume",
        )
    return changes


def _resumable(key: str, allowed: str) -> bool:
    return key.startswith(allowed) if allowed.endswith(".") else key == allowed
