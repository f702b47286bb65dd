"""The memory a run will hold, estimated from its recipe before anything is built.

A setting that cannot fit (``env.num_agents=100000``, a replay buffer of a billion transitions) is
refused in a fraction of a second with one line that gives the estimate, the memory available and
the settings to lower, instead of a traceback from the allocation minutes later. The estimate
needs no environment: :func:`env_sizes` computes the observation sizes from the task, the backend
and ``N`` (simple_spread's observation is ``4 + 2 L + 4 (N - 1)`` numbers), so the check costs the
same at ``N = 100000`` as at ``N = 3``.

What is counted (float32 numbers, int64 indices; about, not to the byte):

- the replay buffer, allocated whole at its first write (:func:`transition_bytes` per stored
  transition);
- the networks: actors and critics, each weight 5 times (online, target, gradient, Adam's two
  moments; :func:`network_bytes`);
- the environments: ``num_envs`` worlds, each with the simulator's pairwise terms (``[A, A]``
  and ``[A, L]`` per world) and a step's output, and the collected batch (:func:`env_bytes`);
- one update: the critic inputs of the sampled rows (:func:`update_bytes`; MADDPG's grow with
  ``N^2`` per row) and the GN embedding's edges, ``N (N - 1)`` per graph of a full graph, for
  every graph of the update's embedding passes (:func:`graph_bytes`);
- the evaluation: :data:`EVAL_CHUNK` episodes at most side by side (:func:`evaluation_bytes`).

:func:`check_memory` sums them for ``marl-gn train`` (before the run folder is made),
:func:`check_evaluation_memory` for ``marl-gn evaluate`` and :func:`check_env_memory` for every
environment :func:`~marl_gn.control.builders.build_env` builds.

Example:
    >>> from marl_gn.config import load_recipe
    >>> sizes = env_sizes(load_recipe("quickstart", ["env.num_agents=100000"]))
    >>> sizes.groups["agents"]  # (agents, observation size, action size)
    (100000, 600000, 5)
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import torch

from marl_gn import keys
from marl_gn.config import RecipeConfig
from marl_gn.config.algorithms import algorithm_spec
from marl_gn.control.algorithm import group_dims
from marl_gn.envs import get_task
from marl_gn.envs.torch_spec import MOVE_DIM
from marl_gn.errors import ResourceError
from marl_gn.modules.critic import critic_input_size
from marl_gn.modules.graphs import EDGE_FEATURES
from marl_gn.modules.local_obs import local_observation_size

__all__ = [
    "EVAL_CHUNK",
    "EnvSizes",
    "MemoryPart",
    "available_memory",
    "check_env_memory",
    "check_evaluation_memory",
    "check_memory",
    "critic_input_bytes",
    "env_bytes",
    "env_sizes",
    "evaluation_bytes",
    "graph_bytes",
    "network_bytes",
    "refuse_if_too_big",
    "training_parts",
    "transition_bytes",
    "update_bytes",
]

EVAL_CHUNK = 1000
"""The most evaluation episodes run side by side: a longer evaluation runs them in chunks of this
many (:class:`~marl_gn.control.evaluation.Evaluator`), so its memory does not grow with the
number of episodes."""
F32, I64, BOOL = 4, 8, 1
VMAS_MOVE_DIM = 2  # VMAS's force (x, y); mpe2's movement is MOVE_DIM, 5


@dataclass(frozen=True)
class EnvSizes:
    """The sizes of an environment that its memory depends on, known without building it.

    Attributes:
        groups (dict[str, tuple[int, int, int]]): Per group, in simulator order, its number of
            agents, observation size and action size.
        landmarks (int): Landmarks ``L`` (obstacles of simple_tag).
    """

    groups: dict[str, tuple[int, int, int]]
    landmarks: int

    @property
    def agents(self) -> int:
        """All agents ``A``, every group."""
        return sum(n for n, _, _ in self.groups.values())

    @classmethod
    def of_env(cls, env) -> EnvSizes:
        """The sizes of a built environment (an :class:`~marl_gn.envs.MPEEnvBase`, or a
        ``TransformedEnv`` of one)."""
        base = getattr(env, "base_env", env)
        return cls(group_dims(env), base.num_landmarks)


def env_sizes(cfg: RecipeConfig, num_agents: int | None = None) -> EnvSizes:
    """The sizes of the recipe's environment at ``num_agents``, from the task alone.

    The observations are mpe2's (the pettingzoo and torch backends) or VMAS's, with full
    observability: mpe2's ``num_landmark_neighbors`` and ``num_agent_neighbors`` of
    simple_spread are counted as the slots they keep; any other argument that shrinks an
    observation makes this an upper bound. Tested against the built environments of every task
    and backend.

    Args:
        cfg (RecipeConfig): The recipe (``env``).
        num_agents (int | None): Overrides ``env.num_agents``.

    Returns:
        EnvSizes: The sizes.
    """
    e = cfg.env
    task = get_task(e.task)
    n = num_agents or e.num_agents or task.default_num_agents
    kw, vmas = e.task_kwargs, e.backend == "vmas"
    act = VMAS_MOVE_DIM if vmas else MOVE_DIM
    names = [g for g, _ in task.groups]
    if e.task == "simple_spread":  # [v, p, landmarks, others, the others' comm (mpe2)]
        lm = kw.get("num_landmark_neighbors") or n
        others = kw.get("num_agent_neighbors") or n - 1
        obs = 4 + 2 * lm + 2 * others + (0 if vmas else 2 * others)
        return EnvSizes({names[0]: (n, obs, act)}, n)
    if e.task == "simple_tag":  # [v, p, obstacles, others, the good agents' velocities]
        good = kw.get("num_good_agents" if vmas else "num_good", 1)
        obstacles = kw.get("num_landmarks" if vmas else "num_obstacles", 2)
        head = 4 + 2 * obstacles + 2 * (n + good - 1)
        return EnvSizes(
            {names[0]: (n, head + 2 * good, act), names[1]: (good, head + 2 * (good - 1), act)},
            obstacles,
        )
    if e.task == "simple_adversary":  # [(goal), landmarks, others]: N landmarks, N + 1 agents
        return EnvSizes({names[0]: (1, 4 * n, act), names[1]: (n, 4 * n + 2, act)}, n)
    if e.task == "simple_speaker_listener":
        speaker = VMAS_MOVE_DIM + 3 if vmas else 3
        return EnvSizes({names[0]: (1, 3, speaker), names[1]: (1, 11, act)}, 3)
    if e.task == "simple_push":
        return EnvSizes({names[0]: (1, 8, act), names[1]: (1, 19, act)}, 2)
    # every task of marl_gn.envs.TASKS has its formula above (tests/control/test_memory.py)
    raise ValueError(f"env_sizes: task {e.task!r} has no size formula; add one beside the others")


def _sizes(env) -> EnvSizes:
    """``env``'s sizes, an :class:`EnvSizes` as it is or those of a built environment."""
    return env if isinstance(env, EnvSizes) else EnvSizes.of_env(env)


