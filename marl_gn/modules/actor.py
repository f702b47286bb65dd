"""Per-agent actors mapped to the action bounds, and the per-agent MLP they use.

The actor of agent ``i`` is :math:`\\mu_i(o_i)` or, when the policy sees the GN embedding,
:math:`\\mu_i(o_i, E_i)`. Two action forms (``control.action``):

- ``tanh`` (default): :class:`TanhBounds`, the deterministic sample of TorchRL's ``TanhDelta``,
  maps :math:`\\tanh` onto the action box ``[low, high]`` (``[0, 1]^5`` for mpe2); exploration
  adds noise to it;
- ``gumbel_softmax`` (openai/maddpg): the network's 5 outputs are logits and the action is the
  Gumbel-softmax sample :math:`\\mathrm{softmax}(u - \\log(-\\log \\epsilon))`,
  :math:`\\epsilon \\sim U(0, 1)`, a soft one-hot vector, drawn while collecting and in the
  losses (reparameterized, as openai's ``act_pd.sample()``); evaluation (deterministic) takes
  :math:`\\mathrm{softmax}(u)`.

Example:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> from torchrl.data import Bounded
    >>> spec = Bounded(torch.zeros(5), torch.ones(5), (5,))
    >>> actor = make_actor("agents", obs_dim=18, action_spec=spec, n_agents=3, share_params=True)
    >>> td = actor(TensorDict({("agents", "observation"): torch.randn(4, 3, 18)}, [4]))
    >>> a = td["agents", "action"]
    >>> a.shape, bool(((a >= 0) & (a <= 1)).all())
    (torch.Size([4, 3, 5]), True)
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import Tensor, nn
from torchrl.modules.distributions.utils import safetanh_noeps

from marl_gn import keys
from marl_gn.modules import keys as mkeys
from marl_gn.modules.mlp import (  # noqa: F401 (re-exported)
    MultiAgentStackedMLP,
    WithAgentId,
    agent_mlp,
)

ACTION_FORMS = ("tanh", "gumbel_softmax")
"""``control.action``: how the network's output becomes an action."""


class GumbelSoftmax(nn.Module):
    """Logits to a soft one-hot action: a Gumbel-softmax sample (temperature 1), or the softmax.

    It samples under TorchRL's exploration types ``RANDOM`` and unset (collection, losses), as
    TorchRL's noise modules act, and returns ``softmax(logits)`` under ``DETERMINISTIC``.

    Example:
        >>> from torchrl.envs.utils import ExplorationType, set_exploration_type
        >>> logits = torch.zeros(2, 5)
        >>> with set_exploration_type(ExplorationType.DETERMINISTIC):
        ...     GumbelSoftmax()(logits)[0]
        tensor([0.2000, 0.2000, 0.2000, 0.2000, 0.2000])
        >>> torch.allclose(GumbelSoftmax()(logits).sum(-1), torch.ones(2))
        True
    """

    def forward(self, logits: Tensor) -> Tensor:
        from torchrl.envs.utils import ExplorationType, exploration_type

        if exploration_type() == ExplorationType.DETERMINISTIC:
            return logits.softmax(-1)
        u = torch.rand_like(logits).clamp(1e-10, 1 - 1e-7)
        return (logits - torch.log(-torch.log(u))).softmax(-1)


