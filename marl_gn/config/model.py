"""Recipe settings of the dynamics model and value expansion (``control.model``) and their checks.

See :mod:`marl_gn.control.expansion` and docs/control.md, "A world model in the critics' targets".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from marl_gn.config.fields import setting

MODEL_TASKS = ("simple_spread", "simple_tag")
"""Tasks whose observations and rewards follow from node states and landmarks alone
(``marl_gn.envs.imagined.IMAGINED_TASKS``, which a test holds equal)."""
MODEL_BACKENDS = ("pettingzoo", "torch")
"""Backends of mpe2's semantics, which the task code of the torch backend reproduces."""


@dataclass
class ModelConfig:
    """A learnt model of the agents' dynamics and model-based value expansion (MVE, Feinberg et
    al. 2018), the paper's future work: the critics' TD target from an imagined rollout. Off by
    default (``kind: none``)."""

    kind: Literal["none", "gn", "in", "mlp", "simulator"] = "none"
    """The dynamics: ``none`` (no model); a next-state model on every agent's ``[node_state,
    action]`` trained online on the replay buffer, the GN module of Fig. 2 (``gn``), an
    Interaction Network (``in``) or an MLP (``mlp``), the classes and loss of ``marl-gn
    predict``; or ``simulator``, the torch simulator's own step (the exact model: the upper bound
    of what a learnt one can give)."""
    horizon: int = setting(0, ge=0)
    """Imagined steps H of the target: ``y = r_t + sum_{k=1..H} gamma^k r_{t+k}^ +
    gamma^(H+1) Q'(s_{t+H+1}^, mu'(s_{t+H+1}^))``, the target policies rolled forward in the model
    from the real next state, with observations and rewards from the task's own code on the
    predicted node states and the episode's landmarks; cut at the episode's end as the model-free
    target is (no bootstrap after a termination, the last state's after a truncation). 0: the
    model-free target (a learnt model is still trained and its errors logged)."""
    checkpoint: str | None = None
    """A state predictor of ``marl-gn predict`` (``predictor.pt``) to start from; its model must
    be ``kind``. Null: a new model (``hidden_size``, ``num_layers``)."""
    train: bool = True
    """Train the model on every update's batch (one Adam step at ``lr``); false keeps a loaded
    ``checkpoint`` fixed."""
    lr: float = setting(1e-3, gt=0)
    """Adam learning rate of the model (the paper's predictors: 1e-3)."""
    warmup_updates: int = setting(0, ge=0)
    """Model-only updates on replayed batches before the first update of the critics, so that the
    first imagined targets come from a model that has seen the warm-up data."""
    hidden_size: int = setting(32, ge=1)
    """Width of a new model's MLPs (and the GN module's hidden size)."""
    num_layers: int = setting(2, ge=1)
    """Layers of a new model's MLPs."""


def model_problems(cfg) -> list[tuple[str, str]]:
    """``(key, message)`` of the ``control.model`` settings of a ``RecipeConfig`` that do not fit
    the others (the schema imports this module: ``cfg`` is not annotated)."""
    c, m, e = cfg.control, cfg.control.model, cfg.env
    problems = []
    if m.kind == "none":
        if m.horizon > 0:
            problems.append(
                ("control.model.horizon", f"{m.horizon} needs a model: set control.model.kind")
            )
        if m.checkpoint:
            problems.append(("control.model.checkpoint", "needs control.model.kind gn, in or mlp"))
        return problems
    if e.task not in MODEL_TASKS:
        problems.append(
            (
                "control.model.kind",
                f"imagined steps need a task whose observations and rewards follow from node "
                f"states and landmarks alone ({', '.join(MODEL_TASKS)}), not {e.task}",
            )
        )
    if e.backend not in MODEL_BACKENDS:
        problems.append(
            (
                "control.model.kind",
                f"the imagined observations and rewards are mpe2's ({', '.join(MODEL_BACKENDS)} "
                f"backends); {e.backend} has its own semantics",
            )
        )
    if m.kind == "simulator" and (m.checkpoint or not m.train):
        key = "control.model.checkpoint" if m.checkpoint else "control.model.train"
        problems.append((key, "the simulator is exact: nothing to load or train"))
    if not m.train and not m.checkpoint and m.kind != "simulator":
        problems.append(
            ("control.model.train", "false keeps the model fixed and needs a checkpoint")
        )
    if c.n_step > 1:
        problems.append(
            (
                "control.model.kind",
                "the model learns from, and expands the target at, the real next state, which "
                "control.n_step > 1 replaces by a later one; set one of the two",
            )
        )
    return problems
