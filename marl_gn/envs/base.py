"""The TorchRL environment shared by the MPE backends: specs, step and reset bookkeeping.

A backend subclasses :class:`MPEEnvBase` and implements three hooks on batched tensors:
``_sim_reset(mask)``, ``_sim_step(actions) -> (rewards, terminated, truncated)`` and
``_sim_read() -> (observations, velocities, positions, landmarks, goal_index)``. This class turns
them into one TensorDict per step with the layout of :mod:`marl_gn.keys`, and refuses actions
that are NaN or Inf before any simulator sees them (:class:`NonFiniteActionError`).
"""

from __future__ import annotations

import abc
from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from marl_gn import keys
from marl_gn.envs.metrics import task_metrics
from marl_gn.envs.tasks import TaskSpec
from marl_gn.errors import MarlGnError


class NonFiniteActionError(MarlGnError, ValueError):
    """An action given to ``step`` is NaN or Inf: it would turn its world's state, and every
    observation, reward and metric after it, into NaN until the world's reset. Raised before any
    world moves, so the environment is as it was."""


def check_finite_actions(actions: dict[str, Tensor]) -> None:
    """Refuse actions that are not all finite, naming the group, the count and the environments.

    One ``isfinite(...).all()`` per group and one host sync per step; the message is built only
    when the check fails.

    Raises:
        NonFiniteActionError: A NaN or Inf in any group's actions.

    Example:
        >>> try:
        ...     check_finite_actions({"agents": torch.tensor([[[0.5, float("nan")]]])})
        ... except NonFiniteActionError as err:
        ...     print(str(err).split("; ")[0])
        step: group 'agents': 1 of 2 action values are NaN or Inf, in environment(s) [0] of 1
    """
    finite = [torch.isfinite(a).all() for a in actions.values()]
    if bool(torch.stack(finite).all()):
        return
    parts = []
    for g, a in actions.items():
        bad = ~torch.isfinite(a)
        if bad.any():
            envs = bad.reshape(a.shape[0], -1).any(-1).nonzero().flatten().tolist()
            shown = envs if len(envs) <= 8 else [*envs[:8], "..."]
            where = ", ".join(str(e) for e in shown)
            parts.append(
                f"group {g!r}: {int(bad.sum())} of {a.numel()} action values are NaN or Inf, "
                f"in environment(s) [{where}] of {a.shape[0]}"
            )
    raise NonFiniteActionError(
        f"step: {'; '.join(parts)}; they would make those worlds NaN until reset, so no world "
        "was stepped: check the policy that chose them (NaN weights or inputs)"
    )