class TanhBounds(nn.Module):
    """The action of TorchRL's ``TanhDelta`` on ``[low, high]``, without building a distribution.

    A ``ProbabilisticActor`` with ``TanhDelta`` builds the distribution object on every call and
    takes its sample; for a delta the sample is a function of the parameter, and this module
    computes it with the same operations in the same order, so the actions and their gradients are
    the same bit for bit (``tests/modules/test_actor.py``)::

        loc = p + (high - low) / 2 + low
        action = (high + low) / 2 + (high - low) / 2 * tanh(loc)

    (TorchRL 0.14 shifts ``p`` by ``(high - low) / 2 + low`` before the tanh, for every box: its
    test of a non-trivial box reads the function ``is_compiling`` as true, so ``[-1, 1]`` is
    shifted too, ``p + 1 - 1``; this module does the same, and the test against TorchRL's sample
    covers ``[-1, 1]``. With ``safe``, TorchRL's ``safetanh_noeps`` keeps the tanh off +-1 by the
    dtype's resolution.) Under ``ExplorationType.RANDOM`` the actions are the same too; only
    there TorchRL draws the delta's sample without a gradient, where this module keeps one (the
    losses run under the default type, with gradients in both).

    The bounds follow the module (``.to``, ``.double()``) and, where it was not moved, the
    input's device. They are plain tensors, not buffers, so ``to_empty`` would leave them
    uninitialized: build the module on its device instead.

    Args:
        low (Tensor): Lower bound ``[act]``.
        high (Tensor): Upper bound ``[act]``, above ``low``.
        safe (bool, default True): TorchRL's safe tanh; ``False`` for ``torch.tanh``.

    Example:
        >>> head = TanhBounds(torch.zeros(2), torch.ones(2))
        >>> head(torch.tensor([[-0.5, 30.0]]))
        tensor([[0.5000, 1.0000]])
    """

    def __init__(self, low: Tensor, high: Tensor, *, safe: bool = True) -> None:
        super().__init__()
        if not bool((high > low).all()):
            raise ValueError(f"action bounds: high {high.tolist()} must exceed low {low.tolist()}")
        self.safe = safe
        # Plain attributes, not buffers: TorchRL's losses gather every buffer into their parameter
        # TensorDicts (and checkpoints), and the bounds come from the environment's spec, as
        # TanhDelta's do. `_apply` moves them with the module.
        self.low, self.shift, self.mid = low.clone(), (high - low) / 2, (high + low) / 2

    def bounds(self) -> tuple[Tensor, Tensor, Tensor]:
        """``(low, (high - low) / 2, (high + low) / 2)``, as used in :meth:`forward`."""
        return self.low, self.shift, self.mid

    def _apply(self, fn, recurse: bool = True):
        self.low, self.shift, self.mid = (fn(t) for t in self.bounds())
        return super()._apply(fn, recurse)

    def forward(self, param: Tensor) -> Tensor:
        if param.device != self.low.device:  # e.g. a TorchRL loss moved, not this module
            self.low, self.shift, self.mid = (t.to(param.device) for t in self.bounds())
        loc = param + self.shift + self.low
        y = safetanh_noeps(loc) if self.safe else loc.tanh()
        return self.mid + self.shift * y


class Concat(nn.Module):
    """Concatenate its inputs along the last dimension (the feature dimension)."""

    def forward(self, *xs: Tensor) -> Tensor:
        return torch.cat(xs, dim=-1)


class ConcatNormalized(Concat):
    """:class:`Concat` with the last input through ``norm`` first: the policy's view of the
    hidden graph of ``t - 1``, mapped as the embedding is (:class:`~marl_gn.modules.EmbeddingNorm`).

    Args:
        norm (nn.Module): The map of the last input (no parameters of its own to train).
    """

    def __init__(self, norm: nn.Module) -> None:
        super().__init__()
        self.norm = norm

    def forward(self, *xs: Tensor) -> Tensor:
        return super().forward(*xs[:-1], self.norm(xs[-1]))


def agent_bounds(action_spec) -> tuple[Tensor, Tensor]:
    """``(low, high)`` of one agent's action, ``[act]``, from a group's action leaf spec."""
    low, high = action_spec.space.low, action_spec.space.high
    return low.reshape(-1, low.shape[-1])[0], high.reshape(-1, high.shape[-1])[0]


