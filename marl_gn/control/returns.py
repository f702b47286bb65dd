r"""What the replay buffer stores for the critic target: n-step returns and scaled rewards.

With ``control.n_step`` :math:`= n > 1` every collected transition at ``t`` becomes

.. math::
    R_t = \sum_{k < m} \gamma^k c \, r_{t+k}, \qquad s' = s_{t+m}, \qquad
    y_t = R_t + \gamma^m (1 - \mathrm{terminated}_{t+m-1}) \, Q'(s_{t+m}, \mu'(s_{t+m}))

with :math:`m = \min(n, \text{steps left in the episode})` and :math:`c` =
``control.reward_scale``. TorchRL's ``MultiStep`` computes it on each collected batch
``[env, time]`` (whole episodes: ``reset_at_each_iter``), before the batch enters the buffer:
it sums every group's ``("next", group, "reward")`` within one episode (the episodes are cut at
``("next", "done")``), and replaces every other ``"next"`` entry by the one ``m - 1`` steps later:
the next observation, node state and GN hidden graph of :math:`s_{t+m}` (the hidden graph the GN
module read there, so the target recomputes :math:`E_{t+m}` from its own input), and the done
flags of step :math:`t + m - 1`, at the root and under every group. So a terminated episode does
not bootstrap, a truncated one bootstraps from its last real next state with
:math:`\gamma^m`, and no return mixes two episodes. The number of steps :math:`m` is stored per
agent as ``(group, "steps_to_next_obs")`` ``[*B, N, 1]``, the key from which TorchRL's TD(0)
estimator takes :math:`\gamma^m` (:func:`~marl_gn.control.algorithm.build_algorithm` points it
there); ``MultiStep``'s other outputs (``gamma``, ``nonterminal``, ``original_reward``) are
dropped.

Example:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> r = torch.tensor([1.0, 2.0, 4.0]).reshape(1, 3, 1, 1)  # [env, time, N, 1]
    >>> done = torch.tensor([False, False, True]).reshape(1, 3, 1)
    >>> batch = TensorDict({"next": {"done": done, ("agents", "reward"): r}}, [1, 3])
    >>> out = NStepReturns(["agents"], n_step=2, gamma=0.5)(batch)
    >>> out["next", "agents", "reward"].flatten().tolist()  # 1 + 0.5 * 2, 2 + 0.5 * 4, 4
    [2.0, 4.0, 4.0]
    >>> out["agents", "steps_to_next_obs"].flatten().tolist()
    [2, 2, 1]
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from torch import Tensor, nn
from torchrl.data.postprocs import MultiStep

from marl_gn import keys
from marl_gn.modules import keys as mkeys

_DROPPED = ("gamma", "nonterminal", (keys.NEXT, "original_reward"))  # MultiStep's, unused here


def discounted_returns(reward: Tensor, done: Tensor, gamma: float) -> Tensor:
    """``G_t = r_t + gamma (1 - done_t) G_{t+1}``: the discounted return from every step to its
    episode's end (truncated where the rollout ends).

    Args:
        reward (Tensor): Rewards, time on dim 1.
        done (Tensor): Episode ends after the step (broadcast against ``reward``).
        gamma (float): Discount.

    Shapes:
        - reward: ``[B, T, ...]``; done: ``[B, T, ...]``; output: as ``reward``

    Example:
        >>> r = torch.tensor([[1.0, 1.0, 1.0]])
        >>> discounted_returns(r, torch.tensor([[False, False, True]]), 0.5)
        tensor([[1.7500, 1.5000, 1.0000]])
    """
    out = torch.empty_like(reward)
    ret = torch.zeros_like(reward[:, 0])
    for t in reversed(range(reward.shape[1])):  # over time, every episode and agent at once
        ret = reward[:, t] + gamma * ret * (~done[:, t]).to(reward.dtype)
        out[:, t] = ret
    return out


class ReturnScale(nn.Module):
    """Running return normalisation (``control.return_norm: running``): every group's rewards
    divided by the running standard deviation of its discounted return-to-go
    ``G_t = r_t + gamma G_{t+1}`` over every collected episode so far, so that the critics'
    targets stay near unit scale whatever the reward's size at this N (the scale-only reward
    normalisation of Engstrom et al. 2020, on the returns the critics regress to). The
    statistics (count, mean, sum of squared deviations, per group, float64) are buffers: saved
    in the learner's checkpoint and resumed with it. Each batch updates them first (Chan et
    al.'s merge), then is divided by the updated deviation; a batch holds whole episodes.

    Args:
        groups (Sequence[str]): The groups whose rewards are scaled.
        gamma (float): The discount of the returns.
        eps (float, default 1e-8): Floor of the variance.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> r = torch.full((2, 3, 1, 1), 10.0)  # [env, time, N, 1]: returns 17.5, 15, 10
        >>> done = torch.tensor([False, False, True]).expand(2, 3).unsqueeze(-1)
        >>> batch = TensorDict({"next": {"done": done, ("agents", "reward"): r}}, [2, 3])
        >>> scale = ReturnScale(["agents"], gamma=0.5)
        >>> round(scale(batch)["next", "agents", "reward"][0, 0].item(), 3)  # 10 / std
        3.207
    """

    def __init__(self, groups: Sequence[str], *, gamma: float, eps: float = 1e-8) -> None:
        super().__init__()
        self.groups, self.gamma, self.eps = list(groups), gamma, eps
        for g in self.groups:
            self.register_buffer(f"{g}_stats", torch.zeros(3, dtype=torch.float64))

    def std(self, group: str) -> Tensor:
        """The running standard deviation of ``group``'s returns (1 before any batch)."""
        count, _, m2 = getattr(self, f"{group}_stats")
        if count < 2:
            return torch.ones((), dtype=torch.float64)
        return (m2 / count).clamp_min(self.eps).sqrt()

    def forward(self, batch: TensorDictBase) -> TensorDictBase:
        td = batch.clone(False)
        done = td.get((keys.NEXT, keys.DONE))  # [env, time, 1]
        for g in self.groups:
            key = (keys.NEXT, g, keys.REWARD)
            reward = td.get(key)  # [env, time, N, 1]
            ends = done.reshape(*done.shape[:2], *[1] * (reward.dim() - 2))
            self._update(g, discounted_returns(reward, ends, self.gamma).double())
            td.set(key, reward / self.std(g).to(reward.dtype))
        return td

    def _update(self, group: str, returns: Tensor) -> None:
        stats = getattr(self, f"{group}_stats")
        count, mean, m2 = stats.unbind()
        n, batch_mean = returns.numel(), returns.mean()
        batch_m2 = (returns - batch_mean).square().sum()
        total = count + n
        delta = batch_mean - mean
        stats.copy_(
            torch.stack(
                [
                    total,
                    mean + delta * n / total,
                    m2 + batch_m2 + delta.square() * count * n / total,
                ]
            )
        )


