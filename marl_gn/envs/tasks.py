"""The MPE task registry: names, groups and size arguments per backend.

Each task is a :class:`TaskSpec`. ``num_agents`` is the task's one size knob and is translated into
the size argument of each simulator (``N`` for mpe2, ``n_agents`` for VMAS, ...).

Example:
    >>> from marl_gn.envs.tasks import get_task
    >>> spec = get_task("simple_spread")
    >>> spec.groups
    (('agents', 'agent'),)
    >>> spec.size_kwargs(10, "pettingzoo")
    {'N': 10}
    >>> spec.size_kwargs(10, "vmas")
    {'n_agents': 10}
    >>> spec.size_kwargs(10, "torch")  # the torch backend takes mpe2's arguments
    {'N': 10}
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterable
from dataclasses import dataclass

from marl_gn import keys

BACKENDS = ("pettingzoo", "vmas", "torch")
# task_kwargs that are the torch backend's own options, not mpe2's, with the task that takes them.
TORCH_ONLY_KWARGS = {
    "world_scale": "simple_spread",
    "constant_density": "simple_spread",
    "credit": "simple_spread",
    "coverage": "simple_spread",
}
TRAINING_ONLY_KWARGS = {"credit": "shared", "coverage": "sum"}
"""task_kwargs that shape the reward agents learn from, not the task they are scored on, with the
value of the task's own reward: the evaluator (:class:`marl_gn.control.Evaluator`) sets each to
that value, so that scores and the scripted references stay on the task's reward."""


@dataclass(frozen=True)
class TaskSpec:
    """One MPE task.

    Args:
        name (str): Task name, as passed to :func:`~marl_gn.envs.make_env`.
        mpe2_module (str): Module of ``mpe2`` holding ``raw_env``.
        vmas_scenario (str): VMAS scenario name.
        groups (tuple[tuple[str, str], ...]): ``(group, agent-name prefix)`` in simulator order;
            every agent whose name starts with ``prefix + "_"`` belongs to ``group``.
        default_num_agents (int | None): Value of ``num_agents`` when it is ``None``; ``None`` for
            tasks with a fixed number of agents.
        size_arg (dict[str, Callable[[int], dict]]): Per backend, ``num_agents`` to simulator
            keyword arguments.
        metrics (tuple[str, ...]): Names of the task metrics (``marl_gn.envs.metrics``).
        description (str): One line for the docs.
    """

    name: str
    mpe2_module: str
    vmas_scenario: str
    groups: tuple[tuple[str, str], ...]
    default_num_agents: int | None
    size_arg: dict[str, Callable[[int], dict]]
    metrics: tuple[str, ...]
    description: str

    def size_kwargs(self, num_agents: int | None, backend: str) -> dict:
        """Simulator keyword arguments for ``num_agents``.

        Args:
            num_agents (int | None): Requested size; ``None`` for the task default.
            backend (str): One of :data:`BACKENDS`.

        Returns:
            dict: Keyword arguments for the simulator's constructor.

        Raises:
            ValueError: ``num_agents`` is below 1, or given for a task whose size is fixed.
        """
        if num_agents is None:
            num_agents = self.default_num_agents
            if num_agents is None:
                return {}
        if isinstance(num_agents, bool) or not isinstance(num_agents, int) or num_agents < 1:
            raise ValueError(f"num_agents must be an integer >= 1, got {num_agents!r}")
        if self.default_num_agents is None:
            raise ValueError(
                f"num_agents: task {self.name!r} has a fixed number of agents; pass None"
            )
        return self.size_arg[backend](num_agents)


