"""Trajectories for prediction: node states, actions and next node states, generated locally.

Data come from :func:`marl_gn.envs.make_env` rollouts of Cooperative Navigation with a random
policy, the scripted greedy expert, or any TensorDict policy, as a :class:`Trajectories` of
dense tensors ``[E, T, N, F]`` (``E`` episodes of ``T`` steps, ``N`` agents). Training samples
windows of ``W`` consecutive steps from them with one gather, never a Python loop over samples.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path

import torch
from torch import Tensor, nn
from torchrl.envs import TransformedEnv
from torchrl.modules.utils import get_primers_from_module

from marl_gn import keys

POLICIES = ("random", "greedy", "checkpoint")
"""Data policies: uniform random actions, the scripted greedy expert, or a trained control
policy from a run folder (the paper's expert: a MADDPG policy)."""


@dataclass
class Trajectories:
    """Episodes of one task, as dense tensors.

    Attributes:
        state (Tensor): node states ``[vx, vy, x, y]`` at ``t``, ``[E, T, N, 4]``.
        action (Tensor): actions taken at ``t``, ``[E, T, N, A]``.
        next_state (Tensor): node states at ``t + 1``, ``[E, T, N, 4]``.
        observation (Tensor): each agent's observation at ``t``, ``[E, T, N, O]``.
    """

    state: Tensor
    action: Tensor
    next_state: Tensor
    observation: Tensor

    @property
    def num_episodes(self) -> int:
        return self.state.shape[0]

    @property
    def num_steps(self) -> int:
        return self.state.shape[1]

    @property
    def num_agents(self) -> int:
        return self.state.shape[2]

    def to_dict(self) -> dict[str, Tensor]:
        """The four tensors by name (a checkpoint's entry); ``Trajectories(**d)`` rebuilds them."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def states_through_time(self) -> Tensor:
        """``s_0 .. s_T`` of each episode, ``[E, T + 1, N, 4]``."""
        return torch.cat([self.state[:, :1], self.next_state], dim=1)

    def sample_windows(
        self, batch_size: int, window: int, generator: torch.Generator | None = None
    ):
        """``batch_size`` random windows of ``window`` consecutive steps.

        Returns:
            A :class:`Trajectories` with ``E = batch_size`` and ``T = window``.
        """
        if not 1 <= window <= self.num_steps:
            raise ValueError(f"window must be in [1, {self.num_steps}], got {window}")
        episode = torch.randint(self.num_episodes, (batch_size, 1), generator=generator)
        start = torch.randint(self.num_steps - window + 1, (batch_size, 1), generator=generator)
        steps = start + torch.arange(window)
        return Trajectories(
            *(
                t[episode, steps]
                for t in (self.state, self.action, self.next_state, self.observation)
            )
        )

    def permute_agents(self, perm: Tensor) -> Trajectories:
        """The same episodes with the agents in order ``perm``."""
        return Trajectories(
            *(t[:, :, perm] for t in (self.state, self.action, self.next_state, self.observation))
        )


def make_data_policy(name: str, env, *, expert: str | Path | None = None) -> Callable:
    """The TensorDict policy named ``name`` (one of :data:`POLICIES`) for ``env``.

    Args:
        name (str): ``random``, ``greedy``, or ``checkpoint``: the deterministic policy of the
            training run in ``expert``.
        env: The environment the policy acts in.
        expert (str | Path | None): A ``marl-gn train`` run folder, for ``checkpoint``. Its
            policy must act on what ``env`` observes (same task, number of agents and sizes); a
            GN-MADDPG policy's hidden graph is carried by :func:`collect_trajectories`.

    Raises:
        ValueError: An unknown name.
        RecipeError: An expert that does not fit ``env``, or a folder without a training run.
    """
    from marl_gn.envs import GreedySpreadPolicy, RandomPolicy

    if name == "random":
        return RandomPolicy(env.action_spec)
    if name == "greedy":
        return GreedySpreadPolicy.for_env(env)
    if name == "checkpoint":
        return _expert_policy(expert, env)
    raise ValueError(f"policy: unknown data policy {name!r} (allowed: {', '.join(POLICIES)})")


def _expert_policy(expert: str | Path | None, env) -> Callable:
    from marl_gn.config import RecipeError
    from marl_gn.control.algorithm import group_dims
    from marl_gn.control.builders import build_env
    from marl_gn.control.policy import load_run_learner, run_recipe

    if expert is None:
        raise RecipeError("the checkpoint policy needs a training run folder", key="predict.expert")
    algo = load_run_learner(expert)
    theirs, ours = group_dims(build_env(run_recipe(expert), num_envs=1)), group_dims(env)
    if theirs != ours:

        def sizes(dims):
            return ", ".join(f"{g}: {n} agents, o_i {o}, a_i {a}" for g, (n, o, a) in dims.items())

        raise RecipeError(
            f"{expert} acts on {sizes(theirs)}, and this data on {sizes(ours)}; give a run of "
            "this task, number of agents and simulator",
            key="predict.expert",
        )
    algo.requires_grad_(False)
    return algo.policy  # a GN-MADDPG policy's hidden graph: see collect_trajectories


def collect_trajectories(env, policy: Callable, *, num_steps: int | None = None) -> Trajectories:
    """Roll ``policy`` out in every sub-environment of ``env`` from a reset, for ``num_steps``.

    Args:
        env: a simple_spread environment from :func:`marl_gn.envs.make_env`, ``num_envs = E``.
        policy (callable): a TensorDict policy writing ``("agents", "action")``. One with a
            recurrent state (a GN-MADDPG policy's hidden graph) gets the transform that carries
            it, by TorchRL's convention (``get_primers_from_module``), on a wrapper of ``env``.
        num_steps (int, optional): steps per episode, at most ``env.max_steps`` (default).

    Returns:
        :class:`Trajectories` with ``E = env.num_envs`` episodes of ``num_steps`` steps.

    Example:
        >>> from marl_gn.envs import make_env
        >>> env = make_env("simple_spread", num_agents=3, num_envs=2, max_steps=10, seed=0)
        >>> data = collect_trajectories(env, make_data_policy("random", env))
        >>> data.state.shape, data.action.shape
        (torch.Size([2, 10, 3, 4]), torch.Size([2, 10, 3, 5]))
        >>> bool((data.state[:, 1:] == data.next_state[:, :-1]).all())
        True
    """
    num_steps = env.max_steps if num_steps is None else num_steps
    if num_steps > env.max_steps:
        raise ValueError(f"num_steps ({num_steps}) exceeds the episode length ({env.max_steps})")
    primer = get_primers_from_module(policy, warn=False) if isinstance(policy, nn.Module) else None
    if primer is not None:  # a policy with a GN embedding: the environment carries its graph
        env = TransformedEnv(env, primer)
    with torch.no_grad():
        td = env.rollout(num_steps, policy, break_when_any_done=False)
    group = keys.AGENTS
    return Trajectories(
        state=td.get((group, keys.NODE_STATE)).float(),
        action=td.get((group, keys.ACTION)).float(),
        next_state=td.get((keys.NEXT, group, keys.NODE_STATE)).float(),
        observation=td.get((group, keys.OBSERVATION)).float(),
    )
