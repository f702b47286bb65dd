"""Builders from a recipe to training objects: environment, replay buffer, optimizers.

The recipe they get is a valid one: :func:`~marl_gn.config.load_recipe` checks every setting and
their relations (:mod:`marl_gn.config.checks`). The memory they will hold is estimated, and
refused where it cannot fit, before they are built (:mod:`marl_gn.control.memory`).
"""

from __future__ import annotations

import torch
from torchrl.data import LazyTensorStorage, PrioritizedSampler, TensorDictReplayBuffer
from torchrl.envs import Compose, InitTracker, StepCounter, TransformedEnv

from marl_gn.config import RecipeConfig, RecipeError
from marl_gn.control.algorithm import MultiAgentDDPG
from marl_gn.control.memory import check_env_memory, check_memory, network_bytes
from marl_gn.envs import make_env
from marl_gn.modules import gn_hidden_primer

__all__ = [
    "build_env",
    "build_optimizers",
    "build_replay_buffer",
    "check_memory",  # re-exported from marl_gn.control.memory, where it lives
    "network_bytes",  # (the same)
]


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

    With ``control.model.horizon > 0`` TorchRL's ``StepCounter`` adds ``"step_count"`` (steps
    since the reset), from which value expansion knows how many steps an episode has left.

    Returns:
        TransformedEnv: The environment.

    Raises:
        RecipeError: The simulator refuses a setting (a size for a task of fixed size, an
            argument of ``env.task_kwargs`` it does not take).
        ResourceError: The environments cannot fit in the memory available
            (:func:`~marl_gn.control.memory.check_env_memory`, before any is built).
    """
    e = cfg.env
    check_env_memory(cfg, e.num_envs if num_envs is None else num_envs, num_agents)
    try:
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
    except ValueError as err:  # a size or task argument the simulator refuses
        raise RecipeError(str(err), source="env") from None
    transforms = []
    if cfg.control.model.horizon > 0:  # value expansion stops at the episode's end
        transforms.append(StepCounter(update_done=False))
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


def lr_factor(cfg: RecipeConfig, num_agents: int) -> float:
    """``(control.lr_reference_agents / N) ** control.lr_agents_power``: the factor of the
    actor, critic and embedding learning rates at ``num_agents`` agents; 1 without a reference.

    Example:
        >>> from marl_gn.config import load_recipe
        >>> cfg = load_recipe("quickstart", ["control.lr_reference_agents=3"])
        >>> lr_factor(cfg, 12)  # (3 / 12) ** 0.5
        0.5
    """
    c = cfg.control
    if c.lr_reference_agents is None:
        return 1.0
    return (c.lr_reference_agents / num_agents) ** c.lr_agents_power


def build_optimizers(cfg: RecipeConfig, algo: MultiAgentDDPG) -> dict[str, torch.optim.Adam]:
    """Separate Adam optimizers: ``actor`` (one parameter group per group) and ``critic``, and
    ``model`` for a trained dynamics model (``control.model``, at ``control.model.lr``).

    The critic optimizer also holds the GN embedding's trainable parameters (``joint`` and
    ``finetune`` modes), as its own parameter group, at ``control.embedding.lr`` when set.
    With ``control.lr_reference_agents`` every rate but the model's is scaled by
    :func:`lr_factor` at the learner's number of agents. Both use ``control.adam_eps`` and the
    ``foreach`` implementation (one call per step for all
    tensors; on CPU the same numbers as the per-tensor loop, fewer dispatches).
    """
    c = cfg.control
    f = lr_factor(cfg, sum(algo.groups.values()))
    actor = [{"params": algo.actor_parameters(g)} for g in algo.groups]
    critic = [{"params": algo.critic_parameters(g)} for g in algo.groups]
    if algo.embedding_parameters():
        group = {"params": algo.embedding_parameters()}
        if c.embedding.lr is not None:
            group["lr"] = c.embedding.lr * f
        critic.append(group)
    out = {
        "actor": torch.optim.Adam(actor, lr=c.actor_lr * f, eps=c.adam_eps, foreach=True),
        "critic": torch.optim.Adam(critic, lr=c.critic_lr * f, eps=c.adam_eps, foreach=True),
    }
    if algo.dynamics is not None and c.model.train:
        params = list(algo.dynamics.parameters())
        out["model"] = torch.optim.Adam(params, lr=c.model.lr, eps=c.adam_eps, foreach=True)
    return out
