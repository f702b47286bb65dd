"""Torch backend: mpe2's five tasks as one batched torch simulator, on CPU or CUDA.

The semantics are mpe2's (``pettingzoo`` backend) exactly: the same world constants, actions,
physics, observations, rewards and episode ends (:mod:`marl_gn.envs.torch_sim`,
:mod:`marl_gn.envs.torch_scenarios`), with every environment of the batch stepped at once as
``[num_envs, A, ...]`` tensors. The parity tests load mpe2's worlds into it (:meth:`set_state`)
and check observations, rewards, done flags and node states against mpe2 at every step of whole
episodes (max abs difference 1e-5 in float32). Only the random draws differ: start states have
mpe2's distributions but come from per-environment counter-based streams
(:mod:`marl_gn.envs.torch_random`), seeded as the mpe2 backend seeds its sub-environments
(environment ``i`` from ``seed + i``), and the same on every device.

Example:
    >>> from marl_gn.envs.torch_env import TorchMPEEnv
    >>> env = TorchMPEEnv("simple_spread", num_agents=3, num_envs=2, seed=0)
    >>> td = env.rollout(3)
    >>> td["agents", "observation"].shape, td["next", "agents", "reward"].shape
    (torch.Size([2, 3, 3, 18]), torch.Size([2, 3, 3, 1]))
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from torch import Tensor

from marl_gn.envs.base import MPEEnvBase
from marl_gn.envs.render import draw_circles
from marl_gn.envs.tasks import get_task
from marl_gn.envs.torch_random import BatchRandom
from marl_gn.envs.torch_scenarios import colours, observe, reward, spread_metrics, terminal
from marl_gn.envs.torch_sim import TorchWorld, world_controls, world_spec

_DTYPES = {"float64": torch.float64, "float32": torch.float32}


class TorchMPEEnv(MPEEnvBase):
    """mpe2 task simulated in torch, ``num_envs`` worlds at once.

    Args:
        task (str): Task name (``marl_gn.envs.tasks.TASKS``).
        num_agents (int | None, default None): Task size; ``None`` for the task default.
        num_envs (int, default 1): Number of worlds stepped together.
        max_steps (int, default 25): Episode length (mpe2's ``max_cycles``).
        seed (int | None, default None): Environment ``i`` draws its starts from ``seed + i``
            (from the next reset on); ``None``: a random seed.
        device (str | torch.device, default "cpu"): Where the worlds live and are stepped.
        dtype (str | torch.dtype, default "float64"): Precision of the simulation (outputs are
            float32 either way). float64 is mpe2's: the contact forces amplify rounding errors
            about a thousandfold over a 25-step episode in crowded worlds (simple_spread N = 10),
            so only float64 follows mpe2's trajectories to float32 precision; ``"float32"`` is
            faster and simulates the same task, but its trajectories drift from mpe2's by up to
            about 1e-3 where agents stay in contact.
        **task_kwargs: The mpe2 arguments this backend implements
            (``marl_gn.envs.torch_sim.TASK_KWARGS``: ``local_ratio`` and
            ``terminate_on_success`` for simple_spread; ``num_good``, ``num_obstacles`` and
            ``terminate_on_success`` for simple_tag), and simple_spread's own ``world_scale``
            (float, default 1.0: mpe2's world; starts drawn in ``[-s, s]^2``) or
            ``constant_density`` (bool, default False; True: ``s = sqrt(N / 3)``, the density
            of mpe2's ``N = 3`` world at every ``N``; ``world.spec.world_scale`` holds ``s``)
            and ``credit`` (``"shared"``, default: mpe2's reward; ``"difference"``: each agent's
            difference reward, :func:`~marl_gn.envs.torch_scenarios.reward`).

    Attributes:
        world (TorchWorld): The simulator state.

    Raises:
        ValueError: A ``task_kwargs`` entry this backend does not implement, or a bad value
            (``local_ratio`` outside [0, 1], ``num_good < 1``, ``world_scale <= 0``, both
            ``world_scale`` and ``constant_density``, an unknown ``dtype``).

    Shapes:
        See :class:`~marl_gn.envs.base.MPEEnvBase`; the batch is ``[num_envs]``.
    """

    backend = "torch"

    def __init__(
        self,
        task: str,
        *,
        num_agents: int | None = None,
        num_envs: int = 1,
        max_steps: int = 25,
        seed: int | None = None,
        device: str | torch.device = "cpu",
        dtype: str | torch.dtype = "float64",
        **task_kwargs,
    ) -> None:
        spec = get_task(task)
        dtype = _DTYPES.get(dtype, dtype)
        if dtype not in _DTYPES.values():
            raise ValueError(
                f"dtype: the torch backend simulates in float64 or float32, not {dtype!r}"
            )
        size = next(iter(spec.size_kwargs(num_agents, "torch").values()), None)
        wspec = world_spec(task, size, **task_kwargs)
        self.world = TorchWorld(wspec, num_envs, device, dtype)
        self._random = BatchRandom(num_envs, self.world.device)
        self._random.seed(seed)
        self.world.reset(torch.ones(num_envs, dtype=torch.bool), BatchRandom(num_envs, device))
        slices = wspec.group_slices()
        obs = observe(self.world)
        groups = {g: list(range(sl.start, sl.stop)) for g, sl in slices.items()}
        bounds = {g: ([0.0] * wspec.action_dim(g), [1.0] * wspec.action_dim(g)) for g in groups}
        super().__init__(
            spec,
            groups=groups,
            obs_dims={g: o.shape[-1] for g, o in obs.items()},
            action_bounds=bounds,
            num_landmarks=wspec.num_landmarks,
            agent_size=wspec.agent_size,
            adversary=wspec.adversary,
            num_envs=num_envs,
            max_steps=max_steps,
            device=device,
        )
        self._steps = torch.zeros(num_envs, dtype=torch.long, device=self.world.device)

    def _set_seed(self, seed: int | None) -> None:
        self._random.seed(seed)

    def _sim_reset(self, mask: Tensor) -> None:
        mask = mask.to(self.world.device)
        self.world.reset(mask, self._random)
        self._steps = self._steps.masked_fill(mask, 0)

    def _sim_step(self, actions: dict[str, Tensor]) -> tuple[Tensor, Tensor, Tensor]:
        self.world.step(*world_controls(self.world, actions))
        self._steps = self._steps + 1
        trunc = self._steps >= self.max_steps
        return reward(self.world), ~trunc & terminal(self.world), trunc

    def _sim_read(self) -> tuple[dict, Tensor, Tensor, Tensor, Tensor]:
        w = self.world
        return {g: o.float() for g, o in observe(w).items()}, w.vel, w.pos, w.landmark_pos, w.goal

    def _sim_metrics(self, pos: Tensor, landmarks: Tensor, goal: Tensor) -> dict[str, Tensor]:
        if self.task.name == "simple_spread":  # the [B, N, N] terms the rewards computed
            return spread_metrics(self.world)
        return super()._sim_metrics(pos, landmarks, goal)

    def set_state(
        self,
        pos: Tensor,
        vel: Tensor,
        landmark_pos: Tensor,
        goal: Tensor | None = None,
        comm: Tensor | None = None,
    ) -> TensorDictBase:
        """Load world states (e.g. mpe2's) into every environment and restart their episodes.

        Args:
            pos (Tensor): Agent positions.
            vel (Tensor): Agent velocities.
            landmark_pos (Tensor): Landmark positions.
            goal (Tensor | None): Goal landmark index (tasks with a goal); ``None``: keep.
            comm (Tensor | None): Communication states; ``None``: zeros (as after a reset).

        Returns:
            TensorDictBase: The output a reset into these states gives.

        Shapes:
            - pos, vel: ``[B, A, 2]``; landmark_pos: ``[B, L, 2]``; goal: ``[B]``;
              comm: ``[B, A, dim_c]``
        """
        w = self.world
        state = {"pos": pos, "vel": vel, "landmark_pos": landmark_pos}
        state["comm"] = torch.zeros_like(w.comm) if comm is None else comm
        if goal is not None:
            state["goal"] = goal
        w.load(**state)
        self._steps = torch.zeros_like(self._steps)
        self._terminated = torch.zeros_like(self._terminated)
        self._truncated = torch.zeros_like(self._truncated)
        for g in self.group_map:
            self._episode_reward[g] = torch.zeros_like(self._episode_reward[g])
        return self._output(None)

    def render(self, env_index: int = 0) -> np.ndarray:
        """One RGB frame of environment ``env_index`` (NumPy renderer, no display needed).

        Args:
            env_index (int, default 0): Which environment of the batch.

        Returns:
            np.ndarray: ``uint8`` image ``[700, 700, 3]``.
        """
        w, s = self.world, self.world.spec
        pos = torch.cat([w.pos[env_index], w.landmark_pos[env_index]]).cpu().numpy()
        agent_colours, landmark_colours = colours(w, env_index)
        colour = torch.cat([agent_colours, landmark_colours]).numpy()
        return draw_circles(pos, np.asarray(s.agent_size + s.landmark_size), colour)
