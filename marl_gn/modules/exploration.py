"""Exploration noise on deterministic actions: annealed additive Gaussian, or Ornstein-Uhlenbeck.

Both are TorchRL modules placed after the actor in the collection policy; they act only when the
exploration type is ``RANDOM`` (collection) and leave the action alone under ``DETERMINISTIC``
(evaluation). Their annealing state is a buffer, so it is saved in checkpoints.

Example:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> from torchrl.data import Bounded, Composite
    >>> leaf = Bounded(torch.zeros(4, 3, 5), torch.ones(4, 3, 5), (4, 3, 5))
    >>> spec = Composite({"agents": Composite({"action": leaf}, shape=(4, 3))}, shape=(4,))
    >>> noise = make_exploration("gaussian", spec, "agents", sigma_init=0.5, annealing_frames=10)
    >>> td = TensorDict({("agents", "action"): torch.full((4, 3, 5), 0.5)}, [4])
    >>> out = noise(td.clone())["agents", "action"]
    >>> bool(((out >= 0) & (out <= 1)).all()), bool((out != 0.5).any())
    (True, True)
"""

from __future__ import annotations

from torch import nn
from torchrl.modules import AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule

from marl_gn import keys

EXPLORATION_KINDS = ("gaussian", "ou", "none")


def make_exploration(
    kind: str,
    action_spec,
    group: str,
    *,
    sigma_init: float = 0.3,
    sigma_end: float = 0.05,
    annealing_frames: int = 100_000,
) -> nn.Module:
    """Noise module for one group's actions.

    Args:
        kind (str): ``"gaussian"`` (additive, ``sigma`` annealed linearly), ``"ou"``
            (Ornstein-Uhlenbeck, scale annealed; needs an ``InitTracker`` on the env) or ``"none"``.
        action_spec (Composite): The environment's action spec (``env.action_spec``); noisy actions
            are projected back into it.
        group (str): The group whose ``(group, "action")`` gets the noise.
        sigma_init (float, default 0.3): Initial noise scale (in action units).
        sigma_end (float, default 0.05): Final noise scale.
        annealing_frames (int, default 100000): Number of :meth:`step` calls (one per collected
            frame batch is the loop's convention, see ``marl_gn.control``) from ``sigma_init`` to
            ``sigma_end``.

    Returns:
        nn.Module: A TensorDict module with ``step(n)``; ``nn.Identity``-like for ``"none"``.

    Raises:
        ValueError: An unknown ``kind``.
    """
    action_key = keys.group_key(group, keys.ACTION)
    leaf = action_spec[action_key]
    if kind == "gaussian":
        return AdditiveGaussianModule(
            spec=leaf,
            sigma_init=float(sigma_init),
            sigma_end=float(sigma_end),
            annealing_num_steps=annealing_frames,
            action_key=action_key,
        )
    if kind == "ou":
        return OrnsteinUhlenbeckProcessModule(
            spec=leaf,
            eps_init=1.0,
            eps_end=sigma_end / sigma_init,
            annealing_num_steps=annealing_frames,
            sigma=float(sigma_init),
            action_key=action_key,
            is_init_key="is_init",
        )
    if kind == "none":
        return _NoNoise(action_key)
    raise ValueError(f"exploration: unknown kind {kind!r}; choose one of {EXPLORATION_KINDS}")


class _NoNoise(nn.Module):
    """Pass-through with the exploration interface (``step``)."""

    def __init__(self, action_key) -> None:
        super().__init__()
        self.in_keys = [action_key]
        self.out_keys = [action_key]

    def forward(self, tensordict):
        return tensordict

    def step(self, frames: int = 1) -> None:
        """Nothing to anneal."""
