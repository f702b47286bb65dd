"""The world of each MPE task as mpe2's ``Scenario.make_world`` fixes it: :class:`WorldSpec`.

:func:`world_spec` gives, for a task and a size, the entities' sizes, ``accel``, ``max_speed`` and
which of them move, collide or speak, and the task's arguments (:data:`TASK_KWARGS`, with
simple_spread's world size of the torch backend, :func:`spread_world_scale`). The batched state and
physics of such worlds live in :mod:`marl_gn.envs.torch_sim`.

Example:
    >>> spec = world_spec("simple_spread", 3)
    >>> spec.num_agents, spec.num_landmarks, spec.world_scale
    (3, 3, 1.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from marl_gn.envs.tasks import check_task_kwargs

# mpe2 World defaults (core.py) and SimpleEnv._set_action's sensitivity when accel is unset.
DT, DAMPING, CONTACT_FORCE, CONTACT_MARGIN, SENSITIVITY = 0.1, 0.25, 100.0, 1e-3, 5.0
MOVE_DIM = 5  # [no-op, left, right, down, up]


@dataclass(frozen=True)
class WorldSpec:
    """The fixed properties of one task's world, agents in mpe2's order.

    Args:
        task (str): Task name.
        groups (tuple[tuple[str, int], ...]): ``(group, number of agents)`` in simulator order.
        agent_size (tuple[float, ...]): Agent radii.
        accel (tuple[float, ...]): Action sensitivity per agent.
        max_speed (tuple[float, ...]): Speed limit per agent (``inf``: none).
        movable (tuple[bool, ...]): Agents that move (the speaker does not).
        silent (tuple[bool, ...]): Agents without a communication action.
        agent_collide (tuple[bool, ...]): Agents that take part in contact forces.
        adversary (tuple[bool, ...]): Adversaries (simple_tag, simple_adversary, simple_push).
        landmark_size (tuple[float, ...]): Landmark radii.
        landmark_collide (tuple[bool, ...]): Landmarks that take part in contact forces.
        landmark_range (float): Landmarks start uniform in ``[-range, range]^2`` (agents in
            ``[-1, 1]^2``), before ``world_scale``.
        world_scale (float): Starts are drawn in a world this many times wider: agents in
            ``[-s, s]^2``, landmarks in ``[-s range, s range]^2`` (simple_spread's ``world_scale``
            and ``constant_density``); 1: mpe2's world.
        dim_c (int): Communication channels.
        num_goals (int): The goal landmark is drawn uniform in ``[0, num_goals)``; 0: no goal.
        local_ratio (float | None): simple_spread's weight of the local reward; ``None``: none.
        credit (str): simple_spread's global part of each agent's reward: ``"shared"`` (mpe2's:
            minus the sum over landmarks of the nearest agent's distance, the same for every
            agent) or ``"difference"`` (agent ``i``'s difference reward, that sum with agent
            ``i`` removed minus it with ``i``: :func:`~marl_gn.envs.torch_scenarios.reward`).
        coverage (str): simple_spread's coverage term over the landmarks: ``"sum"`` (mpe2's)
            or ``"mean"`` (the sum over the number of landmarks, a scale that does not grow
            with N).
        terminate_on_success (bool): End an episode when the task's success test holds.
    """

    task: str
    groups: tuple[tuple[str, int], ...]
    agent_size: tuple[float, ...]
    accel: tuple[float, ...]
    max_speed: tuple[float, ...]
    movable: tuple[bool, ...]
    silent: tuple[bool, ...]
    agent_collide: tuple[bool, ...]
    adversary: tuple[bool, ...]
    landmark_size: tuple[float, ...]
    landmark_collide: tuple[bool, ...]
    landmark_range: float = 1.0
    world_scale: float = 1.0
    dim_c: int = 2
    num_goals: int = 0
    local_ratio: float | None = None
    credit: str = "shared"
    coverage: str = "sum"
    terminate_on_success: bool = False

    @property
    def num_agents(self) -> int:
        """Number of agents, all groups."""
        return len(self.agent_size)

    @property
    def num_landmarks(self) -> int:
        """Number of landmarks."""
        return len(self.landmark_size)

    def group_slices(self) -> dict[str, slice]:
        """Group name to its slice of the agent axis."""
        out, start = {}, 0
        for g, n in self.groups:
            out[g] = slice(start, start + n)
            start += n
        return out

    def action_dim(self, group: str) -> int:
        """Size of one agent's continuous action in ``group`` (mpe2's ``Box(0, 1, (dim,))``)."""
        i = self.group_slices()[group].start
        return (MOVE_DIM if self.movable[i] else 0) + (0 if self.silent[i] else self.dim_c)


# The arguments the torch backend takes, per task, with their defaults: mpe2's that it implements
# and its own (TORCH_ONLY_KWARGS: simple_spread's world size, credit and coverage).
TASK_KWARGS = {
    "simple_spread": {
        "local_ratio": 0.5,
        "terminate_on_success": False,
        "world_scale": 1.0,
        "constant_density": False,
        "credit": "shared",
        "coverage": "sum",
    },
    "simple_speaker_listener": {},
    "simple_tag": {"num_good": 1, "num_obstacles": 2, "terminate_on_success": False},
    "simple_adversary": {},
    "simple_push": {},
}
_RESERVED = ("continuous_actions", "max_cycles", "render_mode")
INF = float("inf")
CREDITS = ("shared", "difference")
"""simple_spread's ``credit`` values: how the global part of each agent's reward is formed."""
COVERAGES = ("sum", "mean")
"""simple_spread's ``coverage`` values: the landmarks' distances summed (mpe2) or averaged."""
DENSITY_REFERENCE_N = 3  # constant_density keeps the density of mpe2's simple_spread at this N


@dataclass(frozen=True)
class Role:
    """The agent properties of one group (mpe2's ``Agent`` attributes that matter here)."""

    size: float
    accel: float = SENSITIVITY
    max_speed: float = INF
    movable: bool = True
    silent: bool = True
    collide: bool = True
    adversary: bool = False


def _spec(task: str, roles: list[tuple[str, int, Role]], landmarks: tuple, **kw) -> WorldSpec:
    """A :class:`WorldSpec` from ``(group, count, role)`` rows and ``(count, size, collide)``."""
    per_agent = [r for _, n, r in roles for _ in range(n)]
    fields = ("size", "accel", "max_speed", "movable", "silent", "collide", "adversary")
    names = ("agent_size", "accel", "max_speed", "movable", "silent", "agent_collide", "adversary")
    n_lm, size, collide = landmarks
    return WorldSpec(
        task,
        tuple((g, n) for g, n, _ in roles),
        **{k: tuple(getattr(r, f) for r in per_agent) for k, f in zip(names, fields, strict=True)},
        landmark_size=(size,) * n_lm,
        landmark_collide=(collide,) * n_lm,
        **kw,
    )


def _check_int(kw: dict, name: str, low: int) -> int:
    value = kw[name]
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"task_kwargs: {name} must be an integer >= {low}, got {value!r}")
    return value


