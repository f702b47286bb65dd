r"""Critics with three views: one Q network per agent, three choices of what it sees.

==============  ======================================================
view            critic of agent ``i`` in group ``g`` sees
==============  ======================================================
``ddpg``        :math:`[o_i, a_i]`
``maddpg``      :math:`[o_i, a_i, o_1, \dots, o_M, a_1, \dots, a_M]` (every group)
``gn_maddpg``   :math:`[o_i, a_i, E_i]`, :math:`E` of fixed size ``H``
==============  ======================================================

Where the TensorDict also holds ``(g, "policy_action")`` (the actor loss of openai/maddpg, see
:class:`~marl_gn.control.losses.OwnActionDDPGLoss`), agent ``i``'s input takes its own action
:math:`a_i` from there and every other agent's from ``(h, "action")``, the replayed ones: then
:math:`Q_i`'s gradient reaches actor ``i`` only.

With an entity encoder (``control.critic_obs: entity``, :class:`~marl_gn.modules.EntityEncoder`)
the critic holds its own encoder and every :math:`o` above is the encoding of that agent's scene,
``(g, "critic_entity_embedding")``, recomputed from the replayed node states and landmarks.

A view is declared once, as a :class:`CriticInput` registered in :data:`CRITIC_VIEWS`: the keys
it reads, its input size, how the input is laid out, and two capabilities the builders ask
(``reads_embedding``, ``reads_other_groups``). :func:`register_critic_view` adds one.

The view only builds ``(g, "critic_input")``; the same per-agent MLP head maps it to
``(g, "state_action_value")`` in every case. MADDPG's own ``[o_i, a_i]`` in front of the joint
input makes a critic with shared parameters agent-specific. For ``gn_maddpg`` the critic holds the
:class:`~marl_gn.modules.GNEmbedding`, so :math:`E` is recomputed from the replayed node states
and hidden graph and the critic loss reaches the GN module.

Example:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> critic = make_critic("maddpg", "agents", dims={"agents": (3, 18, 5)}, share_params=True)
    >>> td = TensorDict({("agents", "observation"): torch.randn(7, 3, 18),
    ...                  ("agents", "action"): torch.rand(7, 3, 5)}, [7])
    >>> critic(td)["agents", "state_action_value"].shape
    torch.Size([7, 3, 1])
    >>> td["agents", "critic_input"].shape[-1]  # own 23 + all 3 * 23
    92
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential

from marl_gn import keys
from marl_gn.modules import keys as mkeys
from marl_gn.modules.actor import agent_mlp
from marl_gn.modules.embedding import GNEmbedding
from marl_gn.modules.entity import EntityEncoder
from marl_gn.modules.local_obs import LocalObservation


class CriticInput:
    """One critic view, declared: the keys agent ``i``'s critic reads and how they form its input.

    A view is a small stateless object registered by name (:func:`register_critic_view`); a
    :class:`CriticView` module holds one. Subclass it to add a view: override the three methods
    and set the two capabilities that the builders and the trainer ask.

    Attributes:
        name (str): The view's name (``control.algorithm``'s ``critic_view``).
        reads_embedding (bool): The input holds the GN embedding ``(group, "embedding")``; the
            critic then holds the :class:`~marl_gn.modules.GNEmbedding` that writes it.
        reads_other_groups (bool): The input holds other groups' observations and actions, so a
            target at ``t + 1`` needs every group's target action.
    """

    name: str = ""
    reads_embedding: bool = False
    reads_other_groups: bool = False

    def in_keys(self, group: str, groups, obs_leaf: str) -> list:
        """Every key the critic of ``group`` reads (the own ``[o_i, a_i]`` first)."""
        return [keys.group_key(group, obs_leaf), keys.group_key(group, keys.ACTION)]

    def size(self, group: str, dims: Mapping[str, tuple[int, int, int]], embedding_dim: int) -> int:
        """Size ``D`` of one agent's input, from ``(n_agents, obs_dim, act_dim)`` per group."""
        _, obs, act = dims[group]
        return obs + act

    def build(self, view: CriticView, tensordict: TensorDictBase, own: torch.Tensor | None):
        """The input ``[*B, N, D]`` of ``view``'s group; ``own`` is the policy's ``a_i``
        (``(group, "policy_action")``) where the actor loss wrote one, else ``None``."""
        obs = tensordict.get(keys.group_key(view.group, view.obs_leaf))
        action = tensordict.get(keys.group_key(view.group, keys.ACTION))
        return torch.cat([obs, action if own is None else own], dim=-1)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"


