"""The GN embedding E as a TensorDict module: the recurrent GN module of Fig. 2 over all agents.

Every agent of every group is a node of one graph: fully connected (the paper), or each agent
receiving from its ``k`` nearest agents, rebuilt from the positions at every step (``graph="knn"``:
``N k`` edges instead of ``N (N - 1)``, for many agents); edges may carry the sender's position
relative to the receiver and their distance (``edge_features``). One call is one time step of the
GN module:

.. math::
    (y^t, h^t) = \\mathrm{GN}(x^t, h^{t-1}), \\qquad E_i^t = h_i^t

Two kinds, as in the paper, told apart by the model's input size:

- **node states**, :math:`x_i^t` = ``(group, "node_state")`` = ``[vx, vy, x, y]`` (a model
  trained to predict an expert's action, or a new one trained with the critic);
- **node states and actions**, :math:`x_i^t = [s_i^t, a_i^t]` (a model trained to predict the
  next state, the paper's first task): :math:`E^t` then depends on every agent's action at
  :math:`t`, the joint-action information MADDPG's critic gets from the concatenation, at a fixed
  size. In the actor loss of openai/maddpg (``(group, "policy_action")`` present, see
  :class:`~marl_gn.control.losses.OwnActionDDPGLoss`) agent ``i``'s :math:`E_i` is computed with
  its own action from the policy and every other agent's replayed one: one batched pass over
  ``N`` copies of the graph, copy ``i`` differing at node ``i``.

The hidden graph is carried in the TensorDict the way TorchRL carries RNN states: the module reads
``(group, "gn_hidden")`` (:math:`h^{t-1}`) and writes ``("next", group, "gn_hidden")``
(:math:`h^t`), the environment step moves it to the root for ``t + 1``, and
:func:`gn_hidden_primer` puts zeros there at every reset. Each replay-buffer transition therefore
holds the hidden graph it was computed from, and the critic recomputes :math:`E` from
``node_state`` and ``gn_hidden`` (with gradients in ``joint`` and ``finetune`` modes).

A policy that reads :math:`E_i` (``make_actor(..., embedding_dim=H)``) runs the module first and
reads the embedding through :func:`detach_embedding`, so that only the critic loss trains the GN
module: ``TensorDictSequential(gn, detach_embedding("agents"), actor)``.

Example:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> from marl_gn.graph import GNModule
    >>> gn = GNEmbedding(GNModule(4, 4), {"agents": 3})
    >>> td = TensorDict({("agents", "node_state"): torch.randn(2, 3, 4),
    ...                  ("agents", "gn_hidden"): torch.zeros(2, 3, 8)}, [2])
    >>> td = gn(td)
    >>> td["agents", "embedding"].shape
    torch.Size([2, 3, 8])
    >>> torch.equal(td["agents", "embedding"], td["next", "agents", "gn_hidden"])
    True

With ``normalize`` (:class:`~marl_gn.modules.embedding_norm.EmbeddingNorm`) the embedding the
actors and critics read is mapped, the hidden graph carried to ``t + 1`` is not:

    >>> from marl_gn.modules.embedding_norm import EmbeddingNorm
    >>> gn = GNEmbedding(GNModule(4, 4), {"agents": 3}, normalize=EmbeddingNorm("layernorm", 8))
    >>> td = gn(td)
    >>> torch.equal(td["agents", "embedding"], td["next", "agents", "gn_hidden"])
    False
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer

from marl_gn import keys
from marl_gn.compat import tensor_version
from marl_gn.graph import GNModule
from marl_gn.modules import keys as mkeys
from marl_gn.modules.embedding_norm import EmbeddingNorm
from marl_gn.modules.graphs import EDGE_FEATURES, EMBEDDING_GRAPHS, agent_edges


@dataclass
class _Pass:
    """One call of the GN module inside :meth:`GNEmbedding.shared_passes`."""

    sources: list[torch.Tensor]  # the TensorDict's input tensors (held: their memory stays theirs)
    versions: list[int]  # of the sources: an in-place change makes a new input
    params: list[torch.Tensor]  # the module's parameters at the call (after a functional swap)
    param_versions: list[int]
    result: tuple[torch.Tensor, torch.Tensor]
    grad: bool  # computed with gradients towards ``params``


def _same(a: torch.Tensor, b: torch.Tensor) -> bool:
    return (
        a.data_ptr() == b.data_ptr()
        and a.shape == b.shape
        and a.stride() == b.stride()
        and a.dtype == b.dtype
    )


class GNEmbedding(TensorDictModuleBase):
    """Per-agent GN embedding ``E`` from every agent's node state, recurrent over time.

    Args:
        model (GNModule): The GN module; called ``out, hidden = model(x, hidden)``. Its
            ``in_features`` is 4 (node states) or 4 plus the action size (node states and
            actions, :attr:`with_action`).
        groups (Mapping[str, int]): Group name to number of agents, in node order (all groups
            form one graph).
        graph (str, default "full"): ``"full"`` (every ordered pair of agents), ``"knn"`` (each
            agent receives from its ``k`` nearest agents, from the positions of ``x`` at each
            step: the embedding's cost grows with ``N k``) or ``"radius"`` (from every agent
            within ``radius``: a different edge count per world; an agent alone receives
            nothing).
        k (int | None): Neighbours per agent for ``"knn"``, ``1 <= k <= N - 1``; ``N - 1`` gives
            the full graph.
        radius (float | None): Reach of ``"radius"`` (positive); one larger than every
            distance gives the full graph.
        edge_features (bool, default False): Edge attributes (:func:`marl_gn.graph.edge_features`,
            :data:`EDGE_FEATURES` numbers); the model needs ``edge_in_features`` of that size.
        normalize (EmbeddingNorm | None): A fixed map applied to ``E`` before it is written to
            ``(group, "embedding")`` (the actors' and critics' input), never to the hidden graph
            written to ``("next", group, "gn_hidden")``; ``None`` writes ``E`` as it is.
        state_scale (Tensor | None): ``[4]``, for a loaded state predictor: its decoder predicts
            ``(s_{t+1} - s_t) / state_scale`` (the predictor's ``scale``), the units of the
            auxiliary loss; ``None`` for a model whose decoder predicts the change itself.

    Shapes:
        - reads ``(group, "node_state")``: ``[*B, N_g, 4]``; ``(group, "gn_hidden")``:
          ``[*B, N_g, H]``; with actions ``(group, "action")`` ``[*B, N_g, act]`` (and
          ``(group, "policy_action")`` where present)
        - writes ``(group, "embedding")`` and ``("next", group, "gn_hidden")``: ``[*B, N_g, H]``

    One update of ``gn_maddpg`` calls the module up to six times per group on two distinct
    inputs (critic loss, target actor, target critic, the actor loss's policy and critic, the
    actor regularization). Inside
    :meth:`shared_passes` a call whose input tensors and parameter values equal an earlier
    call's returns that call's result instead of computing it again.
    """

    def __init__(
        self,
        model: GNModule,
        groups: Mapping[str, int],
        *,
        graph: str = "full",
        k: int | None = None,
        radius: float | None = None,
        edge_features: bool = False,
        normalize: EmbeddingNorm | None = None,
        state_scale: torch.Tensor | None = None,
    ) -> None:
        super().__init__()
        if not isinstance(getattr(model, "hidden_size", None), int):
            raise TypeError(
                f"GNEmbedding needs a model with a hidden graph (GNModule), got {model}"
            )
        num_nodes = sum(groups.values())
        if graph not in EMBEDDING_GRAPHS:
            raise ValueError(
                f"embedding.graph: unknown {graph!r}; choose one of {EMBEDDING_GRAPHS}"
            )
        if graph == "knn" and not (isinstance(k, int) and 1 <= k <= num_nodes - 1):
            raise ValueError(
                f"embedding.k: a k-NN graph of {num_nodes} agents needs 1 <= k <= "
                f"{num_nodes - 1}, got {k!r}"
            )
        if graph == "radius" and not (isinstance(radius, int | float) and radius > 0):
            raise ValueError(f"embedding.radius: a radius graph needs radius > 0, got {radius!r}")
        edge_in = model.core.edge_in_features
        if edge_in != (EDGE_FEATURES if edge_features else 0):
            raise ValueError(
                f"embedding.edge_features: {edge_features} needs a GN module with "
                f"edge_in_features={EDGE_FEATURES if edge_features else 0}, this one has {edge_in}"
            )
        if normalize is not None and normalize.hidden_size != model.hidden_size:
            raise ValueError(
                f"embedding.normalize: a map of size {normalize.hidden_size} for an embedding of "
                f"size {model.hidden_size}"
            )
        self.model = model
        self.normalize = normalize
        self.state_scale = None if state_scale is None else state_scale.detach().clone()
        self.graph, self.k, self.radius, self.edge_features = graph, k, radius, edge_features
        self.groups = dict(groups)
        self.hidden_size = model.hidden_size
        self.with_action = model.in_features != keys.NODE_STATE_DIM
        g = list(self.groups)
        self.in_keys = [keys.group_key(x, keys.NODE_STATE) for x in g] + [
            keys.group_key(x, mkeys.GN_HIDDEN) for x in g
        ]
        if self.with_action:
            self.in_keys += [keys.group_key(x, keys.ACTION) for x in g]
        self.out_keys = [keys.group_key(x, mkeys.EMBEDDING) for x in g] + [
            (keys.NEXT, x, mkeys.GN_HIDDEN) for x in g
        ]
        # (submodule, attribute) of every parameter: after TensorDict.to_module the submodules
        # hold the swapped-in tensors under these names
        names = [name.rpartition(".") for name, _ in model.named_parameters()]
        self._param_slots = [(model.get_submodule(prefix), leaf) for prefix, _, leaf in names]
        self._passes: list[_Pass] | None = None

    @contextmanager
    def shared_passes(self) -> Iterator[None]:
        """Within the block, calls on the same inputs with equal parameters share one pass.

        A call (:meth:`forward`) whose input tensors are the very tensors of an earlier call (the
        same memory, shape and version) and whose parameters hold the same values returns the
        earlier result: detached where this call needs no gradient (target networks, the
        detached critic of the actor loss), with its graph where both calls see the same
        parameter tensors (the policy's input, which the actor detaches). The result is the one
        a second pass would compute, bit for bit. Nothing is shared outside the block.
        """
        self._passes = []
        try:
            yield
        finally:
            self._passes = None

    def make_tensordict_primer(self, reset_key: str | tuple[str, ...] = keys.RESET):
        """The environment transform that carries this module's hidden graph, by TorchRL's
        convention for recurrent modules (``LSTMModule.make_tensordict_primer``).

        What :func:`gn_hidden_primer` gives, without restating the groups, ``H`` and the
        environment's batch size: zeros in ``(group, "gn_hidden")`` of every group at every
        (partial) reset, and the key in the observation spec, so that the environment step
        carries ``("next", group, "gn_hidden")`` to ``t + 1``. TorchRL's
        ``get_primers_from_module(policy)`` and a ``Collector`` with
        ``auto_register_policy_transforms=True`` find it in a policy that holds this module.

        Args:
            reset_key (NestedKey, default "_reset"): The partial-reset flag read at reset: the
                root one, as the graph spans every group (``VmasEnv``, ``marl_gn.envs``).

        Returns:
            TensorDictPrimer: Shapes ``[N_g, H]`` per group, expanded to the environment's batch
            when appended to it (``env.append_transform(...)``).
        """
        spec = Composite(
            {
                g: Composite({mkeys.GN_HIDDEN: Unbounded((n, self.hidden_size))}, shape=(n,))
                for g, n in self.groups.items()
            }
        )
        return TensorDictPrimer(spec, default_value=0.0, expand_specs=True, reset_key=reset_key)

    def _current_params(self) -> list[torch.Tensor]:
        return [getattr(module, leaf) for module, leaf in self._param_slots]

    def _sources(self, tensordict: TensorDictBase) -> list[torch.Tensor]:
        return [tensordict.get(k) for k in self.in_keys]

    def _shared_step(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        sources, params = self._sources(tensordict), self._current_params()
        versions = [tensor_version(t) for t in sources]
        param_versions = [tensor_version(p) for p in params]
        grad = torch.is_grad_enabled() and any(p.requires_grad for p in params)
        for past in self._passes:
            if not (
                all(_same(a, b) for a, b in zip(past.sources, sources, strict=True))
                and past.versions == versions
            ):
                continue
            if past.param_versions == param_versions and all(
                a is b for a, b in zip(past.params, params, strict=True)
            ):
                if not grad:
                    return tuple(t.detach() for t in past.result)
                if past.grad:
                    return past.result
            elif not grad and all(
                torch.equal(a, b) for a, b in zip(past.params, params, strict=True)
            ):
                return tuple(t.detach() for t in past.result)
        result = self.step(tensordict)
        self._passes.append(_Pass(sources, versions, params, param_versions, result, grad))
        return result

    def step(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """Run the GN module once on all agents.

        Returns:
            (Tensor, Tensor): Decoded outputs ``[*B, N_all, F_out]`` and hidden ``[*B, N_all, H]``.
        """
        x = self._inputs(tensordict)
        return self.model(x, self._hidden(tensordict), **self._edges(x))

    def _edges(self, x: torch.Tensor) -> dict:
        """The graph arguments of the GN module for node inputs ``x`` (:func:`agent_edges`)."""
        return agent_edges(x, self.graph, k=self.k, radius=self.radius, features=self.edge_features)

    def _hidden(self, tensordict: TensorDictBase) -> torch.Tensor:
        g = list(self.groups)
        return torch.cat([tensordict.get(keys.group_key(k, mkeys.GN_HIDDEN)) for k in g], dim=-2)

    def _inputs(self, tensordict: TensorDictBase) -> torch.Tensor:
        g = list(self.groups)
        x = torch.cat([tensordict.get(keys.group_key(k, keys.NODE_STATE)) for k in g], dim=-2)
        if not self.with_action:
            return x
        a = torch.cat([tensordict.get(keys.group_key(k, keys.ACTION)) for k in g], dim=-2)
        return torch.cat([x, a], dim=-1)

    def _own_embedding(self, tensordict: TensorDictBase, group: str) -> torch.Tensor:
        """``E_i`` of ``group``'s agents, each with its policy action and the others' replayed."""
        x, h = self._inputs(tensordict), self._hidden(tensordict)
        names = list(self.groups)
        offset = sum(self.groups[g] for g in names[: names.index(group)])
        n = self.groups[group]
        own = tensordict.get(keys.group_key(group, mkeys.POLICY_ACTION))
        node = torch.arange(n, device=x.device)
        copies = x.unsqueeze(-3).expand(*x.shape[:-2], n, *x.shape[-2:]).clone()  # [*B, n, N, F]
        state = copies[..., node, offset + node, : keys.NODE_STATE_DIM]
        copies[..., node, offset + node, :] = torch.cat([state, own], dim=-1)
        hidden = h.unsqueeze(-3).expand(*h.shape[:-2], n, *h.shape[-2:])
        _, out = self.model(copies, hidden, **self._edges(copies))
        return out[..., node, offset + node, :]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        shared = self._passes is not None
        _, hidden = self._shared_step(tensordict) if shared else self.step(tensordict)
        parts = hidden.split(list(self.groups.values()), dim=-2)
        for group, part in zip(self.groups, parts, strict=True):
            own = tensordict.get(keys.group_key(group, mkeys.POLICY_ACTION), None)
            embedding = part
            if self.with_action and own is not None:  # the actor loss of actor_update: own
                embedding = self._own_embedding(tensordict, group)
            if self.normalize is not None:  # what the networks read; h^t is carried as it is
                embedding = self.normalize(embedding)
            tensordict.set(keys.group_key(group, mkeys.EMBEDDING), embedding)
            tensordict.set((keys.NEXT, group, mkeys.GN_HIDDEN), part)
        return tensordict


class Detach(nn.Module):
    """``x.detach()``: the policy reads E without training the GN module."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x.detach()


def detach_embedding(group: str) -> TensorDictModule:
    """The GN embedding of ``group`` cut from the graph, for a policy that reads it.

    Placed between the :class:`GNEmbedding` and an actor on ``(o_i, E_i)``, it stops the actor
    loss (and the policy's gradients) from reaching the GN module, which the critic loss alone
    trains (``joint``, ``finetune``); the values the actor reads are unchanged.

    Args:
        group (str): The group whose ``(group, "embedding")`` is detached in place.

    Returns:
        TensorDictModule: Reads and writes ``(group, "embedding")``.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> e = torch.ones(2, 3, 8, requires_grad=True)
        >>> td = detach_embedding("agents")(TensorDict({("agents", "embedding"): e}, [2]))
        >>> td["agents", "embedding"].requires_grad, torch.equal(td["agents", "embedding"], e)
        (False, True)
    """
    key = keys.group_key(group, mkeys.EMBEDDING)
    return TensorDictModule(Detach(), in_keys=[key], out_keys=[key])


def gn_hidden_primer(
    groups: Mapping[str, int], hidden_size: int, num_envs: int
) -> TensorDictPrimer:
    """Environment transform that writes a zero hidden graph at every (partial) reset.

    Args:
        groups (Mapping[str, int]): Group name to number of agents.
        hidden_size (int): ``H`` of the GN module.
        num_envs (int): The environment's batch size.

    Returns:
        TensorDictPrimer: Adds ``(group, "gn_hidden")`` ``[num_envs, N_g, H]`` to the specs.
    """
    spec = Composite(
        {
            g: Composite(
                {mkeys.GN_HIDDEN: Unbounded((num_envs, n, hidden_size))}, shape=(num_envs, n)
            )
            for g, n in groups.items()
        },
        shape=(num_envs,),
    )
    return TensorDictPrimer(spec, default_value=0.0, expand_specs=False, reset_key=keys.RESET)
