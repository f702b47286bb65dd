"""Training diagnostics: why a run stalls, from numbers the update and the evaluation have.

Three parts, all logged with the other metrics (``docs/metrics.md``):

- :func:`update_diagnostics`, on the update whose metrics are logged (``update_step(...,
  diagnostics=True)``): per group the actor's and critic's gradient norms before clipping (what
  ``clip_grad_norm_`` returns), the TD error and the mean Q of the batch (from the loss's own
  outputs), and the policy's actions on the batch (a deterministic pass without gradients, after
  the update): the fraction of components within :data:`SATURATION_TOL` of the action bounds
  (tanh saturation), their mean and standard deviation;
- :func:`exploration_scales`: the noise scale of every group's exploration now;
- :func:`overestimation`, at every evaluation: the critics' Q on the evaluation episodes' states
  and the policy's own actions against the discounted Monte-Carlo return obtained from each step to
  the episode's end (:func:`discounted_returns`).

None of them draws a random number or touches a gradient, an optimizer or a target: the training
numbers are those of a run without them, bit for bit (``benchmarks/update_identity.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule

from marl_gn import keys
from marl_gn.control.algorithm import MultiAgentDDPG
from marl_gn.control.returns import discounted_returns
from marl_gn.modules import keys as mkeys
from marl_gn.modules.actor import TanhBounds
from marl_gn.runs.seeding import preserved_random_state

SATURATION_TOL = 1e-3
"""An action component this close to a bound counts as saturated."""
EMBEDDING_GROUP = "embedding"
"""The name under which the GN embedding's gradient norm is logged (``train/embedding/...``)."""

Critic = Callable[[TensorDictBase], Tensor]
"""A group's Q: a TensorDict of steps ``[*B]`` to ``Q_i`` of every agent ``[*B, N]``."""


def grad_norm_metrics(
    algo: MultiAgentDDPG, norms: Mapping[str, Sequence[Tensor]]
) -> dict[str, Tensor]:
    """``train/<group>/actor_grad_norm`` and ``critic_grad_norm`` (and
    ``train/embedding/grad_norm``) from the norms of every optimizer's parameter groups.

    Args:
        algo (MultiAgentDDPG): The learner (its groups, in the optimizers' order).
        norms (Mapping[str, Sequence[Tensor]]): ``actor`` and ``critic``: the norm before
            clipping of each parameter group, in order (:func:`~marl_gn.control.builders.
            build_optimizers`: one per group, then the GN embedding's in ``critic``).
    """
    out = {}
    for name, values in norms.items():
        for i, norm in enumerate(values):
            if name == "model":  # the dynamics model of control.model
                out["train/model/grad_norm"] = norm
            elif i < len(algo.groups):
                out[f"train/{list(algo.groups)[i]}/{name}_grad_norm"] = norm
            else:
                out[f"train/{EMBEDDING_GROUP}/grad_norm"] = norm
    return out


def _action_bounds(actor) -> tuple[Tensor | float, Tensor | float]:
    """The box the actor maps onto: its :class:`TanhBounds`', else ``[0, 1]`` (Gumbel-softmax)."""
    head = next((m for m in actor.modules() if isinstance(m, TanhBounds)), None)
    if head is None:
        return 0.0, 1.0
    low, shift, mid = head.bounds()
    return low, mid + shift


def action_stats(action: Tensor, low, high) -> dict[str, Tensor]:
    """Saturation, mean and spread of actions ``[*B, N, act]`` within ``[low, high]``.

    Returns:
        dict[str, Tensor]: ``action_saturation``, the fraction of components within
        :data:`SATURATION_TOL` of a bound; ``action_mean`` and ``action_std``, the mean and the
        standard deviation of each component over the batch and the agents, averaged over the
        components.

    Example:
        >>> a = torch.tensor([[[0.0, 0.5]], [[1.0, 0.5]]])  # [B=2, N=1, act=2]
        >>> {k: round(float(v), 4) for k, v in action_stats(a, 0.0, 1.0).items()}
        {'action_saturation': 0.5, 'action_mean': 0.5, 'action_std': 0.3536}
    """
    near = (action - low <= SATURATION_TOL) | (high - action <= SATURATION_TOL)
    flat = action.reshape(-1, action.shape[-1])
    return {
        "action_saturation": near.float().mean(),
        "action_mean": flat.mean(0).mean(),
        "action_std": flat.std(0).mean(),
    }


