"""Reference policies: uniform random, and scripted Cooperative Navigation policies.

All are TensorDict modules that write ``(group, "action")`` and work on any batch shape. Random and
greedy are the ends of the normalized score ``(R - R_random) / (R_greedy - R_random)``.

The scripted policies choose a target landmark for every agent and drive it there with one PD
controller, ``F = kp (target - x) - kd v``, turned into the backend's action form (:func:`steer`):

- :class:`GreedySpreadPolicy`, a centralized expert: agents assigned to landmarks by the Hungarian
  method (minimum total distance, ``scipy.optimize.linear_sum_assignment``);
- :class:`NearestLandmarkPolicy`, decentralized: each agent goes to its nearest landmark;
- :class:`UnclaimedLandmarkPolicy`, decentralized: each agent goes to its nearest landmark that no
  teammate is closer to (its nearest landmark when every one is claimed).

The decentralized two use only what an agent of simple_spread observes: its own velocity and
position, and the positions of the landmarks and of its teammates relative to its own (they read
them as ``node_state`` and ``landmark_pos``, the same numbers up to rounding).

Example:
    >>> from marl_gn.envs import make_env, GreedySpreadPolicy, RandomPolicy, mean_episode_return
    >>> env = make_env("simple_spread", num_agents=3, num_envs=8, seed=0)
    >>> greedy = mean_episode_return(env, GreedySpreadPolicy.for_env(env))
    >>> rand = mean_episode_return(env, RandomPolicy(env.action_spec))
    >>> greedy > rand
    True
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor

from marl_gn import keys

# mpe2 multiplies the net push (right - left, up - down) by this "sensitivity" when accel is unset.
MPE2_SENSITIVITY = 5.0


def _agent_bounds(action_spec, group: str) -> tuple[Tensor, Tensor]:
    leaf = action_spec[group, keys.ACTION]
    lead = (0,) * (leaf.shape.numel() and len(leaf.shape) - 2)
    return leaf.space.low[lead], leaf.space.high[lead]


class RandomPolicy(TensorDictModuleBase):
    """Uniform random actions within each group's action bounds.

    Args:
        action_spec (Composite): The environment's ``action_spec``.

    Shapes:
        - writes ``(group, "action")``: ``[*B, N, act]`` for each group
    """

    def __init__(self, action_spec) -> None:
        super().__init__()
        self.groups = [k for k in action_spec if (k, keys.ACTION) in action_spec.keys(True)]
        self._bounds = {g: _agent_bounds(action_spec, g) for g in self.groups}
        self.in_keys = []
        self.out_keys = [(g, keys.ACTION) for g in self.groups]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        for g, (low, high) in self._bounds.items():
            u = torch.rand(*tensordict.batch_size, *low.shape, device=low.device)
            tensordict.set((g, keys.ACTION), (low + (high - low) * u).to(tensordict.device))
        return tensordict


def hungarian_targets(pos: Tensor, landmarks: Tensor) -> Tensor:
    """Landmark assigned to each agent by minimum total distance.

    Args:
        pos (Tensor): Agent positions.
        landmarks (Tensor): Landmark positions (``L >= N``).

    Returns:
        Tensor: Target position of each agent.

    Shapes:
        - pos: ``[*B, N, 2]``; landmarks: ``[*B, L, 2]``; output: ``[*B, N, 2]``
    """
    cost = torch.cdist(pos.double(), landmarks.double()).reshape(
        -1, *pos.shape[-2:-1], landmarks.shape[-2]
    )
    lm = landmarks.reshape(-1, *landmarks.shape[-2:])
    cols = np.stack([linear_sum_assignment(c)[1] for c in cost.cpu().numpy()])
    idx = torch.as_tensor(cols, device=pos.device)[..., None].expand(-1, -1, 2)
    return lm.gather(1, idx).reshape(pos.shape)


def nearest_targets(pos: Tensor, landmarks: Tensor) -> Tensor:
    """The nearest landmark of each agent.

    Args:
        pos (Tensor): Agent positions.
        landmarks (Tensor): Landmark positions.

    Returns:
        Tensor: Target position of each agent.

    Shapes:
        - pos: ``[*B, N, 2]``; landmarks: ``[*B, L, 2]``; output: ``[*B, N, 2]``
    """
    return _gather(landmarks, torch.cdist(pos, landmarks).argmin(-1))


def unclaimed_targets(pos: Tensor, landmarks: Tensor) -> Tensor:
    """Each agent's nearest landmark among those no teammate is strictly closer to; its nearest
    landmark when a teammate is closer to every one.

    Args:
        pos (Tensor): Agent positions.
        landmarks (Tensor): Landmark positions.

    Returns:
        Tensor: Target position of each agent.

    Shapes:
        - pos: ``[*B, N, 2]``; landmarks: ``[*B, L, 2]``; output: ``[*B, N, 2]``

    Example:
        >>> pos = torch.tensor([[0.0, 0.0], [1.0, 0.0]])
        >>> landmarks = torch.tensor([[0.4, 0.0], [2.0, 0.0]])
        >>> unclaimed_targets(pos, landmarks)  # agent 1 leaves landmark 0 to agent 0
        tensor([[0.4000, 0.0000],
                [2.0000, 0.0000]])
    """
    dist = torch.cdist(pos, landmarks)  # [*B, N, L]
    # claimed[i, l]: some teammate k is closer to l than i (k = i never is: strict)
    claimed = (dist.unsqueeze(-3) < dist.unsqueeze(-2)).any(-2)
    free = dist.masked_fill(claimed, torch.inf)
    none_free = claimed.all(-1, keepdim=True)
    return _gather(landmarks, torch.where(none_free, dist, free).argmin(-1))


def _gather(landmarks: Tensor, idx: Tensor) -> Tensor:
    """``landmarks[..., idx[..., i], :]`` for every agent ``i``: ``[*B, N, 2]``."""
    return landmarks.gather(-2, idx.unsqueeze(-1).expand(*idx.shape, landmarks.shape[-1]))


def steer(
    target: Tensor, node_state: Tensor, *, kp: float, kd: float, max_force: float, action_form: str
) -> Tensor:
    """The PD controller of the scripted policies: ``F = kp (target - x) - kd v`` as an action.

    Args:
        target (Tensor): Target position of each agent.
        node_state (Tensor): ``[vx, vy, x, y]`` of each agent.
        kp (float): Proportional gain.
        kd (float): Derivative (velocity) gain.
        max_force (float): Force of a full action.
        action_form (str): ``"mpe2"`` (``F / max_force`` split into the pushes ``[no-op, left,
            right, down, up]``, clipped to ``[0, 1]``) or ``"force"`` (clipped to ``[-1, 1]``).

    Returns:
        Tensor: The action, float32.

    Shapes:
        - target: ``[*B, N, 2]``; node_state: ``[*B, N, 4]``
        - output: ``[*B, N, 5]`` (mpe2) or ``[*B, N, 2]`` (force)
    """
    vel, pos = node_state[..., keys.VEL_SLICE], node_state[..., keys.POS_SLICE]
    u = (kp * (target - pos) - kd * vel) / max_force
    if action_form == "force":
        action = u.clamp(-1.0, 1.0)
    else:
        zero = torch.zeros_like(u[..., :1])
        push = torch.stack([(-u).clamp(0, 1), u.clamp(0, 1)], dim=-1)  # [*, N, 2 axes, -/+]
        action = torch.cat([zero, push.flatten(-2)], dim=-1)
    return action.to(torch.float32)


class SpreadPolicy(TensorDictModuleBase):
    """A scripted Cooperative Navigation policy: a target landmark per agent, reached by
    :func:`steer`. Each subclass names its target rule, ``rule(pos, landmarks) -> targets``
    (:func:`hungarian_targets`, :func:`nearest_targets`, :func:`unclaimed_targets`).

    Reads ``(group, "node_state")`` (``[vx, vy, x, y]``) and ``"landmark_pos"``.

    Args:
        action_form (str): ``"mpe2"`` (5 pushes ``[no-op, left, right, down, up]`` in ``[0, 1]``)
            or ``"force"`` (2-D force in ``[-1, 1]``, VMAS).
        max_force (float): Force of a full action (mpe2: 5.0; VMAS: the agent's
            ``u_multiplier``, 1.0 in simple_spread).
        kp (float, default 15.0): Proportional gain.
        kd (float, default 4.0): Derivative (velocity) gain.
        group (str, default "agents"): Group to act for.

    Shapes:
        - reads ``(group, "node_state")``: ``[*B, N, 4]``, ``"landmark_pos"``: ``[*B, L, 2]``
        - writes ``(group, "action")``: ``[*B, N, 5]`` (mpe2) or ``[*B, N, 2]`` (force)
    """

    def __init__(
        self,
        action_form: str,
        max_force: float,
        *,
        kp: float = 15.0,
        kd: float = 4.0,
        group: str = keys.AGENTS,
    ) -> None:
        super().__init__()
        if not hasattr(type(self), "rule"):
            raise TypeError(
                f"{type(self).__name__} has no target rule: use GreedySpreadPolicy or one of "
                f"{[c.__name__ for c in SCRIPTED_REFERENCES.values()]}"
            )
        if action_form not in ("mpe2", "force"):
            raise ValueError(f"action_form must be 'mpe2' or 'force', got {action_form!r}")
        self.action_form, self.max_force, self.kp, self.kd = action_form, max_force, kp, kd
        self.group = group
        self.in_keys = [(group, keys.NODE_STATE), keys.LANDMARK_POS]
        self.out_keys = [(group, keys.ACTION)]

    @classmethod
    def for_env(cls, env, **kwargs) -> SpreadPolicy:
        """The policy in the action form of ``env`` (from ``make_env``).

        Args:
            env (MPEEnvBase): A simple_spread environment.
            **kwargs: Gains (``kp``, ``kd``).

        Returns:
            SpreadPolicy: The policy.
        """
        if env.task.name != "simple_spread":
            raise ValueError(f"task: {cls.__name__} is for simple_spread, not {env.task.name}")
        if env.backend == "vmas":
            return cls("force", float(env.sim.agents[0].u_multiplier), **kwargs)
        return cls("mpe2", MPE2_SENSITIVITY, **kwargs)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        node = tensordict.get((self.group, keys.NODE_STATE))
        target = self.rule(node[..., keys.POS_SLICE], tensordict.get(keys.LANDMARK_POS))
        action = steer(
            target,
            node,
            kp=self.kp,
            kd=self.kd,
            max_force=self.max_force,
            action_form=self.action_form,
        )
        tensordict.set((self.group, keys.ACTION), action)
        return tensordict


class GreedySpreadPolicy(SpreadPolicy):
    """Scripted Cooperative Navigation expert: Hungarian assignment (:func:`hungarian_targets`,
    recomputed every step) plus the PD controller of :class:`SpreadPolicy`; the ``1`` of the
    normalized score."""

    rule = staticmethod(hungarian_targets)


class NearestLandmarkPolicy(SpreadPolicy):
    """Decentralized reference: every agent goes to its nearest landmark
    (:func:`nearest_targets`), whatever its teammates do."""

    rule = staticmethod(nearest_targets)


class UnclaimedLandmarkPolicy(SpreadPolicy):
    """Decentralized reference: every agent goes to its nearest landmark that no teammate is
    closer to, else its nearest (:func:`unclaimed_targets`)."""

    rule = staticmethod(unclaimed_targets)


SCRIPTED_REFERENCES = {
    "nearest_landmark": NearestLandmarkPolicy,
    "unclaimed_landmark": UnclaimedLandmarkPolicy,
}
"""The decentralized scripted policies the evaluator scores as references, by name."""


def mean_episode_return(env, policy, num_episodes: int = 1) -> float:
    """Mean per-agent return of full episodes, averaged over agents, groups and envs.

    Args:
        env (MPEEnvBase): Environment from ``make_env``.
        policy (Callable): TensorDict policy.
        num_episodes (int, default 1): Episodes per batch entry.

    Returns:
        float: Mean per-agent episode return.
    """
    totals = []
    for _ in range(num_episodes):
        td = env.rollout(env.max_steps, policy, break_when_any_done=False)
        last = td[..., -1].get(keys.NEXT)
        totals += [last.get((g, keys.EPISODE_REWARD)).mean() for g in env.groups]
    return float(torch.stack(totals).mean())


def normalized_score(ret: float | Tensor, random_ret: float, greedy_ret: float) -> float | Tensor:
    """``(R - R_random) / (R_greedy - R_random)``: 0 for random, 1 for the greedy expert.

    Args:
        ret (float | Tensor): Return to score.
        random_ret (float): Return of :class:`RandomPolicy` (same task, backend and units).
        greedy_ret (float): Return of :class:`GreedySpreadPolicy`.

    Returns:
        float | Tensor: The normalized score.

    Example:
        >>> normalized_score(-20.0, random_ret=-30.0, greedy_ret=-10.0)
        0.5
    """
    return (ret - random_ret) / (greedy_ret - random_ret)
