r"""Learning-rate schedules over a training's updates (``control.lr_schedule``).

After :math:`u` of the run's :math:`U` planned updates (:func:`planned_updates`) every learning
rate of every optimizer is the recipe's rate times

.. math::
    \lambda(u) = 1 - (1 - f) \frac{u}{U} \quad \text{(linear)}, \qquad
    \lambda(u) = f + (1 - f) \frac{1 + \cos(\pi u / U)}{2} \quad \text{(cosine)}

(:math:`u \le U`; :math:`f` = ``control.lr_end_factor``): update :math:`u = 0` uses the full
rate, and the rate after the last update is :math:`f` times it. A PyTorch ``LambdaLR`` per
optimizer applies it (one factor for all its parameter groups, the GN module's own
``embedding.lr`` included); its state goes into checkpoints, so a resumed run continues on the
same rates. ``constant`` builds no scheduler.

Example:
    >>> [round(lr_factor("linear", u, 4, 0.2), 2) for u in range(5)]
    [1.0, 0.8, 0.6, 0.4, 0.2]
    >>> [round(lr_factor("cosine", u, 2, 0.0), 2) for u in range(3)]
    [1.0, 0.5, 0.0]
"""

from __future__ import annotations

import math

import torch
from torch.optim.lr_scheduler import LambdaLR

LR_SCHEDULES = ("constant", "linear", "cosine")
"""``control.lr_schedule``."""


def lr_factor(schedule: str, update: int, total: int, end_factor: float) -> float:
    """:math:`\\lambda(u)` of ``schedule`` after ``update`` of ``total`` updates (module doc)."""
    if schedule not in LR_SCHEDULES:
        raise ValueError(f"lr_schedule: unknown {schedule!r}; choose one of {LR_SCHEDULES}")
    if schedule == "constant" or total <= 0:
        return 1.0
    progress = min(update, total) / total
    if schedule == "linear":
        return 1.0 - (1.0 - end_factor) * progress
    return end_factor + (1.0 - end_factor) * (1.0 + math.cos(math.pi * progress)) / 2


def planned_updates(cfg) -> int:
    """Gradient updates the recipe's training makes: ``control.updates_per_batch`` after every
    batch from the first at which ``control.warmup_frames`` and ``control.batch_size`` frames are
    collected, up to ``control.total_frames``.

    Example:
        >>> from marl_gn.config import load_recipe
        >>> planned_updates(load_recipe({}))  # openai/maddpg: 15,000 batches, 256 of warm-up
        14745
    """
    c = cfg.control
    batches = math.ceil(c.total_frames / c.frames_per_batch)
    first = max(
        1,
        math.ceil(c.warmup_frames / c.frames_per_batch),
        math.ceil(c.batch_size / c.frames_per_batch),
    )
    return c.updates_per_batch * max(0, batches - first + 1)


def build_schedulers(cfg, optimizers: dict[str, torch.optim.Optimizer]) -> dict[str, LambdaLR]:
    """One ``LambdaLR`` per optimizer for ``control.lr_schedule`` (none for ``constant``);
    step each after every update."""
    c = cfg.control
    if c.lr_schedule == "constant":
        return {}
    total = planned_updates(cfg)

    def factor(update: int) -> float:
        return lr_factor(c.lr_schedule, update, total, c.lr_end_factor)

    return {name: LambdaLR(opt, factor) for name, opt in optimizers.items()}


def rebase(scheduler: LambdaLR) -> None:
    """Take the optimizer's current rates as the schedule's base rates, at its current step.

    A resumed run's recipe may change ``control.actor_lr`` and ``critic_lr``: the restored
    scheduler goes on from its step with the new rates times the same factor.
    """
    groups = scheduler.optimizer.param_groups
    scheduler.base_lrs = [g["lr"] for g in groups]
    for group, base, fn in zip(groups, scheduler.base_lrs, scheduler.lr_lambdas, strict=True):
        group["initial_lr"] = base
        group["lr"] = base * fn(scheduler.last_epoch)
    scheduler._last_lr = [g["lr"] for g in groups]
