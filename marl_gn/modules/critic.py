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

CRITIC_VIEWS = ("ddpg", "maddpg", "gn_maddpg")


class CriticView(TensorDictModuleBase):
    """Builds what agent ``i``'s critic sees, ``(group, "critic_input")``, for one view.

    Args:
        view (str): ``"ddpg"``, ``"maddpg"`` or ``"gn_maddpg"`` (see the module docstring).
        group (str): The group whose critics these are.
        groups (Sequence[str]): Every group, in order (the joint input of ``maddpg``).
        obs_leaf (str, default "observation"): The per-agent leaf read as ``o`` (of every group);
            ``"critic_entity_embedding"`` for the critic's entity encoding.

    Shapes:
        - reads ``(h, "observation")`` ``[*B, N_h, obs_h]``, ``(h, "action")`` ``[*B, N_h, act_h]``
          (``h = group`` or every group), ``(group, "embedding")`` ``[*B, N, H]`` (``gn_maddpg``)
        - writes ``(group, "critic_input")``: ``[*B, N, D]``
    """

    def __init__(self, view: str, group: str, groups, obs_leaf: str = keys.OBSERVATION) -> None:
        super().__init__()
        if view not in CRITIC_VIEWS:
            raise ValueError(
                f"algorithm: unknown critic view {view!r}; choose one of {CRITIC_VIEWS}"
            )
        self.view, self.group, self.groups = view, group, list(groups)
        self.obs_leaf = obs_leaf
        own = [keys.group_key(group, obs_leaf), keys.group_key(group, keys.ACTION)]
        if view == "maddpg":
            joint = [
                keys.group_key(h, leaf) for h in self.groups for leaf in (obs_leaf, keys.ACTION)
            ]
            self.in_keys = list(dict.fromkeys(own + joint))
        elif view == "gn_maddpg":
            self.in_keys = [*own, keys.group_key(group, mkeys.EMBEDDING)]
        else:
            self.in_keys = own
        self.out_keys = [keys.group_key(group, mkeys.CRITIC_INPUT)]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs = tensordict.get(keys.group_key(self.group, self.obs_leaf))
        own = tensordict.get(keys.group_key(self.group, mkeys.POLICY_ACTION), None)
        action = tensordict.get(keys.group_key(self.group, keys.ACTION))
        parts = [obs, action if own is None else own]
        if self.view == "gn_maddpg":
            parts.append(tensordict.get(keys.group_key(self.group, mkeys.EMBEDDING)))
        elif self.view == "maddpg":
            blocks = [
                (tensordict.get((h, self.obs_leaf)), tensordict.get((h, keys.ACTION)))
                for h in self.groups
            ]
            if own is None and not any(x.requires_grad for b in blocks for x in b):
                tensordict.set(self.out_keys[0], _written_once(obs, action, blocks))
                return tensordict
            n = obs.shape[-2]
            joint = []
            for h, (ho, ha) in zip(self.groups, blocks, strict=True):
                block = torch.cat([ho, ha], -1)
                if h == self.group and own is not None:  # agent i's row: own a_i, replayed a_-i
                    mine = torch.cat([obs, own], dim=-1)
                    eye = torch.eye(n, dtype=torch.bool, device=obs.device).unsqueeze(-1)
                    joint.append(
                        torch.where(eye, mine.unsqueeze(-3), block.unsqueeze(-3)).flatten(-2)
                    )
                else:
                    flat = block.flatten(-2)
                    joint.append(flat.unsqueeze(-2).expand(*obs.shape[:-1], flat.shape[-1]))
            parts.append(torch.cat(joint, dim=-1))
        tensordict.set(self.out_keys[0], torch.cat(parts, dim=-1))
        return tensordict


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
    view: str, group: str, dims: Mapping[str, tuple[int, int, int]], embedding_dim: int = 0
) -> int:
    """Size ``D`` of ``(group, "critic_input")`` per agent.

    Args:
        view (str): The critic view.
        group (str): The group.
        dims (Mapping[str, tuple[int, int, int]]): ``(n_agents, obs_dim, act_dim)`` per group.
        embedding_dim (int, default 0): ``H`` of the GN embedding (``gn_maddpg``).

    Returns:
        int: The input size per agent.
    """
    _, obs, act = dims[group]
    size = obs + act
    if view == "maddpg":
        size += sum(n * (o + a) for n, o, a in dims.values())
    elif view == "gn_maddpg":
        size += embedding_dim
    return size


def make_critic(
    view: str,
    group: str,
    *,
    dims: Mapping[str, tuple[int, int, int]],
    share_params: bool,
    embedding: GNEmbedding | None = None,
    encoder: EntityEncoder | None = None,
    num_cells: int = 64,
    depth: int = 2,
    layer_norm: bool = False,
    agent_id: bool = False,
) -> TensorDictSequential:
    """Q network of every agent of ``group`` under one view.

    Args:
        view (str): ``"ddpg"``, ``"maddpg"`` or ``"gn_maddpg"``.
        group (str): The group.
        dims (Mapping[str, tuple[int, int, int]]): ``(n_agents, obs_dim, act_dim)`` per group, in
            group order.
        share_params (bool): One Q network for every agent of the group.
        embedding (GNEmbedding | None): The GN embedding, required for ``gn_maddpg``.
        encoder (EntityEncoder | None): The critic's own entity encoder of ``group``, whose
            output replaces ``o`` (``control.critic_obs: entity``); one group only.
        num_cells (int, default 64): Hidden width.
        depth (int, default 2): Hidden layers.
        layer_norm (bool, default False): ``LayerNorm`` in the MLP head (:func:`agent_mlp`).
        agent_id (bool, default False): The agent's one-hot index appended to the critic input
            (with ``share_params``).

    Returns:
        TensorDictSequential: Writes ``(group, "state_action_value")`` ``[*B, N, 1]``.

    Raises:
        ValueError: ``gn_maddpg`` without an embedding, an unknown view, or an encoder beside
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
    if view == "gn_maddpg":
        if embedding is None:
            raise ValueError("algorithm: the gn_maddpg critic needs a GNEmbedding")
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
    view: str,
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
        view (str): The critic view (it sets the input size).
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
