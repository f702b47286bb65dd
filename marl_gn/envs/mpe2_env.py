"""PettingZoo backend: several mpe2 environments stepped inside one TorchRL environment.

The reference backend. Each sub-environment is an mpe2 ``raw_env`` (the simulator behind
``mpe2.<task>.parallel_env``); a step does exactly what mpe2's parallel API does when every agent
has acted (clip the actions to their box, ``_execute_world_step``, count the step, truncate at
``max_cycles``), so observations and rewards are identical to raw mpe2 for the same seed and
actions, without the per-agent AEC bookkeeping (and the observations it computes and throws away).
Results go into preallocated NumPy buffers, and one batched TensorDict comes out per step.

Example:
    >>> from marl_gn.envs.mpe2_env import MPE2Env
    >>> env = MPE2Env("simple_spread", num_agents=3, num_envs=2, seed=0)
    >>> td = env.rollout(3)
    >>> td["agents", "observation"].shape, td["next", "agents", "reward"].shape
    (torch.Size([2, 3, 3, 18]), torch.Size([2, 3, 3, 1]))
"""

from __future__ import annotations

import importlib
import inspect
import os

import numpy as np
import torch
from torch import Tensor

from marl_gn.compat import mpe2_world_step
from marl_gn.envs.base import MPEEnvBase
from marl_gn.envs.tasks import check_task_kwargs, get_task, group_indices

# mpe2 draws with pygame; rgb_array frames need no display, but pygame must not look for one.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

_RESERVED = ("continuous_actions", "max_cycles", "render_mode")


def make_mpe2_raw_env(task: str, num_agents: int | None, max_steps: int, **task_kwargs):
    """Build one mpe2 ``raw_env`` with continuous actions and ``rgb_array`` rendering.

    Args:
        task (str): Task name.
        num_agents (int | None): Task size (``marl_gn.envs.tasks``); ``None`` for the default.
        max_steps (int): Episode length (mpe2's ``max_cycles``).
        **task_kwargs: Other mpe2 arguments, e.g. ``local_ratio``.

    Returns:
        mpe2 ``raw_env``: The unwrapped simulator.

    Raises:
        ValueError: An argument mpe2 does not accept, or one this factory sets itself.
    """
    spec = get_task(task)
    module = importlib.import_module(f"mpe2.{spec.mpe2_module}")
    accepted = set(inspect.signature(module.raw_env.__init__).parameters) - {"self"}
    check_task_kwargs(task_kwargs, _RESERVED, accepted, owner=f"mpe2 {spec.mpe2_module}")
    kwargs = {**spec.size_kwargs(num_agents, "pettingzoo"), **task_kwargs}
    return module.raw_env(
        max_cycles=max_steps, continuous_actions=True, render_mode="rgb_array", **kwargs
    )


def _goal_index(world) -> int:
    """Index of the goal landmark of an mpe2 world, ``-1`` where the task has none."""
    first = world.agents[0]
    goal = getattr(first, "_goal_b", None) or getattr(first, "_goal_a", None)
    for i, landmark in enumerate(world.landmarks):
        if landmark is goal:
            return i
    return -1


