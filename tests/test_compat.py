"""Every private name of another library that marl_gn uses is reached in ``marl_gn/compat.py``,
and each use is tested here: when an upgrade changes one, the failing test names it.

The last test holds the rule: no library module reaches a private attribute that marl_gn does not
define itself, except through ``compat``.
"""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.objectives import DDPGLoss, LossModule, SoftUpdate

import marl_gn
from marl_gn import compat

UPGRADE = "changed in the installed version: update marl_gn/compat.py"


def _has(owner, name: str) -> None:
    assert hasattr(owner, name), f"{owner.__name__}.{name} {UPGRADE}"


def _ddpg_loss(**kwargs) -> DDPGLoss:
    torch.manual_seed(0)
    actor = TensorDictModule(nn.Linear(3, 2), in_keys=["observation"], out_keys=["action"])

    class Critic(nn.Module):
        def __init__(self):
            super().__init__()
            self.net = nn.Linear(5, 1)

        def forward(self, obs, action):
            return self.net(torch.cat([obs, action], -1))

    critic = TensorDictModule(
        Critic(), in_keys=["observation", "action"], out_keys=["state_action_value"]
    )
    return DDPGLoss(actor, critic, delay_actor=True, delay_value=True, **kwargs)


def _batch(n: int = 6) -> TensorDict:
    torch.manual_seed(1)
    return TensorDict(
        {
            "observation": torch.randn(n, 3),
            "action": torch.rand(n, 2),
            "next": {
                "observation": torch.randn(n, 3),
                "reward": torch.randn(n, 1),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
            },
        },
        [n],
    )


def test_foreach_lerp_is_a_lerp_of_every_pair():
    _has(torch, "_foreach_lerp_")
    targets, sources = [torch.zeros(3), torch.ones(2)], [torch.ones(3), torch.full((2,), 3.0)]
    expected = [t.lerp(s, 0.25) for t, s in zip(targets, sources, strict=True)]
    compat.foreach_lerp_(targets, sources, 0.25)
    for got, want in zip(targets, expected, strict=True):
        assert torch.equal(got, want)


def test_tensor_version_counts_in_place_changes():
    x = torch.zeros(3)
    before = compat.tensor_version(x)
    x.add_(1)
    assert compat.tensor_version(x) == before + 1, f"Tensor._version {UPGRADE}"
    y = x + 1  # a new tensor: its own counter
    assert compat.tensor_version(x) == before + 1 and compat.tensor_version(y) == 0


def test_is_dropout_knows_every_dropout_layer():
    for layer in (nn.Dropout(), nn.Dropout1d(), nn.AlphaDropout(), nn.FeatureAlphaDropout()):
        assert compat.is_dropout(layer), f"nn.modules.dropout._DropoutNd {UPGRADE}"
    assert not compat.is_dropout(nn.Linear(2, 2)) and not compat.is_dropout(nn.ReLU())


def test_flat_soft_update_moves_the_targets_as_soft_update_does():
    _has(SoftUpdate, "_step")
    assert list(inspect.signature(SoftUpdate._step).parameters) == ["self", "p_source", "p_target"]
    flat, plain = _ddpg_loss(), _ddpg_loss()
    updaters = compat.FlatSoftUpdate(flat, tau=0.1), SoftUpdate(plain, tau=0.1)
    for loss in (flat, plain):  # the online networks move away from the targets
        with torch.no_grad():
            for params in (loss.actor_network_params, loss.value_network_params):
                for p in params.values(True, True):
                    p.add_(0.5)
    for updater in updaters:
        updater.step()
    for name in ("target_actor_network_params", "target_value_network_params"):
        a, b = getattr(flat, name), getattr(plain, name)
        for x, y in zip(a.values(True, True), b.values(True, True), strict=True):
            assert torch.equal(x, y), name
    moved = next(iter(flat.target_actor_network_params.values(True, True)))
    assert not torch.equal(moved, next(iter(flat.actor_network_params.values(True, True))))