class OwnInput(CriticInput):
    """``ddpg``: :math:`[o_i, a_i]` (independent learners)."""

    name = "ddpg"


class JointInput(CriticInput):
    """``maddpg``: :math:`[o_i, a_i, o_1, a_1, \\dots, o_M, a_M]` over every group (openai/maddpg's
    centralized critic; the own block in front makes a shared critic agent-specific)."""

    name = "maddpg"
    reads_other_groups = True

    def in_keys(self, group: str, groups, obs_leaf: str) -> list:
        joint = [keys.group_key(h, leaf) for h in groups for leaf in (obs_leaf, keys.ACTION)]
        return list(dict.fromkeys(super().in_keys(group, groups, obs_leaf) + joint))

    def size(self, group: str, dims, embedding_dim: int) -> int:
        return super().size(group, dims, embedding_dim) + sum(
            n * (o + a) for n, o, a in dims.values()
        )

    def build(self, view: CriticView, tensordict: TensorDictBase, own: torch.Tensor | None):
        obs = tensordict.get(keys.group_key(view.group, view.obs_leaf))
        action = tensordict.get(keys.group_key(view.group, keys.ACTION))
        blocks = [
            (tensordict.get((h, view.obs_leaf)), tensordict.get((h, keys.ACTION)))
            for h in view.groups
        ]
        if own is None and not any(x.requires_grad for b in blocks for x in b):
            return _written_once(obs, action, blocks)
        parts = [obs, action if own is None else own]
        n = obs.shape[-2]
        joint = []
        for h, (ho, ha) in zip(view.groups, blocks, strict=True):
            block = torch.cat([ho, ha], -1)
            if h == view.group and own is not None:  # agent i's row: own a_i, replayed a_-i
                mine = torch.cat([obs, own], dim=-1)
                eye = torch.eye(n, dtype=torch.bool, device=obs.device).unsqueeze(-1)
                joint.append(torch.where(eye, mine.unsqueeze(-3), block.unsqueeze(-3)).flatten(-2))
            else:
                flat = block.flatten(-2)
                joint.append(flat.unsqueeze(-2).expand(*obs.shape[:-1], flat.shape[-1]))
        parts.append(torch.cat(joint, dim=-1))
        return torch.cat(parts, dim=-1)


class EmbeddingInput(CriticInput):
    """``gn_maddpg``: :math:`[o_i, a_i, E_i]`, :math:`E` of fixed size ``H`` (the paper)."""

    name = "gn_maddpg"
    reads_embedding = True

    def in_keys(self, group: str, groups, obs_leaf: str) -> list:
        return [*super().in_keys(group, groups, obs_leaf), keys.group_key(group, mkeys.EMBEDDING)]

    def size(self, group: str, dims, embedding_dim: int) -> int:
        return super().size(group, dims, embedding_dim) + embedding_dim

    def build(self, view: CriticView, tensordict: TensorDictBase, own: torch.Tensor | None):
        embedding = tensordict.get(keys.group_key(view.group, mkeys.EMBEDDING))
        return torch.cat([super().build(view, tensordict, own), embedding], dim=-1)


CRITIC_VIEWS: dict[str, CriticInput] = {}
"""Every critic view by name (:func:`register_critic_view`): ``ddpg``, ``maddpg``, ``gn_maddpg``."""


def register_critic_view(view: CriticInput) -> CriticInput:
    """Add ``view`` to :data:`CRITIC_VIEWS` under ``view.name``.

    Raises:
        ValueError: An empty or registered name.
    """
    if not view.name or view.name in CRITIC_VIEWS:
        raise ValueError(f"critic view: the name {view.name!r} is empty or registered already")
    CRITIC_VIEWS[view.name] = view
    return view


def critic_view(view: str | CriticInput) -> CriticInput:
    """The view named ``view`` (a :class:`CriticInput` is returned as it is).

    Raises:
        ValueError: Naming the unknown view and the registered ones.
    """
    if isinstance(view, CriticInput):
        return view
    if view not in CRITIC_VIEWS:
        raise ValueError(
            f"algorithm: unknown critic view {view!r}; choose one of {tuple(CRITIC_VIEWS)}"
        )
    return CRITIC_VIEWS[view]


for _view in (OwnInput(), JointInput(), EmbeddingInput()):
    register_critic_view(_view)


