"""Builders from a recipe to training objects: environment, replay buffer, optimizers.

The recipe they get is a valid one: :func:`~marl_gn.config.load_recipe` checks every setting and
their relations (:mod:`marl_gn.config.checks`).
"""

from __future__ import annotations

import os

import torch
from torchrl.data import LazyTensorStorage, PrioritizedSampler, TensorDictReplayBuffer
from torchrl.envs import Compose, InitTracker, StepCounter, TransformedEnv

from marl_gn import keys
from marl_gn.config import RecipeConfig, RecipeError
from marl_gn.config.algorithms import algorithm_spec
from marl_gn.control.algorithm import MultiAgentDDPG, group_dims
from marl_gn.envs import make_env
from marl_gn.errors import ResourceError
from marl_gn.modules import gn_hidden_primer
from marl_gn.modules.critic import critic_input_size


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
    """
    e = cfg.env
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


def replay_row_bytes(cfg: RecipeConfig, env: TransformedEnv) -> int:
    """Bytes of one stored transition of ``env`` (what the replay buffer keeps of it: no
    episode returns, no task metrics; the GN hidden graphs of ``gn_maddpg`` and the steps of
    ``control.n_step`` included)."""
    row = env.fake_tensordict()[0]
    skip = (keys.EPISODE_REWARD, keys.METRICS)
    size = sum(
        v.numel() * v.element_size()
        for k, v in row.items(True, True)
        if not any(part in skip for part in (k if isinstance(k, tuple) else (k,)))
    )
    agents = sum(len(idx) for idx in env.base_env.group_map.values())
    if algorithm_spec(cfg.control.algorithm).hidden_state:  # h^{t-1}, h^t per agent, float32
        size += 2 * agents * cfg.control.embedding.hidden_size * 4
    if cfg.control.n_step > 1:  # steps_to_next_obs of every agent, int64
        size += agents * 8
    return size + 8  # the buffer's own index


def available_memory(device: str) -> int | None:
    """Bytes of memory available now on ``device`` (``None`` where it cannot be read)."""
    if device.startswith("cuda"):
        return torch.cuda.mem_get_info(torch.device(device))[0]
    try:
        with open("/proc/meminfo") as f:
            info = dict(line.split(":", 1) for line in f)
        return int(info["MemAvailable"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        try:
            return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return None


def _critic_inputs(cfg: RecipeConfig, env: TransformedEnv) -> tuple[dict, int]:
    """``(n_agents, policy_obs_dim, act_dim, critic_input_size)`` per group, and the GN
    embedding's size (0 without one) as the policy and critic see it. The entity encoders' own
    weights (a few thousand) are left out, as the GN module's."""
    c = cfg.control
    dims = group_dims(env)
    spec = algorithm_spec(c.algorithm)
    hidden = c.embedding.hidden_size if spec.has_embedding else 0
    critic_dims = dims
    if c.critic_obs == "entity":  # the critic's encoding stands for o_i
        critic_dims = {g: (n, c.entity.size, act) for g, (n, _, act) in dims.items()}
    policy_obs = {g: obs for g, (_, obs, _) in dims.items()}
    if c.policy_obs == "entity":
        policy_obs = dict.fromkeys(dims, keys.NODE_STATE_DIM + c.entity.size)
    return {
        g: (n, policy_obs[g], act, critic_input_size(spec.critic_view, g, critic_dims, hidden))
        for g, (n, _, act) in dims.items()
    }, hidden