class MPEEnvBase(EnvBase):
    """Batched multi-agent MPE environment with one group per role.

    Args:
        task (TaskSpec): The task.
        groups (dict[str, list[int]]): Group name to contiguous simulator agent indices.
        obs_dims (dict[str, int]): Observation size per group.
        action_bounds (dict[str, tuple[Sequence[float], Sequence[float]]]): ``(low, high)`` of
            one agent's action, per group.
        num_landmarks (int): Number of landmarks.
        agent_size (Sequence[float]): Radius of each agent, simulator order.
        adversary (Sequence[bool]): Whether each agent is an adversary.
        num_envs (int): Batch size.
        max_steps (int): Episode length.
        device (str | torch.device): Device of the output TensorDicts.

    Shapes:
        - ``(group, "observation")``: ``[num_envs, N_group, obs]``
        - ``(group, "action")``: ``[num_envs, N_group, act]``
        - ``(group, "node_state")``: ``[num_envs, N_group, 4]``, ``[vx, vy, x, y]``
        - ``(group, "reward" | "episode_reward" | done keys)``: ``[num_envs, N_group, 1]``
        - root done keys: ``[num_envs, 1]``; ``"landmark_pos"``: ``[num_envs, L, 2]``
        - ``("metrics", name)``: ``[num_envs]``
    """

    batch_locked = True
    backend = ""

    def __init__(
        self,
        task: TaskSpec,
        *,
        groups: dict[str, list[int]],
        obs_dims: dict[str, int],
        action_bounds: dict[str, tuple[Sequence[float], Sequence[float]]],
        num_landmarks: int,
        agent_size: Sequence[float],
        adversary: Sequence[bool],
        num_envs: int,
        max_steps: int,
        device: str | torch.device = "cpu",
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.task = task
        self.num_envs = num_envs
        self.max_steps = max_steps
        self.group_map = {g: list(idx) for g, idx in groups.items()}
        self._slices = {g: slice(idx[0], idx[-1] + 1) for g, idx in groups.items()}
        self.num_landmarks = num_landmarks
        self._agent_size = torch.tensor(agent_size, dtype=torch.float32, device=self.device)
        self._adversary = torch.tensor(adversary, dtype=torch.bool, device=self.device)
        self._make_specs(obs_dims, action_bounds)
        self._episode_reward = {
            g: torch.zeros(num_envs, len(idx), 1, device=self.device) for g, idx in groups.items()
        }
        # Episode flags and reset masks live on the output device (no host round trip on CUDA).
        self._terminated = torch.zeros(num_envs, dtype=torch.bool, device=self.device)
        self._truncated = torch.zeros(num_envs, dtype=torch.bool, device=self.device)

    # ----------------------------------------------------------------------------- specs
    def _make_specs(self, obs_dims: dict, action_bounds: dict) -> None:
        b, dev = self.num_envs, self.device
        flag = {"n": 2, "dtype": torch.bool, "device": dev}
        obs, act, rew, done = {}, {}, {}, {}
        for g, idx in self.group_map.items():
            n = len(idx)
            low, high = (
                torch.as_tensor(np.asarray(x), dtype=torch.float32) for x in action_bounds[g]
            )
            obs[g] = Composite(
                {
                    keys.OBSERVATION: Unbounded((b, n, obs_dims[g]), device=dev),
                    keys.NODE_STATE: Unbounded((b, n, keys.NODE_STATE_DIM), device=dev),
                    keys.EPISODE_REWARD: Unbounded((b, n, 1), device=dev),
                },
                shape=(b, n),
            )
            act[g] = Composite(
                {
                    keys.ACTION: Bounded(
                        low=low.expand(b, n, -1),
                        high=high.expand(b, n, -1),
                        shape=(b, n, low.numel()),
                        device=dev,
                    )
                },
                shape=(b, n),
            )
            rew[g] = Composite({keys.REWARD: Unbounded((b, n, 1), device=dev)}, shape=(b, n))
            done[g] = Composite(
                {k: Categorical(shape=(b, n, 1), **flag) for k in keys.DONE_LEAVES}, shape=(b, n)
            )
        metrics = {m: Unbounded((b,), device=dev) for m in self.task.metrics}
        obs[keys.LANDMARK_POS] = Unbounded((b, self.num_landmarks, 2), device=dev)
        obs[keys.METRICS] = Composite(metrics, shape=(b,))
        for k in keys.DONE_LEAVES:
            done[k] = Categorical(shape=(b, 1), **flag)
        self.observation_spec = Composite(obs, shape=(b,))
        self.action_spec = Composite(act, shape=(b,))
        self.reward_spec = Composite(rew, shape=(b,))
        self.done_spec = Composite(done, shape=(b,))

    @property
    def groups(self) -> list[str]:
        """Group names, in simulator order."""
        return list(self.group_map)

    # ----------------------------------------------------------------------------- hooks
    @abc.abstractmethod
    def _sim_reset(self, mask: Tensor) -> None:
        """Reset the environments where ``mask`` (bool ``[B]``, on the output device) is true."""

    @abc.abstractmethod
    def _sim_step(self, actions: dict[str, Tensor]) -> tuple[Tensor, Tensor, Tensor]:
        """Step with group actions ``[B, N, act]``; return rewards ``[B, A]``, terminated and
        truncated ``[B]`` (``A``: all agents, simulator order)."""

    @abc.abstractmethod
    def _sim_read(self) -> tuple[dict, Tensor, Tensor, Tensor, Tensor]:
        """Current observations per group ``[B, N, obs]``, velocities and positions ``[B, A, 2]``,
        landmark positions ``[B, L, 2]`` and goal landmark index ``[B]`` (-1: none)."""

    def _sim_metrics(self, pos: Tensor, landmarks: Tensor, goal: Tensor) -> dict[str, Tensor]:
        """The task metrics of the current state (float32 ``[B]`` each); a backend may override
        this with values it has already computed, of the same definitions."""
        return task_metrics(self.task.name, pos, landmarks, goal, self._agent_size, self._adversary)

    # ----------------------------------------------------------------------------- TorchRL
    def _output(self, rewards: Tensor | None) -> TensorDictBase:
        obs, vel, pos, landmarks, goal = self._sim_read()
        dev, b = self.device, self.batch_size
        node = torch.cat([vel, pos], dim=-1).to(dev, torch.float32)
        pos = pos.to(dev, torch.float32)
        landmarks = landmarks.to(dev, torch.float32)
        term = self._terminated.view(-1, 1)
        trunc = self._truncated.view(-1, 1)
        done = term | trunc
        out = {}
        for g, sl in self._slices.items():
            n = sl.stop - sl.start
            flags = [f.unsqueeze(1).expand(-1, n, 1) for f in (done, term, trunc)]
            entry = {
                keys.OBSERVATION: obs[g].to(dev),
                keys.NODE_STATE: node[:, sl],
                keys.EPISODE_REWARD: self._episode_reward[g],
                **dict(zip(keys.DONE_LEAVES, flags, strict=True)),
            }
            if rewards is not None:
                entry[keys.REWARD] = rewards[:, sl].to(dev, torch.float32).unsqueeze(-1)
            out[g] = TensorDict(entry, batch_size=(*b, n), device=dev)
        metrics = self._sim_metrics(pos, landmarks, goal.to(dev))
        out[keys.METRICS] = TensorDict(metrics, batch_size=b, device=dev)
        out[keys.LANDMARK_POS] = landmarks
        out.update(zip(keys.DONE_LEAVES, (done, term, trunc), strict=True))
        return TensorDict(out, batch_size=b, device=dev)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = {g: tensordict.get((g, keys.ACTION)) for g in self.group_map}
        check_finite_actions(actions)
        rewards, term, trunc = self._sim_step(actions)
        self._terminated, self._truncated = term.to(self.device), trunc.to(self.device)
        for g, sl in self._slices.items():
            r = rewards[:, sl].to(self.device, torch.float32).unsqueeze(-1)
            self._episode_reward[g] = self._episode_reward[g] + r
        return self._output(rewards)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = torch.ones(self.num_envs, dtype=torch.bool, device=self.device)
        if tensordict is not None:
            parts = [tensordict.get(k) for k in self.reset_keys if k in tensordict.keys(True)]
            if parts:
                mask = torch.stack([p.reshape(self.num_envs, -1).any(-1) for p in parts])
                mask = mask.any(0).to(self.device)
        self._sim_reset(mask)
        self._terminated = self._terminated & ~mask
        self._truncated = self._truncated & ~mask
        keep = (~mask).view(-1, 1, 1)
        for g in self.group_map:
            self._episode_reward[g] = self._episode_reward[g] * keep
        return self._output(None)

    @abc.abstractmethod
    def render(self, env_index: int = 0) -> np.ndarray:
        """One RGB frame of sub-environment ``env_index``, headless.

        Args:
            env_index (int, default 0): Which environment of the batch.

        Returns:
            np.ndarray: ``uint8`` image of shape ``[H, W, 3]``.
        """