TASKS: dict[str, TaskSpec] = {
    spec.name: spec
    for spec in (
        TaskSpec(
            name="simple_spread",
            mpe2_module="simple_spread_v3",
            vmas_scenario="simple_spread",
            groups=((keys.AGENTS, "agent"),),
            default_num_agents=3,
            size_arg={
                "pettingzoo": lambda n: {"N": n},
                "vmas": lambda n: {"n_agents": n},
                "torch": lambda n: {"N": n},
            },
            metrics=("collisions", "min_dist_sum", "landmarks_covered"),
            description="Cooperative Navigation: N agents cover N landmarks (num_agents = N).",
        ),
        TaskSpec(
            name="simple_speaker_listener",
            mpe2_module="simple_speaker_listener_v4",
            vmas_scenario="simple_speaker_listener",
            groups=((keys.SPEAKER, "speaker"), (keys.LISTENER, "listener")),
            default_num_agents=None,
            size_arg={},
            metrics=("goal_dist",),
            description="Cooperative Communication: a static speaker guides a listener.",
        ),
        TaskSpec(
            name="simple_tag",
            mpe2_module="simple_tag_v3",
            vmas_scenario="simple_tag",
            groups=((keys.ADVERSARIES, "adversary"), (keys.AGENTS, "agent")),
            default_num_agents=3,
            size_arg={
                "pettingzoo": lambda n: {"num_adversaries": n},
                "vmas": lambda n: {"num_adversaries": n},
                "torch": lambda n: {"num_adversaries": n},
            },
            metrics=("catches",),
            description="Predator-Prey: num_agents predators chase one faster prey.",
        ),
        TaskSpec(
            name="simple_adversary",
            mpe2_module="simple_adversary_v3",
            vmas_scenario="simple_adversary",
            groups=((keys.ADVERSARIES, "adversary"), (keys.AGENTS, "agent")),
            default_num_agents=2,
            size_arg={
                "pettingzoo": lambda n: {"N": n},
                "vmas": lambda n: {"n_agents": n + 1, "n_adversaries": 1},
                "torch": lambda n: {"N": n},
            },
            metrics=("good_goal_dist", "adversary_goal_dist"),
            description="Physical Deception: num_agents good agents and one adversary.",
        ),
        TaskSpec(
            name="simple_push",
            mpe2_module="simple_push_v3",
            vmas_scenario="simple_push",
            groups=((keys.ADVERSARIES, "adversary"), (keys.AGENTS, "agent")),
            default_num_agents=None,
            size_arg={},
            metrics=("agent_goal_dist", "adversary_goal_dist"),
            description="Keep-away: an adversary pushes the agent away from its goal.",
        ),
    )
}


def get_task(task: str) -> TaskSpec:
    """Look a task up by name.

    Args:
        task (str): One of :data:`TASKS`.

    Returns:
        TaskSpec: The task.

    Raises:
        ValueError: Unknown task; the message lists the known ones.
    """
    if task not in TASKS:
        raise ValueError(f"task: unknown MPE task {task!r}; choose one of {sorted(TASKS)}")
    return TASKS[task]


def check_task_kwargs(
    task_kwargs: Iterable[str],
    reserved: Collection[str],
    accepted: Collection[str] | None = None,
    *,
    owner: str = "the task",
    hint: str = "",
) -> None:
    """Refuse the ``task_kwargs`` that a backend's factory sets itself or that it does not take.

    A name of :data:`TORCH_ONLY_KWARGS` outside ``accepted`` (or with ``accepted`` None) is
    refused with a message that points to the torch backend.

    Args:
        task_kwargs (iterable of str): The argument names given.
        reserved (collection of str): Names the factory sets (``max_cycles``).
        accepted (collection of str, optional): The names the backend takes; None: any.
        owner (str): Who lacks an unknown name, for the message (``"mpe2 simple_spread_v3"``).
        hint (str): Appended to the unknown-name message.

    Raises:
        ValueError: A reserved or unknown name.

    Example:
        >>> check_task_kwargs(["local_ratio"], ["max_cycles"], {"local_ratio", "N"})
        >>> check_task_kwargs(["foo"], ["max_cycles"], {"N"}, owner="mpe2 simple_spread_v3")
        Traceback (most recent call last):
        ...
        ValueError: task_kwargs: mpe2 simple_spread_v3 has no argument 'foo' (accepted: ['N'])
        >>> check_task_kwargs(["world_scale"], [], owner="VMAS")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: task_kwargs: world_scale is an option of the torch backend's simple_spread ...
    """
    for name in task_kwargs:
        if name in reserved:
            raise ValueError(f"task_kwargs: {name!r} is set by make_env, do not pass it")
        if name in TORCH_ONLY_KWARGS and (accepted is None or name not in accepted):
            raise ValueError(
                f"task_kwargs: {name} is an option of the torch backend's "
                f"{TORCH_ONLY_KWARGS[name]} (backend='torch'); {owner} does not take it"
            )
        if accepted is not None and name not in accepted:
            known = sorted(set(accepted) - set(reserved))
            raise ValueError(
                f"task_kwargs: {owner} has no argument {name!r} (accepted: {known}){hint}"
            )


def group_indices(spec: TaskSpec, agent_names: list[str]) -> dict[str, list[int]]:
    """Split the simulator's agents into the task's groups.

    Args:
        spec (TaskSpec): The task.
        agent_names (list[str]): Agent names in simulator order.

    Returns:
        dict[str, list[int]]: Group name to the simulator indices of its agents, each group
        contiguous and in simulator order.
    """
    out = {
        group: [i for i, n in enumerate(agent_names) if n.startswith(prefix + "_")]
        for group, prefix in spec.groups
    }
    flat = [i for idx in out.values() for i in idx]
    if flat != list(range(len(agent_names))):
        raise RuntimeError(f"agents {agent_names} do not split into the groups of {spec.name}")
    return out