def transition_bytes(cfg: RecipeConfig, env) -> int:
    """Bytes of one stored transition (what the replay buffer keeps of a step: no episode
    returns, no task metrics; the GN hidden graphs of ``gn_maddpg``, ``is_init`` of
    Ornstein-Uhlenbeck noise, ``step_count`` of value expansion, the steps of
    ``control.n_step`` and the local views at ``t`` and ``t + 1`` of a local-view policy or
    critic included).

    Args:
        cfg (RecipeConfig): The recipe.
        env (EnvSizes | EnvBase): The environment, or its sizes (:func:`env_sizes`).
    """
    s, c = _sizes(env), cfg.control
    flags = len(keys.DONE_LEAVES) * BOOL
    size = 0
    for n, obs, act in s.groups.values():  # obs, node state and flags at t and t + 1
        size += n * (2 * (obs + keys.NODE_STATE_DIM) * F32 + act * F32 + F32 + 2 * flags)
    size += 2 * (s.landmarks * 2 * F32 + flags)
    if c.exploration.kind == "ou":
        size += 2 * BOOL
    if c.model.horizon > 0:
        size += 2 * I64
    if algorithm_spec(c.algorithm).hidden_state:  # h^{t-1}, h^t per agent
        size += 2 * s.agents * c.embedding.hidden_size * F32
    if c.n_step > 1:  # steps_to_next_obs of every agent
        size += s.agents * I64
    if "local" in (c.policy_obs, c.critic_obs):  # MultiAgentDDPG.store_views
        size += (
            2 * s.agents * local_observation_size(c.local_obs.landmarks, c.local_obs.agents) * F32
        )
    return size + I64  # the buffer's own index


