r"""TD3 (Fujimoto et al. 2018) on the DDPG family's losses: twin critics, target policy smoothing.

With ``control.td3`` on, the target of agent ``i`` of group ``g`` is

.. math::
    y_i = r_i + \gamma (1 - d) \min_{k=1,2} Q'_{k,i}(s', \tilde a'), \qquad
    \tilde a' = \mathrm{clamp}\big(\mu'(o') + \mathrm{clip}(\epsilon, -c, c),
    \mathrm{low}, \mathrm{high}\big), \quad \epsilon \sim \mathcal N(0, \sigma^2),

both critics :math:`Q_1, Q_2` are regressed on it (the two squared errors summed), and the actor
loss reads :math:`Q_1`. The third change, delayed policy updates, is the update's
(:func:`~marl_gn.control.update.update_step`, ``control.td3.policy_delay``). With the ``maddpg``
view this is MATD3 (Ackermann et al. 2019).

Why not TorchRL's ``TD3Loss``: it stacks the parameters of the Q networks and maps the whole
critic over them with ``vmap``, which for ``gn_maddpg`` would make two GN embeddings (and map PyG's
scatter); its target reads the next state through the actor's input keys alone, which drops what a
MADDPG critic of several groups reads (every group's target action at ``t + 1``); and its actor
update is TorchRL's joint one. Its formulas are kept: the noise
``(randn * sigma).clamp(-c, c)``, the clamp to the action bounds, the minimum over the target
critics, the sum of the critics' losses, the priority as the larger squared TD error. The losses
here are ``DDPGLoss`` subclasses, so the actor update (``own``: :class:`OwnActionTD3Loss`,
``joint``: :class:`TD3DDPGLoss`), the TD(0) estimator, ``SoftUpdate`` and the keys stay TorchRL's
and the DDPG family's.

The twin is a second per-agent head on the first critic's input (:func:`~marl_gn.modules.
make_critic_head`): the view, and for ``gn_maddpg`` the GN embedding E, are computed once for
both, so both Q heads read the same E and the embedding stays one module in the critic
optimizer (trained by both critics' losses).
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from tensordict import TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torch import Tensor
from torchrl.envs.utils import step_mdp
from torchrl.objectives import DDPGLoss
from torchrl.objectives.utils import distance_loss

from marl_gn import keys
from marl_gn.compat import clear_weakrefs, priority_weight, reduce_loss
from marl_gn.config.control import ControlConfig
from marl_gn.control.losses import OwnActionDDPGLoss
from marl_gn.modules import CriticInput, agent_bounds, make_critic_head
from marl_gn.modules import keys as mkeys


class TargetSmoothing(TensorDictModuleBase):
    """TD3's target policy smoothing of one group's action, in place.

    .. math::
        a \\leftarrow \\mathrm{clamp}(a + \\mathrm{clip}(\\sigma \\epsilon, -c, c), low, high)

    Args:
        action_key (NestedKey): The action, e.g. ``("agents", "action")``.
        low (Tensor): Lower bound of one agent's action ``[act]``.
        high (Tensor): Upper bound ``[act]``.
        sigma (float): Standard deviation of the noise, in action units (positive).
        clip (float): Bound of the noise (positive).

    Shapes:
        - reads and writes ``action_key``: ``[*B, N, act]``
    """

    def __init__(self, action_key, low: Tensor, high: Tensor, *, sigma: float, clip: float):
        super().__init__()
        if sigma <= 0 or clip <= 0:
            raise ValueError(f"td3: target noise {sigma} and clip {clip} must be positive")
        self.in_keys = self.out_keys = [action_key]
        self.sigma, self.clip = float(sigma), float(clip)
        # not in the state_dict: they come from the environment's spec
        self.register_buffer("low", low.detach().clone(), persistent=False)
        self.register_buffer("high", high.detach().clone(), persistent=False)

    def noise(self, action: Tensor) -> Tensor:
        """Clipped Gaussian noise of ``action``'s shape (TorchRL's ``TD3Loss``)."""
        return (torch.randn_like(action) * self.sigma).clamp(-self.clip, self.clip)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get(self.in_keys[0])
        smoothed = (action + self.noise(action)).clamp(self.low, self.high)
        tensordict.set(self.out_keys[0], smoothed)
        return tensordict

    def extra_repr(self) -> str:
        return f"sigma={self.sigma}, clip={self.clip}"


class TD3DDPGLoss(DDPGLoss):
    """``DDPGLoss`` with TD3's twin critics and target policy smoothing (either or both).

    Args:
        actor_network, value_network: As ``DDPGLoss`` (``value_network`` is ``Q_1``; it writes
            the critic input that ``twin`` reads).
        twin (TensorDictModule | None): The second Q head, reading ``value_network``'s
            ``(group, "critic_input")`` and writing its own key; ``None``: one critic.
        smoothing (TargetSmoothing | None): The noise on the target actions; ``None``: none.
        **kwargs: As ``DDPGLoss``.

    With neither, it is ``DDPGLoss`` to the bit (tested). Its output is ``DDPGLoss``'s:
    ``loss_value`` (both critics' squared errors summed, per agent), ``td_error`` (the larger of
    the two, per agent), ``pred_value`` (``Q_1``), ``target_value`` (the clipped double-Q
    target), and ``loss_actor`` (from ``Q_1``).
    """

    twin_value_network: TensorDictModule
    twin_value_network_params: TensorDictParams
    target_twin_value_network_params: TensorDictParams

    def __init__(
        self,
        actor_network,
        value_network,
        *,
        twin: TensorDictModule | None = None,
        smoothing: TargetSmoothing | None = None,
        **kwargs,
    ) -> None:
        super().__init__(actor_network, value_network, **kwargs)
        self.smoothing = smoothing
        self.twin_key = None
        if twin is not None:
            self.convert_to_functional(twin, "twin_value_network", create_target_params=True)
            self.twin_key = twin.out_keys[0]
        else:
            self.twin_value_network = None

    def critic_params(self) -> list[Tensor]:
        """Every critic parameter leaf (``Q_1`` with its view and embedding, then ``Q_2``)."""
        params = list(self.value_network_params.values(True, True))
        if self.twin_key is not None:
            params += list(self.twin_value_network_params.values(True, True))
        return params

    def target_actions(self, next_td: TensorDictBase) -> TensorDictBase:
        """The target actors' actions at ``t + 1`` written into ``next_td``, smoothed."""
        with self.target_actor_network_params.to_module(
            self.actor_network, preserve_module_state=False
        ):
            self.actor_network(next_td)
        if self.smoothing is not None:
            self.smoothing(next_td)
        return next_td

    def next_value(self, tensordict: TensorDictBase) -> Tensor:
        """``min(Q_1', Q_2')`` at the (smoothed) target actions of ``t + 1``, ``[*B, N, 1]``;
        ``Q_1'`` alone without a twin."""
        next_td = step_mdp(tensordict, keep_other=False)  # as TorchRL's TD(0) estimator
        with torch.no_grad():
            self.target_actions(next_td)
            with self.target_value_network_params.to_module(
                self.value_network, preserve_module_state=False
            ):
                self.value_network(next_td)
            value = next_td.get(self.tensor_keys.state_action_value)
            if self.twin_key is not None:
                with self.target_twin_value_network_params.to_module(
                    self.twin_value_network, preserve_module_state=False
                ):
                    self.twin_value_network(next_td)
                value = torch.minimum(value, next_td.get(self.twin_key))
        return value

    def loss_value(self, tensordict: TensorDictBase) -> tuple[Tensor, dict]:
        weights = priority_weight(self, tensordict)
        td_copy = tensordict.select(*self.value_network.in_keys, strict=False).detach()
        with self.value_network_params.to_module(self.value_network, preserve_module_state=False):
            self.value_network(td_copy)
        preds = [td_copy.get(self.tensor_keys.state_action_value).squeeze(-1)]
        if self.twin_key is not None:  # reads the critic input that Q_1's pass wrote
            with self.twin_value_network_params.to_module(
                self.twin_value_network, preserve_module_state=False
            ):
                self.twin_value_network(td_copy)
            preds.append(td_copy.get(self.twin_key).squeeze(-1))
        target_value = self.value_estimator.value_estimate(
            tensordict, next_value=self.next_value(tensordict)
        ).squeeze(-1)
        losses = [distance_loss(p, target_value, loss_function=self.loss_function) for p in preds]
        loss_value = losses[0] if len(losses) == 1 else losses[0] + losses[1]
        errors = [(p - target_value).pow(2).detach() for p in preds]
        td_error = errors[0] if len(errors) == 1 else torch.maximum(errors[0], errors[1])
        if tensordict.device is not None:
            td_error = td_error.to(tensordict.device)
        tensordict.set(self.tensor_keys.priority, td_error, inplace=True)
        with torch.no_grad():
            metadata = {
                "td_error": td_error,
                "pred_value": preds[0],
                "target_value": target_value,
                "target_value_max": target_value.max(),
                "pred_value_max": preds[0].max(),
            }
        loss_value = reduce_loss(self, loss_value, tensordict, weights)
        clear_weakrefs(
            self,
            tensordict,
            "value_network_params",
            "target_value_network_params",
            "target_actor_network_params",
            "actor_network_params",
        )
        return loss_value, metadata


