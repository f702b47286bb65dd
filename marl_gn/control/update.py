"""One gradient update of every group: losses summed explicitly, clipping, Adam, soft update.

:func:`update_step` is the update of the DDPG family (``loss_actor + loss_value`` of every group's
TorchRL ``DDPGLoss``, separate Adam optimizers, gradient clipping, soft target update), with the
optional actor regularization and auxiliary GN state-prediction loss. With a dynamics model
(``control.model``) the critics' targets come from its imagined steps
(:mod:`marl_gn.control.expansion`) and its one-step loss is part of the update (its own Adam
optimizer, ``model``, clipped as the others). With TD3's delayed policy
updates (``control.td3.policy_delay`` d) an update that is not the d-th computes the critics'
loss alone and steps the critic optimizer only: no actor loss, no actor step, no soft update.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch.nn.utils import clip_grad_norm_

from marl_gn.control.algorithm import MultiAgentDDPG
from marl_gn.control.diagnostics import update_diagnostics
from marl_gn.control.expansion import model_batch
from marl_gn.control.losses import ACTOR_PARAM_OUT

PRIORITY_WEIGHT = "priority_weight"  # written by TorchRL's prioritized replay buffer


class NonFiniteLossError(RuntimeError):
    """A loss became NaN or Inf; the run stops and keeps its last good checkpoint."""


def update_step(
    algo: MultiAgentDDPG,
    optimizers: dict[str, torch.optim.Optimizer],
    batch: TensorDictBase,
    *,
    max_grad_norm: float,
    aux_weight: float = 0.0,
    actor_reg: float = 0.0,
    cross_group_targets: bool = False,
    diagnostics: bool = False,
) -> tuple[dict[str, float], torch.Tensor]:
    """One gradient update of every group's actor and critic on ``batch``, then the soft update
    (the critics alone on the updates that TD3's ``policy_delay`` skips,
    :meth:`~marl_gn.control.algorithm.MultiAgentDDPG.actor_update_due`).

    Args:
        algo (MultiAgentDDPG): The learner.
        optimizers (dict[str, Optimizer]): ``actor`` and ``critic`` (one parameter group each per
            group, plus the GN embedding in ``critic``).
        batch (TensorDictBase): Transitions ``[batch_size]`` from the replay buffer.
        max_grad_norm (float): Clip of each parameter group's gradient norm.
        aux_weight (float, default 0.0): Weight of the GN one-step state-prediction loss: the
            mean squared error of the GN decoder's output against the change of every node
            state, divided by the embedding's ``state_scale`` where it has one (a loaded state
            predictor, trained on ``(s_{t+1} - s_t) / scale``).
        actor_reg (float, default 0.0): Weight of ``mean(p^2)`` of the actors' pre-tanh outputs.
        cross_group_targets (bool, default False): Write every group's target action at ``t + 1``
            first (MADDPG critics that see several groups).
        diagnostics (bool, default False): Also return the diagnostics of this update
            (:func:`~marl_gn.control.diagnostics.update_diagnostics`; the same update).

    Returns:
        (dict[str, float], Tensor): The metrics ``train/loss_actor``, ``train/loss_value``
        (summed over groups; ``train/loss_actor`` and ``train/actor_reg`` only on updates that
        train the actors), ``train/loss_aux`` when used, ``train/td_error`` and with
        ``diagnostics`` the ``train/<group>/...`` diagnostics; and the squared
        TD error of every transition ``[batch_size]`` (mean over agents and groups), the priority
        of prioritized replay.

    Raises:
        NonFiniteLossError: A loss is NaN or Inf (nothing is updated).
    """
    replayed = batch  # the real transitions: the auxiliary and model losses read s_{t+1}
    with algo.replayed_views(replayed):  # the stored local views, before any state changes
        batch = _target_batch(algo, batch, cross_group_targets)
        actors = algo.actor_update_due()
        outs, metrics, total = _control_losses(algo, batch, actors, actor_reg)
        total = _model_losses(algo, optimizers, replayed, aux_weight, metrics, total)
    _check_finite(metrics)
    norms = _step(optimizers, total, max_grad_norm, actors)
    if actors:
        algo.soft_update()
    algo.count_update()
    td_error = torch.stack([out["td_error"].mean(-1) for out in outs.values()]).mean(0)
    metrics = {k: v.item() for k, v in metrics.items()}
    metrics["train/td_error"] = td_error.mean().item()
    if diagnostics:
        metrics.update(update_diagnostics(algo, batch, outs, norms))
    return metrics, td_error


def _target_batch(algo: MultiAgentDDPG, batch: TensorDictBase, cross_group: bool):
    """``batch`` as the critics' targets read it: with the imagined steps of a dynamics model
    (``control.model``), and every group's target action at ``t + 1`` written where a critic
    reads other groups' actions."""
    if algo.expansion is not None:
        batch = algo.expansion(algo, batch)  # the critics' targets from imagined steps
    if cross_group:
        algo.write_next_target_actions(batch)
    return batch