class MPE2Env(MPEEnvBase):
    """mpe2 (PettingZoo MPE) task as a batched TorchRL environment.

    Args:
        task (str): Task name (``marl_gn.envs.tasks.TASKS``).
        num_agents (int | None, default None): Task size; ``None`` for the task default.
        num_envs (int, default 1): Number of mpe2 environments stepped together.
        max_steps (int, default 25): Episode length.
        seed (int | None, default None): Seed; sub-environment ``i`` is reset with ``seed + i``.
        device (str | torch.device, default "cpu"): Device of the output TensorDicts.
        **task_kwargs: Passed to mpe2's ``raw_env`` (e.g. ``local_ratio=0.5``).

    Attributes:
        sim_envs (list): The mpe2 ``raw_env`` objects, one per batch entry.

    Shapes:
        See :class:`~marl_gn.envs.base.MPEEnvBase`; the batch is ``[num_envs]``.
    """

    backend = "pettingzoo"

    def __init__(
        self,
        task: str,
        *,
        num_agents: int | None = None,
        num_envs: int = 1,
        max_steps: int = 25,
        seed: int | None = None,
        device: str | torch.device = "cpu",
        **task_kwargs,
    ) -> None:
        spec = get_task(task)
        self.sim_envs = [
            make_mpe2_raw_env(task, num_agents, max_steps, **task_kwargs) for _ in range(num_envs)
        ]
        first = self.sim_envs[0]
        self._names = list(first.possible_agents)
        groups = group_indices(spec, self._names)
        agents = first.world.agents
        bounds = {}
        for g, idx in groups.items():
            box = first.action_space(self._names[idx[0]])
            bounds[g] = (box.low, box.high)
        self._low = {g: np.asarray(lo, np.float32) for g, (lo, _) in bounds.items()}
        self._high = {g: np.asarray(hi, np.float32) for g, (_, hi) in bounds.items()}
        obs_dims = {
            g: first.observation_space(self._names[idx[0]]).shape[0] for g, idx in groups.items()
        }
        super().__init__(
            spec,
            groups=groups,
            obs_dims=obs_dims,
            action_bounds=bounds,
            num_landmarks=len(first.world.landmarks),
            agent_size=[a.size for a in agents],
            adversary=[bool(getattr(a, "adversary", False)) for a in agents],
            num_envs=num_envs,
            max_steps=max_steps,
            device=device,
        )
        b, a, lm = num_envs, len(agents), len(first.world.landmarks)
        self._obs = {g: np.zeros((b, len(i), obs_dims[g]), np.float32) for g, i in groups.items()}
        self._vel = np.zeros((b, a, 2))
        self._pos = np.zeros((b, a, 2))
        self._lm = np.zeros((b, lm, 2))
        self._goal = np.full(b, -1, np.int64)
        self._rew = np.zeros((b, a), np.float32)
        self._seeds: list[int | None] = [None] * num_envs
        if seed is not None:
            self.set_seed(seed)

    def _set_seed(self, seed: int | None) -> None:
        self._seeds = [None if seed is None else seed + i for i in range(self.num_envs)]

    def _read_env(self, b: int) -> None:
        raw = self.sim_envs[b]
        world, scenario = raw.world, raw.scenario
        agents = world.agents
        for g, sl in self._slices.items():
            self._obs[g][b] = [scenario.observation(x, world) for x in agents[sl]]
        self._vel[b] = [x.state.p_vel for x in agents]
        self._pos[b] = [x.state.p_pos for x in agents]
        self._lm[b] = [x.state.p_pos for x in world.landmarks]

    def _sim_reset(self, mask: Tensor) -> None:
        for b in np.flatnonzero(mask.cpu().numpy()):
            raw = self.sim_envs[b]
            raw.reset(seed=self._seeds[b])
            self._seeds[b] = None
            self._goal[b] = _goal_index(raw.world)
            self._read_env(b)

    def _sim_step(self, actions: dict[str, Tensor]) -> tuple[Tensor, Tensor, Tensor]:
        # Clip as mpe2's ClipOutOfBoundsWrapper does (a no-op on in-bound actions).
        acts = [
            np.clip(actions[g].detach().cpu().numpy(), self._low[g], self._high[g])
            for g in self._slices
        ]
        full = acts[0] if len(acts) == 1 else None
        term = np.zeros(self.num_envs, bool)
        trunc = np.zeros(self.num_envs, bool)
        names = self._names
        for b, raw in enumerate(self.sim_envs):
            raw.current_actions = (
                list(full[b]) if full is not None else [row for act in acts for row in act[b]]
            )
            mpe2_world_step(raw)
            raw.steps += 1
            rewards = raw.rewards
            self._rew[b] = [rewards[n] for n in names]
            trunc[b] = raw.steps >= raw.max_cycles
            term[b] = not trunc[b] and raw.scenario.is_terminal(raw.world)
            self._read_env(b)
        return torch.from_numpy(self._rew.copy()), torch.from_numpy(term), torch.from_numpy(trunc)

    def _sim_read(self) -> tuple[dict, Tensor, Tensor, Tensor, Tensor]:
        obs = {g: torch.from_numpy(v.copy()) for g, v in self._obs.items()}
        return (
            obs,
            torch.from_numpy(self._vel.copy()),
            torch.from_numpy(self._pos.copy()),
            torch.from_numpy(self._lm.copy()),
            torch.from_numpy(self._goal.copy()),
        )

    def render(self, env_index: int = 0) -> np.ndarray:
        """One RGB frame of sub-environment ``env_index`` (mpe2's pygame renderer, headless).

        Args:
            env_index (int, default 0): Which environment of the batch.

        Returns:
            np.ndarray: ``uint8`` image ``[700, 700, 3]``.
        """
        return np.ascontiguousarray(self.sim_envs[env_index].render())