class CriticView(TensorDictModuleBase):
    """Builds what agent ``i``'s critic sees, ``(group, "critic_input")``, for one view.

    Args:
        view (str | CriticInput): A registered view's name (``"ddpg"``, ``"maddpg"``,
            ``"gn_maddpg"``, see the module docstring) or the view itself.
        group (str): The group whose critics these are.
        groups (Sequence[str]): Every group, in order (the joint input of ``maddpg``).
        obs_leaf (str, default "observation"): The per-agent leaf read as ``o`` (of every group);
            ``"critic_entity_embedding"`` for the critic's entity encoding.

    Attributes:
        optional_in_keys (list): ``(group, "policy_action")``, read when there: the own-action
            actor loss (:class:`~marl_gn.control.losses.OwnActionDDPGLoss`) writes agent i's
            policy action there, beside the replayed ones.

    Shapes:
        - reads ``(h, "observation")`` ``[*B, N_h, obs_h]``, ``(h, "action")`` ``[*B, N_h, act_h]``
          (``h = group`` or every group), ``(group, "embedding")`` ``[*B, N, H]`` (``gn_maddpg``)
        - writes ``(group, "critic_input")``: ``[*B, N, D]``
    """

    def __init__(
        self, view: str | CriticInput, group: str, groups, obs_leaf: str = keys.OBSERVATION
    ) -> None:
        super().__init__()
        self.layout = critic_view(view)
        self.view, self.group, self.groups = self.layout.name, group, list(groups)
        self.obs_leaf = obs_leaf
        self.in_keys = self.layout.in_keys(group, self.groups, obs_leaf)
        self.optional_in_keys = [keys.group_key(group, mkeys.POLICY_ACTION)]
        self.out_keys = [keys.group_key(group, mkeys.CRITIC_INPUT)]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        own = tensordict.get(self.optional_in_keys[0], None)
        tensordict.set(self.out_keys[0], self.layout.build(self, tensordict, own))
        return tensordict

    def extra_repr(self) -> str:
        return f"view={self.view!r}, group={self.group!r}"


def _written_once(obs: torch.Tensor, action: torch.Tensor, blocks) -> torch.Tensor:
    """MADDPG's ``[o_i, a_i, o_1, a_1, ..., o_M, a_M]`` where no gradient flows to it (the critic
    loss, the target): every block copied once to its columns, the joint part broadcast over the
    ``N`` rows, instead of concatenated into blocks and then again. The same numbers."""
    o, a = obs.shape[-1], action.shape[-1]
    width = o + a + sum(ho.shape[-2] * (ho.shape[-1] + ha.shape[-1]) for ho, ha in blocks)
    out = obs.new_empty(*obs.shape[:-1], width)
    out[..., :o] = obs
    out[..., o : o + a] = action
    col = o + a
    for ho, ha in blocks:
        n_h, do, da = ho.shape[-2], ho.shape[-1], ha.shape[-1]
        slots = out[..., col : col + n_h * (do + da)].unflatten(-1, (n_h, do + da))
        slots[..., :do] = ho.unsqueeze(-3)
        slots[..., do:] = ha.unsqueeze(-3)
        col += n_h * (do + da)
    return out


def critic_input_size(
    view: str | CriticInput,
    group: str,
    dims: Mapping[str, tuple[int, int, int]],
    embedding_dim: int = 0,
) -> int:
    """Size ``D`` of ``(group, "critic_input")`` per agent.

    Args:
        view (str | CriticInput): The critic view.
        group (str): The group.
        dims (Mapping[str, tuple[int, int, int]]): ``(n_agents, obs_dim, act_dim)`` per group.
        embedding_dim (int, default 0): ``H`` of the GN embedding (views that read it).

    Returns:
        int: The input size per agent.
    """
    return critic_view(view).size(group, dims, embedding_dim)