def _critic_inputs(cfg: RecipeConfig, s: EnvSizes) -> tuple[dict, int]:
    """``(n_agents, policy_obs_dim, act_dim, critic_input_size)`` per group, and the GN
    embedding's size (0 without one) as the policy and critic see it. The entity encoders' own
    weights (a few thousand) are left out, as the GN module's."""
    c = cfg.control
    spec = algorithm_spec(c.algorithm)
    hidden = c.embedding.hidden_size if spec.has_embedding else 0
    dims, critic_dims = s.groups, s.groups
    if c.critic_obs == "entity":  # the critic's encoding stands for o_i
        critic_dims = {g: (n, c.entity.size, act) for g, (n, _, act) in dims.items()}
    if c.critic_obs == "local":  # the local view stands for o_i
        size = local_observation_size(c.local_obs.landmarks, c.local_obs.agents)
        critic_dims = {g: (n, size, act) for g, (n, _, act) in dims.items()}
    policy_obs = {g: obs for g, (_, obs, _) in dims.items()}
    if c.policy_obs == "entity":
        policy_obs = dict.fromkeys(dims, keys.NODE_STATE_DIM + c.entity.size)
    return {
        g: (n, policy_obs[g], act, critic_input_size(spec.critic_view, g, critic_dims, hidden))
        for g, (n, _, act) in dims.items()
    }, hidden


def network_bytes(cfg: RecipeConfig, env) -> int:
    """About the bytes of every actor and critic, counting each weight 5 times (online, target,
    gradient, Adam's two moments): what grows with N in MADDPG, whose critics read every agent's
    observation and action; TD3's twin critic (``control.td3.twin_critics``) twice. The GN module
    (a few thousand weights) is left out.

    Args:
        cfg (RecipeConfig): The recipe.
        env (EnvSizes | EnvBase): The environment, or its sizes (:func:`env_sizes`).
    """
    c, (cells, depth) = cfg.control, (cfg.control.network.num_cells, cfg.control.network.depth)
    inputs, hidden = _critic_inputs(cfg, _sizes(env))
    critics = 2 if c.td3.twin_critics else 1

    def mlp(inputs: int, outputs: int) -> int:
        return inputs * cells + (depth - 1) * cells * cells + cells * outputs

    weights = 0
    for n, obs, act, critic_in in inputs.values():
        heads = critics * mlp(critic_in, 1) + mlp(obs + hidden, act)
        weights += (1 if c.share_params else n) * heads
    return 5 * F32 * weights


def critic_input_bytes(cfg: RecipeConfig, env, rows: int) -> int:
    """Bytes of every agent's critic input for ``rows`` states (float32)."""
    inputs, _ = _critic_inputs(cfg, _sizes(env))
    return F32 * rows * sum(n * critic_in for n, _, _, critic_in in inputs.values())


def update_bytes(cfg: RecipeConfig, env) -> int:
    """About the bytes of one update's critic inputs: ``control.batch_size`` rows of every
    agent's critic input for the sampled states, their next states and the actor loss (3 copies,
    float32; TD3's twin critic reads the same ones). MADDPG's grows with N^2 per row: at
    N = 100 on simple_spread, 25 GiB per copy.

    Args:
        cfg (RecipeConfig): The recipe.
        env (EnvSizes | EnvBase): The environment, or its sizes (:func:`env_sizes`).
    """
    return 3 * critic_input_bytes(cfg, env, cfg.control.batch_size)


def _edges(cfg: RecipeConfig, agents: int) -> int:
    """Edges of one graph of the GN embedding: ``N k`` for ``knn``, ``N (N - 1)`` otherwise (a
    radius graph holds at most as many)."""
    e = cfg.control.embedding
    if e.graph == "knn":
        return agents * min(e.k, agents - 1)
    return agents * (agents - 1)