def test_priority_weight_reads_the_weights_only_where_the_loss_uses_them():
    _has(LossModule, "_maybe_get_priority_weight")
    td = _batch()
    td["priority_weight"] = torch.rand(6)
    assert compat.priority_weight(_ddpg_loss(use_prioritized_weights=False), td) is None
    got = compat.priority_weight(_ddpg_loss(use_prioritized_weights=True), td)
    assert torch.equal(got, td["priority_weight"]), (
        f"LossModule._maybe_get_priority_weight {UPGRADE}"
    )


def test_reduce_loss_reduces_as_the_loss_is_configured():
    _has(LossModule, "_reduce_loss")
    value, td = torch.arange(6.0), _batch()
    assert torch.equal(compat.reduce_loss(_ddpg_loss(reduction="none"), value, td, None), value)
    assert compat.reduce_loss(_ddpg_loss(reduction="mean"), value, td, None) == value.mean()
    assert compat.reduce_loss(_ddpg_loss(reduction="sum"), value, td, None) == value.sum()
    weights = torch.full((6,), 2.0)
    weighted = compat.reduce_loss(_ddpg_loss(reduction="none"), value, td, weights)
    assert torch.equal(weighted, 2 * value), f"LossModule._reduce_loss {UPGRADE}"


def test_clear_weakrefs_takes_tensordicts_and_parameter_names():
    _has(LossModule, "_clear_weakrefs")
    loss = _ddpg_loss()
    compat.clear_weakrefs(loss, _batch(), "value_network_params", "actor_network_params")


def test_detached_value_params_are_the_critic_without_a_gradient():
    _has(DDPGLoss, "_cached_detached_value_params")
    loss = _ddpg_loss()
    detached = compat.detached_value_params(loss)
    online = loss.value_network_params
    for x, y in zip(detached.values(True, True), online.values(True, True), strict=True):
        assert torch.equal(x, y) and not x.requires_grad and y.requires_grad


def test_ddpg_loss_actor_has_the_shape_the_own_action_loss_copies():
    """OwnActionDDPGLoss.loss_actor recomposes DDPGLoss.loss_actor from the helpers above
    (its equality where Q_i reads a_i alone: tests/control/test_losses.py)."""
    signature = inspect.signature(DDPGLoss.loss_actor)
    assert list(signature.parameters) == ["self", "tensordict"], f"DDPGLoss.loss_actor {UPGRADE}"
    loss, metadata = _ddpg_loss(reduction="none").loss_actor(_batch())
    assert loss.shape == (6,) and isinstance(metadata, dict), f"DDPGLoss.loss_actor {UPGRADE}"


def test_no_private_name_of_another_library_outside_compat():
    """An attribute ``x._name`` read in a library module is one marl_gn defines itself (a class,
    function, attribute or argument of its own), one of Python's documented underscore names, or
    it goes through ``compat``. Overrides of TorchRL's documented hooks (``EnvBase._step``,
    ``_reset``, ``_set_seed``) are definitions, not reads."""
    root = Path(marl_gn.__file__).parent
    trees = {p: ast.parse(p.read_text()) for p in sorted(root.rglob("*.py"))}
    defined = set()
    for tree in trees.values():
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                defined.add(node.name)
            elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
                defined.add(node.attr)
            elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                defined.add(node.id)
            elif isinstance(node, ast.arg):
                defined.add(node.arg)
    documented = {"_exit", "_current_frames"}  # os._exit, sys._current_frames
    reached = [
        f"{path.relative_to(root.parent)}:{node.lineno}: {ast.unparse(node)}"
        for path, tree in trees.items()
        if path.name != "compat.py"
        for node in ast.walk(tree)
        if isinstance(node, ast.Attribute)
        and node.attr.startswith("_")
        and not node.attr.startswith("__")
        and node.attr not in defined | documented
    ]
    assert not reached, "private names of other libraries, to move into compat:\n" + "\n".join(
        reached
    )


@pytest.mark.parametrize("name", compat.__all__)
def test_every_compat_name_is_documented(name):
    assert getattr(compat, name).__doc__, name
