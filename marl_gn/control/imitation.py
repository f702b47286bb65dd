"""A warm start that imitates a scripted policy before RL (``control.imitation``).

The rule (:data:`~marl_gn.envs.SCRIPTED_REFERENCES` or the greedy expert) acts in the training
environment with Gaussian noise on its actions for ``imitation.frames`` frames; every visited state
keeps the rule's own, noiseless action as its label. The actors then take ``imitation.updates``
Adam steps on the mean squared error between their deterministic actions and the labels (their
own parameters only; the GN module and the critics are left as built). The run goes on as without
it: the target actors start as the imitating ones, its warm-up frames are collected by the
imitating policy, its first update meets critics that have not learnt yet. It is a reference (how
far RL climbs above the rule, or falls under it), not a default.

Example:
    >>> from marl_gn.config import load_recipe
    >>> from marl_gn.control.algorithm import build_algorithm
    >>> from marl_gn.control.builders import build_env
    >>> cfg = load_recipe("quickstart", ["control.imitation.policy=unclaimed_landmark",
    ...     "control.imitation.frames=200", "control.imitation.updates=20", "env.num_envs=2",
    ...     "control.algorithm=maddpg"])
    >>> env = build_env(cfg)
    >>> algo = build_algorithm(cfg, env)
    >>> out = imitate(cfg, algo, env)
    >>> sorted(out)
    ['train/imitation/frames', 'train/imitation/loss', 'train/imitation/loss_start']
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from marl_gn import keys
from marl_gn.config import RecipeConfig
from marl_gn.control.learner import MultiAgentDDPG
from marl_gn.envs import SCRIPTED_REFERENCES, GreedySpreadPolicy

LABEL = "imitation_target"
"""The per-agent leaf holding the rule's noiseless action, ``(group, LABEL)``."""
POLICIES = {"greedy": GreedySpreadPolicy, **SCRIPTED_REFERENCES}
"""The policies ``control.imitation.policy`` names."""


class NoisyRule(TensorDictModuleBase):
    """The rule's action as the label, and with Gaussian noise (clipped to the action box) as the
    action taken."""

    def __init__(self, rule: TensorDictModuleBase, group: str, noise: float, low, high) -> None:
        super().__init__()
        self.rule, self.group, self.noise = rule, group, noise
        self.low, self.high = low, high
        self.in_keys = list(rule.in_keys)
        self.out_keys = [(group, keys.ACTION), (group, LABEL)]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self.rule(tensordict).get((self.group, keys.ACTION))
        tensordict.set((self.group, LABEL), action.clone())
        noisy = action + self.noise * torch.randn_like(action)
        tensordict.set((self.group, keys.ACTION), noisy.clamp(self.low, self.high))
        return tensordict


def imitate(cfg: RecipeConfig, algo: MultiAgentDDPG, env: TransformedEnv) -> dict[str, float]:
    """Train ``algo``'s actors to act as ``control.imitation.policy`` (see the module).

    Args:
        cfg (RecipeConfig): The recipe (``control.imitation``).
        algo (MultiAgentDDPG): The learner; its actors' parameters change.
        env (TransformedEnv): The training environment (simple_spread), with the transforms the
            policy reads (the GN hidden graph).

    Returns:
        dict[str, float]: ``train/imitation/loss_start`` and ``train/imitation/loss`` (the mean
        squared error over a batch before the first and after the last step) and
        ``train/imitation/frames``.
    """
    im = cfg.control.imitation
    (group,) = algo.groups  # simple_spread: one group
    spec = env.full_action_spec[group, keys.ACTION]
    rule = POLICIES[im.policy].for_env(env.base_env, group=group)
    behaviour = NoisyRule(rule, group, im.noise, spec.space.low, spec.space.high)
    steps = max(1, math.ceil(im.frames / env.batch_size.numel()))
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        data = env.rollout(steps, behaviour, break_when_any_done=False).reshape(-1)
    params = algo.actor_parameters(group)
    optimizer = torch.optim.Adam(params, lr=im.lr)

    def loss(batch: TensorDictBase) -> torch.Tensor:
        out = algo.policy(batch)
        return (out.get((group, keys.ACTION)) - batch.get((group, LABEL))).square().mean()

    probe = data[torch.randint(len(data), (min(im.batch_size, len(data)),))]
    with torch.no_grad():
        start = float(loss(probe.clone()))
    for _ in range(im.updates):
        batch = data[torch.randint(len(data), (im.batch_size,))].clone()
        optimizer.zero_grad()
        loss(batch).backward()
        optimizer.step()
    algo.copy_target_actors()
    with torch.no_grad():
        end = float(loss(probe.clone()))
    return {
        "train/imitation/loss_start": start,
        "train/imitation/loss": end,
        "train/imitation/frames": len(data),
    }