def graph_bytes(cfg: RecipeConfig, env, graphs: int, *, steps: int = 1) -> int:
    """About the bytes of the GN embedding's edge tensors for ``graphs`` graphs: per edge and
    message-passing step, the edge update's input ``[h_s, z_s, h_r, z_r, e]`` (``4 H`` numbers
    and the edge features), its hidden layer before and after the activation and the message
    (``H``); 0 without an embedding.

    Args:
        cfg (RecipeConfig): The recipe (``control.embedding``).
        env (EnvSizes | EnvBase): The environment, or its sizes (:func:`env_sizes`).
        graphs (int): Graphs in one pass (a batch of states, or of environments).
        steps (int, default 1): Message-passing steps whose edge tensors are held at once (all
            of them when gradients flow through the module).
    """
    if not algorithm_spec(cfg.control.algorithm).has_embedding:
        return 0
    e = cfg.control.embedding
    numbers = 5 * e.hidden_size + 2 * e.hidden_features + (EDGE_FEATURES if e.edge_features else 0)
    index = 0 if e.graph == "full" else 2 * I64  # the full graph's one index serves every graph
    return graphs * _edges(cfg, _sizes(env).agents) * (steps * numbers * F32 + index)


def _update_graphs(cfg: RecipeConfig, s: EnvSizes) -> int:
    """Graphs of one update's embedding passes: the sampled states and their next states, and for
    an embedding on actions the actor loss's ``N`` copies of every sampled graph (agent ``i``'s
    own action in copy ``i``)."""
    c = cfg.control
    graphs = 2 * c.batch_size
    if c.embedding.inputs == "node_state_action":
        graphs += s.agents * c.batch_size
    return graphs


def env_bytes(cfg: RecipeConfig, env, num_envs: int) -> int:
    """About the bytes of ``num_envs`` environments: per world the simulator's pairwise terms
    (the torch simulator's ``[A, A]`` and ``[A, L]`` buffers: differences, distances, forces)
    and a step's output (observations of every agent at ``t`` and ``t + 1``), and the ``[A, A]``
    tables all worlds share.

    Args:
        cfg (RecipeConfig): The recipe.
        env (EnvSizes | EnvBase): The environment, or its sizes (:func:`env_sizes`).
        num_envs (int): Environments stepped together.
    """
    s = _sizes(env)
    a, lm = s.agents, s.landmarks
    world = (5 * F32 + BOOL) * a * a + 5 * F32 * a * lm
    shared = (2 * F32 + I64 + 3 * BOOL) * a * a
    return num_envs * (world + transition_bytes(cfg, s)) + shared


def evaluation_bytes(cfg: RecipeConfig, env, episodes: int) -> int:
    """About the bytes of an evaluation of ``episodes`` episodes side by side: the environments,
    the rollout's ``env.max_steps`` steps of every episode, the GN embedding's graph of each
    and the critics' inputs of one step (their Q against the return).

    Args:
        cfg (RecipeConfig): The recipe.
        env (EnvSizes | EnvBase): The environment, or its sizes (:func:`env_sizes`).
        episodes (int): Episodes run side by side (at most :data:`EVAL_CHUNK`).
    """
    s = _sizes(env)
    rollout = episodes * cfg.env.max_steps * transition_bytes(cfg, s)
    passes = graph_bytes(cfg, s, episodes) + critic_input_bytes(cfg, s, episodes)
    return env_bytes(cfg, s, episodes) + rollout + passes