class NStepReturns(nn.Module):
    """Rewards times ``reward_scale`` (or over the running return deviation of ``scale``), then
    ``n_step``-step returns of every group.

    Args:
        groups (Sequence[str]): The groups whose ``("next", group, "reward")`` is summed.
        n_step (int, default 1): Steps per return (1: the rewards are only scaled).
        gamma (float, default 0.95): The discount, in ``(0, 1]`` for ``n_step > 1``.
        reward_scale (float, default 1.0): Factor of every reward.
        scale (ReturnScale | None): Running return normalisation, applied after
            ``reward_scale`` (the learner owns it, so its statistics live in checkpoints).

    Shapes:
        - reads a collected batch ``[env, time]``: ``("next", group, "reward")``
          ``[env, time, N, 1]``, ``("next", "done")`` ``[env, time, 1]``
        - returns a new TensorDict of the same shape (the batch is not changed) with the
          returns, the shifted ``"next"`` entries and ``(group, "steps_to_next_obs")``
          ``[env, time, N, 1]``
    """

    def __init__(
        self,
        groups: Sequence[str],
        *,
        n_step: int = 1,
        gamma: float = 0.95,
        reward_scale: float = 1.0,
        scale: ReturnScale | None = None,
    ) -> None:
        super().__init__()
        self.groups, self.n_step, self.reward_scale = list(groups), n_step, reward_scale
        self._scale = [scale]  # not a submodule: the learner's state holds it
        self.multi_step = None
        if n_step > 1:
            self.multi_step = MultiStep(gamma=gamma, n_steps=n_step)
            self.multi_step.reward_keys = tuple(keys.group_key(g, keys.REWARD) for g in groups)
            self.multi_step.done_keys = ()  # every done flag moves with the next state
            self.multi_step.mask_key = None  # whole episodes: no padding

    def forward(self, batch: TensorDictBase) -> TensorDictBase:
        td = batch.clone(False)  # new containers, the same tensors
        if self.reward_scale != 1.0:
            for g in self.groups:
                key = (keys.NEXT, g, keys.REWARD)
                td.set(key, td.get(key) * self.reward_scale)
        if self._scale[0] is not None:
            td = self._scale[0](td)
        if self.multi_step is None:
            return td
        td = self.multi_step(td)
        steps = td.pop("steps_to_next_obs")  # [env, time]
        for key in _DROPPED:
            td.del_(key)
        for g in self.groups:
            reward = td.get((keys.NEXT, g, keys.REWARD))
            per_agent = steps.reshape(*steps.shape, *[1] * (reward.dim() - steps.dim()))
            td.set(keys.group_key(g, mkeys.STEPS_TO_NEXT_OBS), per_agent.expand_as(reward).clone())
        return td


def build_returns(
    cfg, groups: Sequence[str], scale: ReturnScale | None = None
) -> NStepReturns | None:
    """The recipe's :class:`NStepReturns` (``control.n_step``, ``control.reward_scale``, the
    learner's ``scale`` of ``control.return_norm``), or ``None`` when all are off (the batch is
    stored as collected)."""
    c = cfg.control
    if c.n_step == 1 and c.reward_scale == 1.0 and scale is None:
        return None
    return NStepReturns(
        groups, n_step=c.n_step, gamma=c.gamma, reward_scale=c.reward_scale, scale=scale
    )