def spread_world_scale(num_agents: int, task_kwargs: dict) -> float:
    """simple_spread's world scale ``s`` from its ``world_scale`` or ``constant_density`` argument.

    ``constant_density=True`` gives ``s = sqrt(N / 3)``: ``N`` agents and ``N`` landmarks on
    ``(2 s)^2 = 4 N / 3``, the density of mpe2's world at ``N = 3`` whatever ``N``.

    Args:
        num_agents (int): ``N``.
        task_kwargs (dict): The arguments given (neither: ``s = 1``, mpe2's world).

    Returns:
        float: ``s``; starts are drawn in ``[-s, s]^2``.

    Raises:
        ValueError: Both arguments given, ``world_scale`` not a finite number > 0, or
            ``constant_density`` not a bool.

    Example:
        >>> spread_world_scale(12, {"constant_density": True})
        2.0
        >>> spread_world_scale(12, {"world_scale": 1.5})
        1.5
    """
    scale = task_kwargs.get("world_scale", 1.0)
    dense = task_kwargs.get("constant_density", False)
    if not isinstance(dense, bool):
        raise ValueError(f"task_kwargs: constant_density must be true or false, got {dense!r}")
    if dense and "world_scale" in task_kwargs:
        raise ValueError(
            "task_kwargs: give world_scale or constant_density, not both "
            "(constant_density sets world_scale = sqrt(N / 3))"
        )
    if dense:
        return math.sqrt(num_agents / DENSITY_REFERENCE_N)
    if isinstance(scale, bool) or not isinstance(scale, int | float) or not 0 < scale < INF:
        raise ValueError(f"task_kwargs: world_scale must be a number > 0, got {scale!r}")
    return float(scale)