def available_memory(device: str) -> int | None:
    """Bytes of memory available now on ``device`` (``None`` where it cannot be read: a CUDA
    device that is not there is refused by name where the run sets its device up)."""
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            return None
        try:
            return torch.cuda.mem_get_info(torch.device(device))[0]
        except (RuntimeError, ValueError, AssertionError):  # e.g. cuda:7 on a machine with one
            return None
    try:
        with open("/proc/meminfo") as f:
            info = dict(line.split(":", 1) for line in f)
        return int(info["MemAvailable"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        try:
            return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return None


@dataclass(frozen=True)
class MemoryPart:
    """One part of an estimate, for the refusal's message.

    Attributes:
        what (str): What holds it, e.g. ``"the replay buffer"``.
        bytes (int): Its size.
        detail (str): What it is made of, e.g. ``"200000 transitions of 1.2 KiB"``.
        settings (tuple[str, ...]): The settings that lower it, the first the one to name.
    """

    what: str
    bytes: int
    detail: str
    settings: tuple[str, ...]


UNITS = ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB")


def _readable(size: int) -> str:
    """``size`` bytes in the largest unit of :data:`UNITS` it holds once (``"1.5 GiB"``)."""
    unit = min(max(int(size).bit_length() - 1, 0) // 10, len(UNITS) - 1)
    return f"{size / 2 ** (10 * unit):.1f} {UNITS[unit]}"


def refuse_if_too_big(what: str, parts: Iterable[MemoryPart], device: str) -> int:
    """The sum of ``parts``, refused where it exceeds the memory available on ``device``.

    Args:
        what (str): What needs it, for the message (``"training"``).
        parts (Iterable[MemoryPart]): The estimate's parts.
        device (str): Where it is allocated.

    Returns:
        int: The estimate in bytes.

    Raises:
        ResourceError: One line: the setting of the largest part, the estimate and its parts,
            the memory available and the settings to lower (of the parts of 1 % of the
            estimate or more, the largest first).
    """
    parts = [p for p in parts if p.bytes > 0]
    need, have = sum(p.bytes for p in parts), available_memory(device)
    if have is None or need <= have:
        return need
    parts.sort(key=lambda p: p.bytes, reverse=True)
    large = [p for p in parts if p.bytes * 100 >= need]  # the settings that matter
    settings = list(dict.fromkeys(s for p in large for s in p.settings))
    listed = "; ".join(f"{p.what} {_readable(p.bytes)}: {p.detail}" for p in parts)
    lower = ", ".join(settings[:-1]) + f" or {settings[-1]}" if len(settings) > 1 else settings[0]
    raise ResourceError(
        f"{parts[0].settings[0]}: {what} needs about {_readable(need)} ({listed}) and {device} has "
        f"{_readable(have)} available; lower {lower}"
    )


def _agents(s: EnvSizes) -> str:
    obs = "/".join(str(obs) for _, obs, _ in s.groups.values())
    return f"{s.agents} agents observing {obs} numbers each"


def _env_part(cfg: RecipeConfig, s: EnvSizes, num_envs: int) -> MemoryPart:
    return MemoryPart(
        "the environments",
        env_bytes(cfg, s, num_envs),
        f"{num_envs} of {_agents(s)}",
        ("env.num_agents", "env.num_envs"),
    )


def training_parts(cfg: RecipeConfig, env=None) -> list[MemoryPart]:
    """The parts of a training run's memory (see the module's docstring).

    Args:
        cfg (RecipeConfig): The recipe.
        env (EnvSizes | EnvBase | None): The training environment or its sizes; ``None``: from
            the recipe (:func:`env_sizes`), nothing built.
    """
    s = env_sizes(cfg) if env is None else _sizes(env)
    c, n = cfg.control, s.agents
    row = transition_bytes(cfg, s)
    graphs = _update_graphs(cfg, s)
    trained = c.embedding.mode != "frozen"  # the backward pass keeps every step's edges
    steps = c.embedding.num_steps if trained else 1
    episodes = min(max(c.eval.episodes, c.eval.final_episodes), EVAL_CHUNK)
    eval_setting = (
        "control.eval.final_episodes"
        if c.eval.final_episodes > c.eval.episodes
        else "control.eval.episodes"
    )
    return [
        MemoryPart(
            "the replay buffer",
            c.replay.size * row,
            f"{c.replay.size} transitions of {_readable(row)} with {n} agents",
            ("control.replay.size", "env.num_agents"),
        ),
        MemoryPart(
            "the networks",
            network_bytes(cfg, s),
            "actors and critics with their targets, gradients and Adam moments",
            ("control.network.num_cells", "env.num_agents"),
        ),
        _env_part(cfg, s, cfg.env.num_envs),
        MemoryPart(
            "the collected batch",
            c.frames_per_batch * row,
            f"{c.frames_per_batch} frames",
            ("control.frames_per_batch", "env.num_agents"),
        ),
        MemoryPart(
            "one update's critic inputs",
            update_bytes(cfg, s),
            f"3 x {c.batch_size} rows",
            ("control.batch_size", "env.num_agents"),
        ),
        MemoryPart(
            "one update's GN graph edges",
            graph_bytes(cfg, s, graphs, steps=steps),
            f"{graphs} graphs of {_edges(cfg, n)} edges ({c.embedding.graph})",
            ("control.batch_size", "control.embedding.graph", "env.num_agents"),
        ),
        MemoryPart(
            "the evaluation",
            evaluation_bytes(cfg, s, episodes),
            f"{episodes} episodes at a time",
            (eval_setting, "env.num_agents"),
        ),
    ]


def check_memory(cfg: RecipeConfig, env=None) -> int:
    """Refuse a training run that cannot fit in the memory available: replay buffer, networks,
    environments, one update, the evaluation (:func:`training_parts`); returns the estimate in
    bytes. Without ``env`` nothing is built: ``marl-gn train`` calls it before the run folder
    is made.

    Args:
        cfg (RecipeConfig): The recipe.
        env (EnvSizes | EnvBase | None): The training environment or its sizes; ``None``: from
            the recipe (:func:`env_sizes`).

    Raises:
        ResourceError: The estimate exceeds the memory available on ``cfg.device``; the
            message gives its parts and the settings to lower.
    """
    return refuse_if_too_big("training", training_parts(cfg, env), cfg.device)


def check_evaluation_memory(
    cfg: RecipeConfig,
    *,
    num_agents: int | None = None,
    episodes: int | None = None,
    networks: bool = False,
    settings: Mapping[str, str] | None = None,
) -> int:
    """Refuse an evaluation that cannot fit: :data:`EVAL_CHUNK` of its episodes at most side by
    side (:func:`evaluation_bytes`), and with ``networks`` the learner it loads.

    Args:
        cfg (RecipeConfig): The recipe.
        num_agents (int | None): Evaluate at another ``N`` than ``env.num_agents``.
        episodes (int | None): Episodes; default ``control.eval.episodes``.
        networks (bool, default False): Count the networks too (``marl-gn evaluate`` loads them).
        settings (Mapping[str, str] | None): How the message names ``episodes`` and
            ``num_agents`` (``{"episodes": "--episodes", "num_agents": "--num-agents"}``);
            default the recipe's keys.

    Returns:
        int: The estimate in bytes.

    Raises:
        ResourceError: The estimate exceeds the memory available on ``cfg.device``.
    """
    names = {"episodes": "control.eval.episodes", "num_agents": "env.num_agents"}
    names.update(settings or {})
    s = env_sizes(cfg, num_agents)
    chunk = min(episodes or cfg.control.eval.episodes, EVAL_CHUNK)
    parts = [
        MemoryPart(
            "the evaluation",
            evaluation_bytes(cfg, s, chunk),
            f"{chunk} episodes at a time of {_agents(s)}",
            (names["num_agents"], names["episodes"]),
        )
    ]
    if networks:
        parts.append(
            MemoryPart(
                "the networks",
                network_bytes(cfg, s),
                "actors and critics",
                (names["num_agents"],),
            )
        )
    return refuse_if_too_big("evaluation", parts, cfg.device)


def check_env_memory(cfg: RecipeConfig, num_envs: int, num_agents: int | None = None) -> int:
    """Refuse environments that cannot fit (:func:`env_bytes`), before they are built.

    Args:
        cfg (RecipeConfig): The recipe.
        num_envs (int): Environments.
        num_agents (int | None): Overrides ``env.num_agents``.

    Raises:
        ResourceError: Their estimate exceeds the memory available on ``cfg.device``.
    """
    part = _env_part(cfg, env_sizes(cfg, num_agents), num_envs)
    return refuse_if_too_big("building the environments", [part], cfg.device)