def _control_losses(algo: MultiAgentDDPG, batch: TensorDictBase, actors: bool, actor_reg: float):
    """Every group's losses (the critics' alone on a delayed update), reduced with the
    importance weights of prioritized replay: the losses' outputs, the metrics and their sum."""
    weight = batch.get(PRIORITY_WEIGHT, None)  # importance weights of prioritized replay

    def reduce(x: torch.Tensor) -> torch.Tensor:  # [batch, N] -> scalar
        return x.mean() if weight is None else (x * weight.unsqueeze(-1)).mean()

    with algo.shared_passes():  # the GN embedding runs once per distinct input and parameters
        if actors:
            outs = {g: loss(batch) for g, loss in algo.loss_fns().items()}
        else:  # TD3's delayed policy update: the critics' loss alone
            outs = {g: _value_loss(loss, batch) for g, loss in algo.losses.items()}
        loss_value = sum(reduce(out["loss_value"]) for out in outs.values())
        metrics, total = {"train/loss_value": loss_value}, loss_value
        if actors:
            loss_actor = sum(reduce(out["loss_actor"]) for out in outs.values())
            metrics = {"train/loss_actor": loss_actor, **metrics}
            total = loss_actor + loss_value
        if actor_reg > 0 and actors:
            params = [_actor_param(algo, g, out, batch).square().mean() for g, out in outs.items()]
            metrics["train/actor_reg"] = sum(params)
            total = total + actor_reg * metrics["train/actor_reg"]
    return outs, metrics, total


def _model_losses(algo, optimizers, replayed: TensorDictBase, aux_weight: float, metrics, total):
    """``total`` with the GN's auxiliary state prediction and the dynamics model's one-step loss,
    both on the real transitions (their metrics added to ``metrics``)."""
    if aux_weight > 0 and algo.embedding is not None:
        pred, _ = algo.embedding.step(replayed)
        now, _, nxt = model_batch(algo, replayed)
        target, scale = nxt - now, algo.embedding.state_scale
        if scale is not None:  # in the units the predictor was trained in
            target = target / scale.to(target)
        metrics["train/loss_aux"] = (pred - target).square().mean()
        total = total + aux_weight * metrics["train/loss_aux"]
    if "model" in optimizers:  # the dynamics model's one-step loss on the real transitions
        metrics["train/model/loss"] = algo.dynamics.loss(*model_batch(algo, replayed))
        total = total + metrics["train/model/loss"]
    return total


def _check_finite(metrics: dict[str, torch.Tensor]) -> None:
    bad = [k for k, v in metrics.items() if not torch.isfinite(v)]
    if bad:
        shown = ", ".join(f"{k}={metrics[k].item()}" for k in bad)
        raise NonFiniteLossError(f"non-finite loss: {shown}")


def _step(optimizers, total: torch.Tensor, max_grad_norm: float, actors: bool) -> dict:
    """Backward, clip each parameter group, step (the actor optimizer only when ``actors``); the
    gradient norms before clipping, per optimizer and parameter group."""
    for opt in optimizers.values():
        opt.zero_grad(set_to_none=True)
    total.backward()
    norms = {name: [] for name in optimizers}  # before clipping, per parameter group
    for name, opt in optimizers.items():
        if name == "actor" and not actors:
            continue
        for group in opt.param_groups:
            norms[name].append(clip_grad_norm_(group["params"], max_grad_norm, foreach=True))
        opt.step()
    return norms


def _value_loss(loss, batch: TensorDictBase) -> dict[str, torch.Tensor]:
    """``loss_value`` and its metadata (``td_error``) of one group's loss, without its actor
    loss (eager even when the losses are compiled: the delayed updates' critic step)."""
    loss_value, metadata = loss.loss_value(batch)
    return {"loss_value": loss_value, **metadata}


def _actor_param(algo: MultiAgentDDPG, group: str, out, batch: TensorDictBase) -> torch.Tensor:
    """The actors' pre-activation outputs: from the actor loss's own pass where the loss gives
    them (:class:`~marl_gn.control.losses.OwnActionDDPGLoss`), else from a pass of their own."""
    param = out.get(ACTOR_PARAM_OUT, None)
    return algo.actor_param(group, batch) if param is None else param


def warm_up_dynamics(cfg, algo: MultiAgentDDPG, optimizers: dict, buffer) -> None:
    """``control.model.warmup_updates`` steps of the dynamics model alone on replayed batches
    (before the first update of the critics), clipped at ``control.max_grad_norm``."""
    if "model" not in optimizers:
        return
    opt = optimizers["model"]
    for _ in range(cfg.control.model.warmup_updates):
        loss = algo.dynamics.loss(*model_batch(algo, buffer.sample()))
        if not torch.isfinite(loss):
            raise NonFiniteLossError(f"non-finite loss: train/model/loss={loss.item()}")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        clip_grad_norm_(algo.dynamics.parameters(), cfg.control.max_grad_norm, foreach=True)
        opt.step()
