"""The actor update of openai/maddpg as a TorchRL ``DDPGLoss``: only agent i's action from the
policy, every other agent's from the replay buffer.

In openai/maddpg (``maddpg/trainer/maddpg.py``, ``p_train``) agent ``i``'s policy loss is
:math:`-Q_i(o_1..o_N, a_1..a_i^\\mu..a_N)` with :math:`a_i^\\mu = \\mu_i(o_i)` and every
:math:`a_j, j \\ne i`, replayed. TorchRL's ``DDPGLoss`` on a multi-agent actor recomputes the
actions of all agents of the group with the current actors (BenchMARL's and TorchRL's MADDPG do
this), so :math:`Q_i`'s gradient also reaches the actors of the other agents. The recipe setting
``control.actor_update`` chooses: ``own`` (openai/maddpg, :class:`OwnActionDDPGLoss`) or
``joint`` (TorchRL's ``DDPGLoss``).

The critic views read the own action from ``(group, "policy_action")`` when it is there
(:class:`~marl_gn.modules.critic.CriticView`); the value loss and the TD target are those of
``DDPGLoss`` in both cases.
"""

from __future__ import annotations

from tensordict import TensorDictBase
from torchrl.objectives import DDPGLoss

from marl_gn import keys
from marl_gn.compat import clear_weakrefs, detached_value_params, priority_weight, reduce_loss
from marl_gn.config.algorithms import ACTOR_UPDATE_NAMES
from marl_gn.modules import keys as mkeys

ACTOR_UPDATES = ACTOR_UPDATE_NAMES
"""``control.actor_update``: :class:`OwnActionDDPGLoss` (``own``) or ``DDPGLoss`` (``joint``)."""

ACTOR_PARAM_OUT = "actor_param"
"""Key of :class:`OwnActionDDPGLoss`'s output with the actors' pre-activation outputs."""


class OwnActionDDPGLoss(DDPGLoss):
    """``DDPGLoss`` whose actor loss evaluates ``Q_i`` at agent i's policy action and the other
    agents' replayed actions.

    Args:
        *args, **kwargs: As ``DDPGLoss``.
        group (str): The group whose actors this loss trains (keyword-only).

    The actor writes ``(group, "action")``; this loss moves that to ``(group, "policy_action")``
    and puts the replayed actions back, so that the critic sees both. Its output also holds
    ``"actor_param"``, the actors' pre-activation outputs of that same pass ``[*B, N, act]``, from
    which the update computes the actor regularization, as openai/maddpg's ``p_reg`` reads the
    ``flatparam`` of the policy pass of its loss (one actor pass per update, not two).
    """

    def __init__(self, *args, group: str, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.group = group
        self._action = keys.group_key(group, keys.ACTION)
        self._policy_action = keys.group_key(group, mkeys.POLICY_ACTION)
        self._actor_param = keys.group_key(group, mkeys.ACTOR_PARAM)

    def loss_actor(self, tensordict: TensorDictBase):
        weights = priority_weight(self, tensordict)
        td_copy = tensordict.select(
            *self.actor_in_keys, *self.value_exclusive_keys, self._action, strict=False
        ).detach()
        replayed = td_copy.get(self._action)
        with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            td_copy = self.actor_network(td_copy)
        param = td_copy.get(self._actor_param)
        td_copy.set(self._policy_action, td_copy.get(self._action))
        td_copy.set(self._action, replayed)
        with detached_value_params(self).to_module(self.value_network, preserve_module_state=False):
            td_copy = self.value_network(td_copy)
        loss_actor = -td_copy.get(self.tensor_keys.state_action_value).squeeze(-1)
        loss_actor = reduce_loss(self, loss_actor, tensordict, weights)
        clear_weakrefs(
            self,
            tensordict,
            loss_actor,
            "value_network_params",
            "target_value_network_params",
            "target_actor_network_params",
            "actor_network_params",
        )
        return loss_actor, {ACTOR_PARAM_OUT: param}
