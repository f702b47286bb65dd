"""Builders from a recipe to training objects: environment, replay buffer, optimizers.

Each builder reads one part of the recipe and checks what the schema cannot (relations between
settings), raising :class:`~marl_gn.config.RecipeError` that names the key.

Example:
    >>> from marl_gn.config import load_recipe
    >>> cfg = load_recipe({}, ["env.num_envs=2", "control.frames_per_batch=50"])
    >>> check_control(cfg)
    >>> check_control(load_recipe({}, ["control.frames_per_batch=30"]))
    Traceback (most recent call last):
    ...
    marl_gn.config.errors.RecipeError: recipe: control.frames_per_batch: must be a multiple of \
env.num_envs * env.max_steps = 25 (every batch holds whole episodes), got 30
"""

from __future__ import annotations

import torch
from torchrl.data import LazyTensorStorage, PrioritizedSampler, TensorDictReplayBuffer
from torchrl.envs import Compose, InitTracker, TransformedEnv

from marl_gn.config import RecipeConfig, RecipeError
from marl_gn.control.algorithm import MultiAgentDDPG
from marl_gn.envs import make_env
from marl_gn.modules import gn_hidden_primer

LOCAL_OBS_TASKS = ("simple_spread",)
"""Tasks whose policies may read the local observation (``control.policy_obs: local``)."""


def check_control(cfg: RecipeConfig) -> None:
    """Check the relations between settings of ``cfg.control`` and ``cfg.env``.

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
    if c.exploration.sigma_end > c.exploration.sigma_init:
        problems.append(
            ("control.exploration.sigma_end", "must not exceed control.exploration.sigma_init")
        )
    if c.algorithm == "gn_maddpg" and c.embedding.mode != "joint" and not c.embedding.checkpoint:
        problems.append(
            ("control.embedding.checkpoint", f"mode {c.embedding.mode!r} needs a checkpoint")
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
    if c.policy_obs == "local" and c.local_obs.landmarks + c.local_obs.agents == 0:
        problems.append(("control.local_obs", "keeps no landmark and no teammate"))
    if problems:
        key, message = problems[0]
        raise RecipeError(message, source="recipe", key=key)


def build_env(
    cfg: RecipeConfig,
    *,
    num_envs: int | None = None,
    num_agents: int | None = None,
    seed: int | None = None,
    hidden_size: int | None = None,
    init_tracker: bool = False,
) -> TransformedEnv:
    """The recipe's environment, with the transforms the learner needs.

    Args:
        cfg (RecipeConfig): The recipe.
        num_envs (int | None): Overrides ``env.num_envs`` (evaluation runs K episodes at once).
        num_agents (int | None): Overrides ``env.num_agents``.
        seed (int | None): Overrides ``seed``.
        hidden_size (int | None): Add a zero GN hidden graph at every reset (``gn_maddpg``).
        init_tracker (bool, default False): Add ``is_init`` (Ornstein-Uhlenbeck noise).

    Returns:
        TransformedEnv: The environment.
    """
    e = cfg.env
    env = make_env(
        e.task,
        num_agents=e.num_agents if num_agents is None else num_agents,
        backend=e.backend,
        num_envs=e.num_envs if num_envs is None else num_envs,
        max_steps=e.max_steps,
        seed=cfg.seed if seed is None else seed,
        device=cfg.device,
        **e.task_kwargs,
    )
    transforms = []
    if init_tracker:
        transforms.append(InitTracker())
    if hidden_size is not None:
        groups = {g: len(idx) for g, idx in env.group_map.items()}
        transforms.append(gn_hidden_primer(groups, hidden_size, env.num_envs))
    return TransformedEnv(env, Compose(*transforms))


def build_replay_buffer(cfg: RecipeConfig) -> TensorDictReplayBuffer:
    """Replay buffer of ``control.replay.size`` transitions, uniform or prioritized."""
    r, c = cfg.control.replay, cfg.control
    sampler = PrioritizedSampler(r.size, r.alpha, r.beta) if r.prioritized else None
    kwargs = {"sampler": sampler} if sampler is not None else {}
    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(r.size, device=cfg.device),
        batch_size=c.batch_size,
        **kwargs,
    )


def build_optimizers(cfg: RecipeConfig, algo: MultiAgentDDPG) -> dict[str, torch.optim.Adam]:
    """Separate Adam optimizers: ``actor`` (one parameter group per group) and ``critic``.

    The critic optimizer also holds the GN embedding's trainable parameters (``joint`` and
    ``finetune`` modes), as its own parameter group, at ``control.embedding.lr`` when set.
    """
    c = cfg.control
    actor = [{"params": algo.actor_parameters(g)} for g in algo.groups]
    critic = [{"params": algo.critic_parameters(g)} for g in algo.groups]
    if algo.embedding_parameters():
        group = {"params": algo.embedding_parameters()}
        if c.embedding.lr is not None:
            group["lr"] = c.embedding.lr
        critic.append(group)
    return {
        "actor": torch.optim.Adam(actor, lr=c.actor_lr),
        "critic": torch.optim.Adam(critic, lr=c.critic_lr),
    }
