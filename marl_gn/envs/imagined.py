"""A task's own observation, reward and termination code applied to given node states.

Model-based value expansion (:mod:`marl_gn.control.expansion`) rolls policies forward on node
states that a learnt model predicts; only the agents' dynamics are learnt. What the agents would
observe and be rewarded with in those states is the task's own tensor code
(:mod:`marl_gn.envs.torch_scenarios`), run on a :class:`~marl_gn.envs.torch_sim.TorchWorld` into
which the predicted node states and the episode's landmarks are loaded. :class:`ImaginedWorld`
does that for a batch of worlds, and is also the exact dynamics (the torch simulator's step),
the oracle model of value expansion.

Only the tasks whose observations and rewards follow from the agents' node states
``[vx, vy, x, y]`` and the landmark positions alone qualify (:data:`IMAGINED_TASKS`): in
simple_spread and simple_tag every agent is silent and there is no goal landmark. The semantics
are mpe2's, so transitions of the ``pettingzoo`` and ``torch`` backends both fit; VMAS has its own.

Example:
    >>> import torch
    >>> from marl_gn.envs import make_env
    >>> env = make_env("simple_spread", num_agents=3, backend="torch", num_envs=2, seed=0)
    >>> td = env.reset()
    >>> world = ImaginedWorld("simple_spread", num_agents=3)
    >>> obs, reward, terminated = world.outputs(td["agents", "node_state"], td["landmark_pos"])
    >>> torch.allclose(obs["agents"], td["agents", "observation"], atol=1e-6)
    True
    >>> reward["agents"].shape, terminated.shape
    (torch.Size([2, 3, 1]), torch.Size([2]))
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import Tensor

from marl_gn import keys
from marl_gn.envs.tasks import get_task
from marl_gn.envs.torch_scenarios import observe, reward, terminal
from marl_gn.envs.torch_sim import TorchWorld, world_controls, world_spec

IMAGINED_TASKS = ("simple_spread", "simple_tag")
"""Tasks whose observations and rewards are functions of node states and landmarks alone."""


class ImaginedWorld:
    """The observations, rewards and episode ends of ``task`` on given node states.

    Args:
        task (str): A task of :data:`IMAGINED_TASKS`.
        num_agents (int | None, default None): Task size, as :func:`marl_gn.envs.make_env`.
        task_kwargs (Mapping | None): The task's arguments (``env.task_kwargs``: the torch
            backend's, e.g. ``local_ratio``, ``world_scale``).
        device (str | torch.device, default "cpu"): Where the worlds are computed.
        dtype (torch.dtype, default torch.float64): Precision of the world (the torch backend's
            default); outputs are float32.

    Attributes:
        groups (dict[str, slice]): Each group's slice of the agent axis (simulator order).

    Raises:
        ValueError: A task outside :data:`IMAGINED_TASKS`, or arguments the torch backend
            refuses.

    Shapes:
        - node_state: ``[B, A, 4]`` (every agent, simulator order); landmark_pos: ``[B, L, 2]``
        - observations ``[B, N_g, obs]`` and rewards ``[B, N_g, 1]`` per group; terminated
          ``[B]``
    """

    def __init__(
        self,
        task: str,
        num_agents: int | None = None,
        *,
        task_kwargs: Mapping[str, Any] | None = None,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float64,
    ) -> None:
        if task not in IMAGINED_TASKS:
            raise ValueError(
                f"task {task!r}: imagined steps need observations and rewards that follow from "
                f"node states and landmarks alone ({', '.join(IMAGINED_TASKS)})"
            )
        size = next(iter(get_task(task).size_kwargs(num_agents, "torch").values()), None)
        self.spec = world_spec(task, size, **dict(task_kwargs or {}))
        self.groups = self.spec.group_slices()
        self.device, self.dtype = torch.device(device), dtype
        self._worlds: dict[int, TorchWorld] = {}

    def load(self, node_state: Tensor, landmark_pos: Tensor) -> TorchWorld:
        """A world of the batch's size holding these states (zero communication, no goal)."""
        b = node_state.shape[0]
        world = self._worlds.get(b)
        if world is None:
            world = self._worlds[b] = TorchWorld(self.spec, b, self.device, self.dtype)
        world.load(
            vel=node_state[..., keys.VEL_SLICE],
            pos=node_state[..., keys.POS_SLICE],
            landmark_pos=landmark_pos,
        )
        return world

    def outputs(
        self, node_state: Tensor, landmark_pos: Tensor
    ) -> tuple[dict[str, Tensor], dict[str, Tensor], Tensor]:
        """Observations and rewards per group and ``terminated`` of the worlds in these states.

        The reward is the one the environment gives for the step that ended in this state
        (mpe2's rewards depend on the state after the step alone).
        """
        world = self.load(node_state, landmark_pos)
        obs = {g: o.float() for g, o in observe(world).items()}
        r = reward(world).float().unsqueeze(-1)
        rewards = {g: r[:, sl] for g, sl in self.groups.items()}
        return obs, rewards, terminal(world)

    def step(self, node_state: Tensor, landmark_pos: Tensor, actions: Mapping[str, Tensor]):
        """The torch simulator's step from these states: the exact next node states ``[B, A,
        4]`` (float32), for actions ``[B, N_g, act]`` per group (clipped to the action box)."""
        world = self.load(node_state, landmark_pos)
        world.step(*world_controls(world, actions))
        return torch.cat([world.vel, world.pos], dim=-1).float()