def make_actor(
    group: str,
    *,
    obs_dim: int,
    action_spec,
    n_agents: int,
    share_params: bool,
    embedding_dim: int = 0,
    embedding_key: str = mkeys.EMBEDDING,
    embedding_norm: nn.Module | None = None,
    obs_key: str | None = None,
    action: str = "tanh",
    num_cells: int = 64,
    depth: int = 2,
    layer_norm: bool = False,
    agent_id: bool = False,
    safe_tanh: bool = True,
) -> TensorDictSequential:
    """Deterministic actor of one group: per-agent MLP, then :class:`TanhBounds` onto the bounds.

    Args:
        group (str): Group name, e.g. ``"agents"``.
        obs_dim (int): Observation size per agent.
        action_spec (Bounded): The group's action leaf spec (``env.action_spec[group, "action"]``).
        n_agents (int): Agents in the group.
        share_params (bool): One policy network for every agent of the group.
        embedding_dim (int, default 0): Size of ``E_i`` read from ``(group, embedding_key)``;
            ``0`` for a policy on ``o_i`` alone.
        embedding_key (str, default "embedding"): The leaf of the embedding the policy reads;
            ``"gn_hidden"`` for the hidden graph of ``t - 1`` (the policy of an embedding on
            actions, which cannot read ``E_t``: that needs its own action).
        embedding_norm (nn.Module | None): A map of the embedding before the policy reads it
            (:class:`ConcatNormalized`): the :class:`~marl_gn.modules.EmbeddingNorm` of the GN
            embedding for ``"gn_hidden"``, which the environment carries unmapped; ``None`` reads
            it as it is.
        obs_key (str, optional): The per-agent leaf the policy reads under ``group``; default
            ``"observation"`` (``"local_observation"`` for :class:`LocalObservation`).
        action (str, default "tanh"): ``tanh`` or ``gumbel_softmax`` (:data:`ACTION_FORMS`);
            ``gumbel_softmax`` needs the action box ``[0, 1]`` (mpe2).
        num_cells (int, default 64): Hidden width.
        depth (int, default 2): Hidden layers.
        layer_norm (bool, default False): ``LayerNorm`` in the MLP (:func:`agent_mlp`).
        agent_id (bool, default False): The agent's one-hot index appended to its input
            (:class:`WithAgentId`, with ``share_params``).
        safe_tanh (bool, default True): :class:`TanhBounds`' ``safe`` (TorchRL's safe tanh,
            kept off +-1); ``False`` for a plain tanh.

    Returns:
        TensorDictSequential: Reads ``(group, obs_key)`` (and ``(group, "embedding")``),
        writes ``(group, "actor_param")`` and ``(group, "action")``.

    Shapes:
        - observation: ``[*B, N, obs_dim]``; embedding: ``[*B, N, embedding_dim]``
        - action: ``[*B, N, act]`` within ``[low, high]``
    """
    obs_key = keys.group_key(group, obs_key or keys.OBSERVATION)
    param_key = keys.group_key(group, mkeys.ACTOR_PARAM)
    low, high = agent_bounds(action_spec)
    net = agent_mlp(
        obs_dim + embedding_dim,
        low.numel(),
        n_agents=n_agents,
        share_params=share_params,
        num_cells=num_cells,
        depth=depth,
        layer_norm=layer_norm,
        agent_id=agent_id,
    )
    steps: list[TensorDictModule] = []
    if embedding_dim:
        input_key = keys.group_key(group, mkeys.ACTOR_INPUT)
        in_keys = [obs_key, keys.group_key(group, embedding_key)]
        concat = Concat() if embedding_norm is None else ConcatNormalized(embedding_norm)
        steps.append(TensorDictModule(concat, in_keys=in_keys, out_keys=[input_key]))
        obs_key = input_key
    steps.append(TensorDictModule(net, in_keys=[obs_key], out_keys=[param_key]))
    if action not in ACTION_FORMS:
        raise ValueError(f"action: unknown {action!r}; choose one of {ACTION_FORMS}")
    if action == "gumbel_softmax":
        if not (bool((low == 0).all()) and bool((high == 1).all())):
            raise ValueError(
                f"action: gumbel_softmax gives soft one-hot actions in [0, 1]; this action box "
                f"is [{low.tolist()}, {high.tolist()}]"
            )
        out = keys.group_key(group, keys.ACTION)
        return TensorDictSequential(
            *steps, TensorDictModule(GumbelSoftmax(), in_keys=[param_key], out_keys=[out])
        )
    head = TensorDictModule(
        TanhBounds(low, high, safe=safe_tanh),
        in_keys=[param_key],
        out_keys=[keys.group_key(group, keys.ACTION)],
    )
    return TensorDictSequential(*steps, head)