def make_critic(
    view: str | CriticInput,
    group: str,
    *,
    dims: Mapping[str, tuple[int, int, int]],
    share_params: bool,
    embedding: GNEmbedding | None = None,
    encoder: EntityEncoder | LocalObservation | None = None,
    num_cells: int = 64,
    depth: int = 2,
    layer_norm: bool = False,
    agent_id: bool = False,
) -> TensorDictSequential:
    """Q network of every agent of ``group`` under one view.

    Args:
        view (str | CriticInput): A registered view (``"ddpg"``, ``"maddpg"``, ``"gn_maddpg"``).
        group (str): The group.
        dims (Mapping[str, tuple[int, int, int]]): ``(n_agents, obs_dim, act_dim)`` per group, in
            group order.
        share_params (bool): One Q network for every agent of the group.
        embedding (GNEmbedding | None): The GN embedding, required by a view that reads it
            (``gn_maddpg``).
        encoder (EntityEncoder | LocalObservation | None): The critic's own encoder of
            ``group`` (a module writing ``(group, leaf)`` of ``encoder.size`` numbers per agent),
            whose output replaces ``o``: the entity encoding (``control.critic_obs: entity``) or
            the local view (``critic_obs: local``); one group only.
        num_cells (int, default 64): Hidden width.
        depth (int, default 2): Hidden layers.
        layer_norm (bool, default False): ``LayerNorm`` in the MLP head (:func:`agent_mlp`).
        agent_id (bool, default False): The agent's one-hot index appended to the critic input
            (with ``share_params``).

    Returns:
        TensorDictSequential: Writes ``(group, "state_action_value")`` ``[*B, N, 1]``.

    Raises:
        ValueError: A view that reads E without an embedding, an unknown view, or an encoder beside
            other groups.
    """
    steps: list[TensorDictModuleBase] = []
    obs_leaf = keys.OBSERVATION
    if encoder is not None:
        if list(dims) != [group]:
            raise ValueError(
                f"critic_obs: an entity encoder of group {group!r} cannot stand for the "
                f"observations of the other groups {[h for h in dims if h != group]}"
            )
        steps.append(encoder)
        obs_leaf = encoder.out_keys[0][-1]
        n, _, act = dims[group]
        dims = {group: (n, encoder.size, act)}
    view_module = CriticView(view, group, dims, obs_leaf)
    embedding_dim = 0
    if view_module.layout.reads_embedding:
        if embedding is None:
            raise ValueError(f"algorithm: the {view_module.view} critic needs a GNEmbedding")
        steps.append(embedding)
        embedding_dim = embedding.hidden_size
    head = make_critic_head(
        view,
        group,
        dims=dims,
        share_params=share_params,
        embedding_dim=embedding_dim,
        num_cells=num_cells,
        depth=depth,
        layer_norm=layer_norm,
        agent_id=agent_id,
    )
    return TensorDictSequential(*steps, view_module, head)


def make_critic_head(
    view: str | CriticInput,
    group: str,
    *,
    dims: Mapping[str, tuple[int, int, int]],
    share_params: bool,
    embedding_dim: int = 0,
    num_cells: int = 64,
    depth: int = 2,
    layer_norm: bool = False,
    agent_id: bool = False,
    out_leaf: str = mkeys.STATE_ACTION_VALUE,
) -> TensorDictModule:
    """The per-agent MLP of a critic, from ``(group, "critic_input")`` to a Q value.

    :func:`make_critic` ends with one; TD3's twin critic (``control.td3.twin_critics``) is a
    second one, ``out_leaf="twin_state_action_value"``, on the same input (the view, and for
    ``gn_maddpg`` the GN embedding, computed once for both).

    Args:
        view (str | CriticInput): The critic view (it sets the input size).
        group (str): The group.
        dims (Mapping[str, tuple[int, int, int]]): ``(n_agents, obs_dim, act_dim)`` per group.
        share_params (bool): One Q network for every agent of the group.
        embedding_dim (int, default 0): ``H`` of the GN embedding (``gn_maddpg``).
        num_cells (int, default 64): Hidden width.
        depth (int, default 2): Hidden layers.
        layer_norm (bool, default False): ``LayerNorm`` in the MLP (:func:`agent_mlp`).
        agent_id (bool, default False): The agent's one-hot index appended to the input.
        out_leaf (str, default "state_action_value"): The leaf written under ``group``.

    Returns:
        TensorDictModule: Reads ``(group, "critic_input")`` ``[*B, N, D]``, writes
        ``(group, out_leaf)`` ``[*B, N, 1]``.
    """
    head = agent_mlp(
        critic_input_size(view, group, dims, embedding_dim),
        1,
        n_agents=dims[group][0],
        share_params=share_params,
        num_cells=num_cells,
        depth=depth,
        layer_norm=layer_norm,
        agent_id=agent_id,
    )
    return TensorDictModule(
        head,
        in_keys=[keys.group_key(group, mkeys.CRITIC_INPUT)],
        out_keys=[keys.group_key(group, out_leaf)],
    )