def update_diagnostics(
    algo: MultiAgentDDPG,
    batch: TensorDictBase,
    outs: Mapping[str, TensorDictBase],
    norms: Mapping[str, Sequence[Tensor]],
) -> dict[str, float]:
    """The diagnostics of one update, per group (``train/<group>/...``).

    Args:
        algo (MultiAgentDDPG): The learner, after the update.
        batch (TensorDictBase): The update's batch ``[batch_size]``.
        outs (Mapping[str, TensorDictBase]): Every group's loss output (``td_error`` and
            ``pred_value``, ``[batch_size, N]``).
        norms (Mapping[str, Sequence[Tensor]]): The gradient norms (:func:`grad_norm_metrics`).

    Returns:
        dict[str, float]: ``td_error``, ``q`` (the mean Q of the batch's states and replayed
        actions), the gradient norms, ``action_saturation``, ``action_mean`` and ``action_std``
        of the policy's deterministic actions on the batch's states.
    """
    out: dict[str, Tensor] = grad_norm_metrics(algo, norms)
    with torch.no_grad(), preserved_random_state():
        for g, loss_out in outs.items():
            out[f"train/{g}/td_error"] = loss_out["td_error"].mean()
            out[f"train/{g}/q"] = loss_out["pred_value"].mean()
            actor = algo.losses[g].actor_network  # the actor, after the GN embedding it reads
            td = batch.select(*actor.in_keys, strict=False)
            with set_exploration_type(ExplorationType.DETERMINISTIC):
                action = actor(td).get(keys.group_key(g, keys.ACTION))
            stats = action_stats(action, *_action_bounds(actor))
            out.update({f"train/{g}/{k}": v for k, v in stats.items()})
    return {k: float(v) for k, v in out.items()}


def exploration_scales(algo: MultiAgentDDPG) -> dict[str, float]:
    """``train/<group>/exploration_scale``: the Gaussian noise's current sigma, or the
    Ornstein-Uhlenbeck noise's annealed factor times its sigma (``eps * sigma``); none for
    ``exploration.kind: none``."""
    out = {}
    for g, module in algo.explorations.items():
        if isinstance(module, AdditiveGaussianModule):
            out[f"train/{g}/exploration_scale"] = float(module.sigma)
        elif isinstance(module, OrnsteinUhlenbeckProcessModule):
            out[f"train/{g}/exploration_scale"] = float(module.eps) * float(module.ou.sigma)
    return out


def critic_values(algo: MultiAgentDDPG) -> dict[str, Critic]:
    """Every group's online critic as a :data:`Critic`, for :meth:`Evaluator.evaluate
    <marl_gn.control.evaluation.Evaluator.evaluate>`.

    A critic of ``gn_maddpg`` computes the GN embedding of the step itself, from the step's node
    states and hidden graph (and actions); every critic reads the actions in the TensorDict, the
    policy's own in an evaluation rollout.
    """

    def value(group: str) -> Critic:
        loss = algo.losses[group]

        def q(td: TensorDictBase) -> Tensor:
            td = td.select(*loss.value_network.in_keys, strict=False)
            with torch.no_grad(), loss.value_network_params.to_module(loss.value_network):
                td = loss.value_network(td)
            return td.get(keys.group_key(group, mkeys.STATE_ACTION_VALUE)).squeeze(-1)

        return q

    return {g: value(g) for g in algo.groups}


def overestimation(
    rollout: TensorDictBase, critics: Mapping[str, Critic], gamma: float
) -> dict[str, float]:
    """The critics' Q against the discounted Monte-Carlo return of the rollout's episodes.

    Args:
        rollout (TensorDictBase): ``[K, T]`` steps of the deterministic policy.
        critics (Mapping[str, Critic]): Per group, its Q (:func:`critic_values`).
        gamma (float): The critics' discount.

    Returns:
        dict[str, float]: ``eval/<group>/q`` and ``eval/<group>/mc_return`` (means over
        episodes, steps and agents) and ``eval/<group>/q_minus_return``, the mean of ``Q - G``.
        The episodes are truncated (25 steps), so ``G`` of a late step lacks the tail that the
        critic, bootstrapping through truncation, counts.
    """
    out = {}
    done = rollout.get((keys.NEXT, keys.DONE))  # [K, T, 1]
    with preserved_random_state():
        for g, critic in critics.items():
            # one call per time step: a batch of K, as large as the evaluation, not K T
            q = torch.stack([critic(rollout[:, t]) for t in range(rollout.shape[1])], dim=1)
            reward = rollout.get((keys.NEXT, g, keys.REWARD)).squeeze(-1)  # [K, T, N]
            ret = discounted_returns(reward, done, gamma)
            out[f"eval/{g}/q"] = float(q.mean())
            out[f"eval/{g}/mc_return"] = float(ret.mean())
            out[f"eval/{g}/q_minus_return"] = float((q - ret).mean())
    return out