def world_spec(task: str, size: int | None, **task_kwargs) -> WorldSpec:
    """The world of ``task`` as mpe2's ``make_world`` builds it.

    Args:
        task (str): Task name.
        size (int | None): mpe2's size argument (``N``, ``num_adversaries``); ``None``: default.
        **task_kwargs: The mpe2 arguments of :data:`TASK_KWARGS` (e.g. ``local_ratio``).

    Returns:
        WorldSpec: The world.

    Raises:
        ValueError: An argument this backend does not implement, or a value mpe2 refuses.
    """
    accepted = TASK_KWARGS[task]
    check_task_kwargs(
        task_kwargs,
        _RESERVED,
        accepted,
        owner=f"the torch backend's {task}",
        hint="; mpe2's other options run on backend='pettingzoo'",
    )
    kw = {**accepted, **task_kwargs}
    end = {"terminate_on_success": bool(kw.get("terminate_on_success", False))}
    if task == "simple_spread":
        n, lr = 3 if size is None else size, kw["local_ratio"]
        if isinstance(lr, bool) or not isinstance(lr, int | float) or not 0.0 <= lr <= 1.0:
            raise ValueError(f"task_kwargs: local_ratio must be in [0, 1], got {lr!r}")
        if kw["credit"] not in CREDITS:
            raise ValueError(f"task_kwargs: credit must be one of {CREDITS}, got {kw['credit']!r}")
        if kw["coverage"] not in COVERAGES:
            raise ValueError(
                f"task_kwargs: coverage must be one of {COVERAGES}, got {kw['coverage']!r}"
            )
        if kw["credit"] == "difference" and n < 2:
            raise ValueError("task_kwargs: credit='difference' needs at least 2 agents")
        roles = [("agents", n, Role(0.15))]
        scale = spread_world_scale(n, task_kwargs)
        return _spec(
            task,
            roles,
            (n, 0.05, False),
            local_ratio=float(lr),
            world_scale=scale,
            credit=kw["credit"],
            coverage=kw["coverage"],
            **end,
        )
    if task == "simple_speaker_listener":
        roles = [
            ("speaker", 1, Role(0.075, movable=False, silent=False, collide=False)),
            ("listener", 1, Role(0.075, collide=False)),
        ]
        return _spec(task, roles, (3, 0.04, False), dim_c=3, num_goals=3)
    if task == "simple_tag":
        adv = 3 if size is None else size
        good, obstacles = _check_int(kw, "num_good", 1), _check_int(kw, "num_obstacles", 0)
        roles = [
            ("adversaries", adv, Role(0.075, accel=3.0, max_speed=1.0, adversary=True)),
            ("agents", good, Role(0.05, accel=4.0, max_speed=1.3)),
        ]
        return _spec(task, roles, (obstacles, 0.2, True), landmark_range=0.9, **end)
    if task == "simple_adversary":
        n = 2 if size is None else size
        roles = [
            ("adversaries", 1, Role(0.15, collide=False, adversary=True)),
            ("agents", n, Role(0.15, collide=False)),
        ]
        return _spec(task, roles, (n, 0.08, False), num_goals=n)
    if task == "simple_push":
        roles = [("adversaries", 1, Role(0.05, adversary=True)), ("agents", 1, Role(0.05))]
        return _spec(task, roles, (2, 0.05, False), num_goals=2)
    raise ValueError(f"task: unknown MPE task {task!r}")