class OwnActionTD3Loss(TD3DDPGLoss, OwnActionDDPGLoss):
    """:class:`TD3DDPGLoss` with openai/maddpg's actor update
    (:class:`~marl_gn.control.losses.OwnActionDDPGLoss`): ``-Q_1`` at agent i's policy action
    and the other agents' replayed ones.

    Args:
        *args, **kwargs: As :class:`TD3DDPGLoss`, plus ``group`` (keyword-only).
    """


def td3_parts(
    cfg: ControlConfig,
    view: str | CriticInput,
    group: str,
    dims: Mapping[str, tuple[int, int, int]],
    action_leaf,
    embedding_dim: int,
    net: Mapping[str, int],
) -> dict[str, TensorDictModuleBase]:
    """The twin critic head and the target smoothing of ``cfg.td3`` for one group.

    Args:
        cfg (ControlConfig): The recipe's ``control`` section.
        view (str | CriticInput): The critic view (the twin reads the same input).
        group (str): The group.
        dims (Mapping[str, tuple[int, int, int]]): ``(n_agents, obs_dim, act_dim)`` per group.
        action_leaf (Bounded): The group's action spec (its box bounds the smoothed actions).
        embedding_dim (int): ``H`` of the GN embedding (a view that reads it), else 0.
        net (Mapping[str, int]): ``num_cells`` and ``depth`` of the critics.

    Returns:
        dict: ``twin`` and ``smoothing`` where on, the keyword arguments of
        :class:`TD3DDPGLoss`; empty when both are off.
    """
    t, parts = cfg.td3, {}
    if t.twin_critics:  # a second head on the first critic's input: one view, one E
        parts["twin"] = make_critic_head(
            view,
            group,
            dims=dims,
            share_params=cfg.share_params,
            embedding_dim=embedding_dim,
            out_leaf=mkeys.TWIN_STATE_ACTION_VALUE,
            **net,
        )
    if t.target_noise > 0:
        parts["smoothing"] = TargetSmoothing(
            keys.group_key(group, keys.ACTION),
            *agent_bounds(action_leaf),
            sigma=t.target_noise,
            clip=t.target_noise_clip,
        )
    return parts
