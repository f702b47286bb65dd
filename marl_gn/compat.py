"""Every private name of another library (torch, TorchRL, mpe2, wandb_workspaces) that marl_gn
relies on, in one module.

Where a library offers no public way to do what the code needs, the private name is reached here
and nowhere else, each use behind a small function with a test (``tests/test_compat.py``) that
fails by name when the library changes it. An upgrade of torch or torchrl then breaks this file's
tests with a clear message, not a learner deep in an update.

=============================================  ====================================================
use                                            why no public name
=============================================  ====================================================
:func:`foreach_lerp_` (``torch._foreach_lerp_``)  one fused lerp over every target leaf (the soft
                                                  update); torch has no public ``foreach`` API
:func:`tensor_version` (``Tensor._version``)      the in-place version counter that tells a shared
                                                  GN pass its inputs are unchanged
:func:`is_dropout` (``_DropoutNd``)               one test for every dropout layer (random, so not
                                                  stacked per agent)
:class:`FlatSoftUpdate` (``SoftUpdate._step``)    TorchRL's per-network update hook, overridden to
                                                  lerp the leaves instead of TensorDicts
:func:`priority_weight`, :func:`reduce_loss`,     the steps of ``DDPGLoss.loss_actor`` and
:func:`clear_weakrefs`,                           ``loss_value``, which the own-action and TD3
:func:`detached_value_params`                     losses recompose (``LossModule``'s protected
                                                  helpers)
``MultiAgentMLP._empty_net``,                     the per-agent MLP computed as batched matrix
``_pre_forward_check``                            products on TorchRL's own parameters
(:func:`multiagent_mlp_net`, :func:`multiagent_mlp_check`)
:func:`mpe2_world_step`                           mpe2's world step for every agent at once
(``SimpleEnv._execute_world_step``)
:func:`workspace_model` (``Workspace._to_model``)  wandb_workspaces' serializer of a workspace
=============================================  ====================================================
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from torch import Tensor, nn
from torchrl.objectives import LossModule, SoftUpdate

__all__ = [
    "FlatSoftUpdate",
    "clear_weakrefs",
    "detached_value_params",
    "foreach_lerp_",
    "is_dropout",
    "mpe2_world_step",
    "multiagent_mlp_check",
    "multiagent_mlp_net",
    "priority_weight",
    "reduce_loss",
    "tensor_version",
    "workspace_model",
]


def foreach_lerp_(targets: Sequence[Tensor], sources: Sequence[Tensor], weight: float) -> None:
    """``target.lerp_(source, weight)`` for every pair, in one fused call
    (``torch._foreach_lerp_``, as torch's optimizers use it)."""
    torch._foreach_lerp_(list(targets), list(sources), weight)


def is_dropout(module: nn.Module) -> bool:
    """Whether ``module`` is one of torch's dropout layers (``nn.modules.dropout._DropoutNd``,
    the base of ``Dropout``, ``Dropout1d..3d``, ``AlphaDropout``, ``FeatureAlphaDropout``)."""
    return isinstance(module, nn.modules.dropout._DropoutNd)


def tensor_version(tensor: Tensor) -> int:
    """The version counter of ``tensor`` (``Tensor._version``): it grows with every in-place
    change, so an unchanged counter means unchanged values."""
    return tensor._version


class FlatSoftUpdate(SoftUpdate):
    """TorchRL's ``SoftUpdate`` that moves the targets with one :func:`foreach_lerp_` over the
    parameter leaves.

    ``SoftUpdate`` lerps ``target.data`` towards ``source.data`` as TensorDicts, which builds and
    locks two new TensorDicts per network on every step (about 1 ms of a 20 ms update at N = 3).
    The same ``lerp`` over the same leaves, the same numbers bit for bit; the checks and the
    state of ``SoftUpdate`` are unchanged. It overrides ``SoftUpdate._step(p_source, p_target)``,
    the hook ``step`` calls per network.
    """

    _orders_checked = False  # the lerp pairs the leaves by position: checked on the first step

    def _step(self, p_source, p_target) -> None:
        if not isinstance(p_source, TensorDictBase):
            return super()._step(p_source, p_target)
        if not self._orders_checked:
            if list(p_source.keys(True, True)) != list(p_target.keys(True, True)):
                raise RuntimeError("soft update: online and target parameters differ in order")
            self._orders_checked = True
        sources = [x.data for x in p_source.values(True, True)]
        targets = [x.data for x in p_target.values(True, True)]
        foreach_lerp_(targets, sources, 1 - self.eps)


def multiagent_mlp_net(mlp) -> nn.Module:
    """The parameter-free network that TorchRL's ``MultiAgentMLP`` runs its stacked parameters
    through (``MultiAgentMLP._empty_net``): its layers, in order, name the ``params`` entries."""
    return mlp._empty_net


def multiagent_mlp_check(mlp, x: Tensor) -> Tensor:
    """``MultiAgentMLP``'s check of its input's agent dimension (``_pre_forward_check``), which
    also broadcasts a centralized input; returns the input to run."""
    return mlp._pre_forward_check(x)


def mpe2_world_step(raw) -> None:
    """One physics step of an mpe2 ``SimpleEnv`` with its ``current_actions`` set
    (``SimpleEnv._execute_world_step``: actions to forces, the world's step, the rewards), without
    PettingZoo's per-agent turn-taking."""
    raw._execute_world_step()


def workspace_model(workspace):
    """The pydantic view of a ``wandb_workspaces`` workspace that its ``save()`` sends
    (``Workspace._to_model()``; the package has no public serializer)."""
    return workspace._to_model()


def priority_weight(loss: LossModule, tensordict: TensorDictBase) -> Tensor | None:
    """The importance weights of prioritized replay that ``loss`` applies to ``tensordict``
    (``None`` when it applies none): ``LossModule._maybe_get_priority_weight``."""
    return loss._maybe_get_priority_weight(tensordict)


def reduce_loss(
    loss: LossModule, value: Tensor, tensordict: TensorDictBase, weights: Tensor | None
) -> Tensor:
    """``value`` reduced as ``loss`` reduces its terms (its ``reduction``, masks and weights):
    ``LossModule._reduce_loss``."""
    return loss._reduce_loss(value, tensordict=tensordict, weights=weights)


def clear_weakrefs(loss: LossModule, *tds) -> None:
    """``LossModule._clear_weakrefs``: under ``torch.compile``, the references of ``tds``
    (TensorDicts or names of the loss's parameter TensorDicts) cleared after a loss term."""
    loss._clear_weakrefs(*tds)


def detached_value_params(loss: LossModule) -> TensorDictBase:
    """The value network's parameters, detached and cached as ``DDPGLoss.loss_actor`` reads
    them (``DDPGLoss._cached_detached_value_params``): the actor loss trains no critic."""
    return loss._cached_detached_value_params