def network_bytes(cfg: RecipeConfig, env: TransformedEnv) -> int:
    """About the bytes of every actor and critic, counting each weight 5 times (online, target,
    gradient, Adam's two moments): what grows with N in MADDPG, whose critics read every agent's
    observation and action; TD3's twin critic (``control.td3.twin_critics``) twice. The GN module
    (a few thousand weights) is left out."""
    c, (cells, depth) = cfg.control, (cfg.control.network.num_cells, cfg.control.network.depth)
    inputs, hidden = _critic_inputs(cfg, env)
    critics = 2 if c.td3.twin_critics else 1

    def mlp(inputs: int, outputs: int) -> int:
        return inputs * cells + (depth - 1) * cells * cells + cells * outputs

    weights = 0
    for n, obs, act, critic_in in inputs.values():
        heads = critics * mlp(critic_in, 1) + mlp(obs + hidden, act)
        weights += (1 if c.share_params else n) * heads
    return 5 * 4 * weights


def update_bytes(cfg: RecipeConfig, env: TransformedEnv) -> int:
    """About the bytes of one update's critic inputs: ``control.batch_size`` rows of every
    agent's critic input for the sampled states, their next states and the actor loss (3 copies,
    float32; TD3's twin critic reads the same ones). MADDPG's grows with N^2 per row: at
    N = 100 on simple_spread, 25 GiB per copy."""
    inputs, _ = _critic_inputs(cfg, env)
    rows = sum(n * critic_in for n, _, _, critic_in in inputs.values())
    return 3 * 4 * cfg.control.batch_size * rows


def check_memory(cfg: RecipeConfig, env: TransformedEnv) -> int:
    """Refuse a replay buffer, networks and update that cannot fit in the memory available (the
    buffer is allocated whole at the first write); returns the estimate in bytes.

    Raises:
        ResourceError: The estimate exceeds the memory available on ``cfg.device``; the
            message gives its parts.
    """
    row = replay_row_bytes(cfg, env)
    buffer, networks = cfg.control.replay.size * row, network_bytes(cfg, env)
    update = update_bytes(cfg, env)
    have, need = available_memory(cfg.device), buffer + networks + update
    if have is not None and need > have:
        n = sum(len(idx) for idx in env.base_env.group_map.values())
        parts = {"control.replay.size": buffer, "control.network.num_cells": networks}
        key = max({**parts, "control.batch_size": update}.items(), key=lambda kv: kv[1])[0]
        raise ResourceError(
            f"{key}: training needs about {need / 2**30:.1f} GiB "
            f"(the replay buffer {buffer / 2**30:.1f} GiB: {cfg.control.replay.size} transitions "
            f"of {row / 2**10:.1f} KiB with {n} agents; the networks {networks / 2**30:.1f} GiB; "
            f"one update's critic inputs {update / 2**30:.1f} GiB) and {cfg.device} has "
            f"{have / 2**30:.1f} GiB available; lower control.replay.size, control.batch_size, "
            "env.num_agents or control.network.num_cells"
        )
    return need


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
    """Separate Adam optimizers: ``actor`` (one parameter group per group) and ``critic``, and
    ``model`` for a trained dynamics model (``control.model``, at ``control.model.lr``).

    The critic optimizer also holds the GN embedding's trainable parameters (``joint`` and
    ``finetune`` modes), as its own parameter group, at ``control.embedding.lr`` when set.
    Both use ``control.adam_eps`` and the ``foreach`` implementation (one call per step for all
    tensors; on CPU the same numbers as the per-tensor loop, fewer dispatches).
    """
    c = cfg.control
    actor = [{"params": algo.actor_parameters(g)} for g in algo.groups]
    critic = [{"params": algo.critic_parameters(g)} for g in algo.groups]
    if algo.embedding_parameters():
        group = {"params": algo.embedding_parameters()}
        if c.embedding.lr is not None:
            group["lr"] = c.embedding.lr
        critic.append(group)
    out = {
        "actor": torch.optim.Adam(actor, lr=c.actor_lr, eps=c.adam_eps, foreach=True),
        "critic": torch.optim.Adam(critic, lr=c.critic_lr, eps=c.adam_eps, foreach=True),
    }
    if algo.dynamics is not None and c.model.train:
        params = list(algo.dynamics.parameters())
        out["model"] = torch.optim.Adam(params, lr=c.model.lr, eps=c.adam_eps, foreach=True)
    return out
