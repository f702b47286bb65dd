r"""Relational inputs: each agent's scene as a set of entities, encoded to a fixed size.

MPE's observation ``o_i`` of Cooperative Navigation lists the landmarks and the other agents in a
fixed order, so a network on it must learn every permutation of them, and its size grows with
``N``. :class:`EntityEncoder` builds instead, for every agent ``i``, the set of entities it sees
(itself, the landmarks, the other agents) from the physical state that the environment writes
(``(group, "node_state")`` and ``"landmark_pos"``), one row of :data:`ENTITY_FEATURES` numbers
per entity (:func:`entity_features`)::

    self       [x_i, y_i, vx_i, vy_i,          1, 0, 0,  0     ]
    landmark   [x_l - x_i, y_l - y_i, 0, 0,    0, 1, 0,  d_il  ]
    agent j    [p_j - p_i,  v_j - v_i,          0, 0, 1,  d_ij  ]

(position and velocity relative to agent ``i``, a type one-hot, the distance; the self row holds
agent i's own position and velocity, which relative to itself would be zeros), optionally only
its ``k`` nearest landmarks and ``m`` nearest other agents (:func:`~marl_gn.modules.local_obs.
nearest`, the selection of the local observation). :class:`EntitySetEncoder` maps the set to
``D`` numbers with a permutation-invariant block, ``f_0`` the self row and ``f_1..f_M`` the
others:

- ``attention``: :math:`h_j = \phi(f_j)` (a 2-layer MLP), one head with agent i's own embedding
  as the query, :math:`\alpha_j = \mathrm{softmax}_j(W_q h_0 \cdot (W_k h_j + b_k) / \sqrt{H})`
  over all entities (itself included), :math:`\mathrm{out} = \rho([h_0, \sum_j \alpha_j (W_v h_j
  + b_v)])`, :math:`\rho` a 2-layer MLP. Computed as :math:`h_j \cdot W_k^\top q` and
  :math:`W_v \sum_j \alpha_j h_j + b_v` (:math:`b_k` shifts every score alike, and the weights
  sum to 1), and through the hidden layer of :math:`\phi` alone (``EntitySetEncoder._attention``):
  the same attention with no ``H x H`` product per entity;
- ``sum``, ``mean``, ``max``: one GN step on the star graph whose edges run from every entity to
  agent ``i`` (paper Eq. 1-2, :class:`~marl_gn.graph.GNBlock`): :math:`e_j = \phi^e(f_0, f_j)`,
  :math:`\mathrm{out} = \phi^v(\rho_j\, e_j, f_0)`. The block's parameters are a ``GNBlock``'s;
  :meth:`EntitySetEncoder.forward` computes it densely, ``[*B, N, M, H]`` (3x faster than the
  block's message passing on the star graph at batch 512 and N = 3, 6x at N = 10, forward and
  backward: ``benchmarks/entity_encoder.py``), and :meth:`~EntitySetEncoder.forward_graph` runs the
  ``GNBlock`` itself, the same numbers to float rounding.

The encoding of agent ``i`` does not change when the landmarks or the other agents are permuted,
permuting the agents permutes the encodings, and its size ``D`` does not depend on ``N``: a
shared policy on it runs at any number of agents (``control.policy_obs: entity``). The weights are
one set for every agent of a group (a feature map, as the GN module's).

Example:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> _ = torch.manual_seed(0)
    >>> encoder = EntityEncoder("agents", out_features=16, hidden_features=32)
    >>> state, landmarks = torch.randn(5, 3, 4), torch.randn(5, 3, 2)  # 5 scenes, N = L = 3
    >>> td = TensorDict({("agents", "node_state"): state, "landmark_pos": landmarks}, [5])
    >>> out = encoder(td)["agents", "entity_embedding"]
    >>> out.shape
    torch.Size([5, 3, 16])
    >>> td["landmark_pos"] = landmarks[:, [2, 0, 1]]  # the landmarks in another order
    >>> torch.allclose(encoder(td)["agents", "entity_embedding"], out, atol=1e-6)
    True
"""

from __future__ import annotations

import math

import torch
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import Tensor, nn
from torch.nn.functional import linear

from marl_gn import keys
from marl_gn.graph import AGGREGATIONS, MLP, GNBlock
from marl_gn.modules import keys as mkeys
from marl_gn.modules.actor import Concat
from marl_gn.modules.local_obs import gather_rows, nearest, relative_positions

ENTITY_FEATURES = 8
"""Numbers per entity: relative position (2), relative velocity (2), type one-hot (3), distance."""
ENTITY_BLOCKS = ("attention", *AGGREGATIONS)
"""``control.entity.block``: attention pooling, or a GN step with that aggregation."""
SELF, LANDMARK, AGENT = range(3)
POS, VEL, TYPE, DIST = slice(0, 2), slice(2, 4), 4, 7  # the columns of a row


def entity_features(
    node_state: Tensor,
    landmark_pos: Tensor,
    landmarks: int | None = None,
    agents: int | None = None,
) -> Tensor:
    """Every agent's entities, the self row first, then landmarks, then other agents.

    Args:
        node_state (Tensor): ``[*B, N, 4]``, columns ``[vx, vy, x, y]``.
        landmark_pos (Tensor): ``[*B, L, 2]``.
        landmarks (int, optional): Keep the ``k`` nearest landmarks (nearest first); ``None``
            for all.
        agents (int, optional): Keep the ``m`` nearest other agents; ``None`` for all.

    Returns:
        Tensor: ``[*B, N, M, 8]`` with ``M = 1 + min(k, L) + min(m, N - 1)`` (rows in the
        module docstring).

    Example:
        >>> state = torch.tensor([[[0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 3.0, 4.0]]])
        >>> f = entity_features(state, torch.tensor([[[0.0, 1.0]]]))
        >>> f.shape  # self, 1 landmark, 1 other agent
        torch.Size([1, 2, 3, 8])
        >>> f[0, 0].tolist()
        [[0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0], \
[3.0, 4.0, 1.0, 0.0, 0.0, 0.0, 1.0, 5.0]]

    Shapes:
        - **node_state:** ``[*B, N, 4]``; **landmark_pos:** ``[*B, L, 2]``
        - **output:** ``[*B, N, M, 8]``
    """
    rel_l, _, dist_a = relative_positions(node_state, landmark_pos)
    n, num_landmarks = node_state.shape[-2], landmark_pos.shape[-2]
    d_l, idx_l = nearest(rel_l.norm(dim=-1), num_landmarks if landmarks is None else landmarks)
    # the self distance is infinite: at most N - 1 agents, never agent i itself
    d_a, idx_a = nearest(dist_a, n - 1 if agents is None else min(agents, n - 1))
    rel_state = node_state.unsqueeze(-3) - node_state.unsqueeze(-2)  # [*B, N, N, 4]: j - i
    k, m = idx_l.shape[-1], idx_a.shape[-1]
    # every row written by slices into one zero tensor (no concatenation of the parts)
    out = node_state.new_zeros(*node_state.shape[:-1], 1 + k + m, ENTITY_FEATURES)
    own, land, mates = out[..., 0, :], out[..., 1 : 1 + k, :], out[..., 1 + k :, :]
    own[..., POS], own[..., VEL] = node_state[..., keys.POS_SLICE], node_state[..., keys.VEL_SLICE]
    land[..., POS] = gather_rows(rel_l, idx_l)
    land[..., DIST] = d_l
    near = gather_rows(rel_state, idx_a)
    mates[..., POS], mates[..., VEL] = near[..., keys.POS_SLICE], near[..., keys.VEL_SLICE]
    mates[..., DIST] = d_a
    for rows, kind in ((own, SELF), (land, LANDMARK), (mates, AGENT)):
        rows[..., TYPE + kind] = 1
    return out


def star_graph(num_entities: int, *, device: torch.device | str | None = None) -> Tensor:
    """Edges from entities ``1 .. M - 1`` to entity ``0`` (agent ``i``): ``[2, M - 1]``.

    Example:
        >>> star_graph(3)
        tensor([[1, 2],
                [0, 0]])
    """
    senders = torch.arange(1, num_entities, device=device)
    return torch.stack([senders, torch.zeros_like(senders)])


def _but_last(mlp: MLP, x: Tensor, start: int = 0) -> Tensor:
    """The layers of ``mlp`` from ``start`` up to its last (linear) one, on ``x``."""
    for layer in list(mlp)[start:-1]:
        x = layer(x)
    return x


class EntitySetEncoder(nn.Module):
    r"""A permutation-invariant map from a set of entity rows, the first being the agent's own,
    to ``D`` numbers (see the module docstring for the maths).

    Args:
        in_features (int): Numbers per entity ``F``.
        out_features (int): Output size ``D``.
        hidden_features (int, default 32): Width ``H`` of the MLPs (and of the attention).
        block (str, default "attention"): ``attention``, or a GN step with ``sum``, ``mean`` or
            ``max`` aggregation (:data:`ENTITY_BLOCKS`).

    Shapes:
        - **input:** ``[*, M, F]``, ``M >= 1``, row 0 the agent's own
        - **output:** ``[*, D]``
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        *,
        hidden_features: int = 32,
        block: str = "attention",
    ) -> None:
        super().__init__()
        if block not in ENTITY_BLOCKS:
            raise ValueError(f"entity.block: unknown {block!r}; choose one of {ENTITY_BLOCKS}")
        self.in_features, self.out_features = in_features, out_features
        self.hidden_features, self.block = hidden_features, block
        h = hidden_features
        if block == "attention":
            self.phi = MLP(in_features, h, hidden_features=h)
            self.query = nn.Linear(h, h)
            self.key = nn.Linear(h, h, bias=False)  # a key bias shifts every score alike
            self.value = nn.Linear(h, h)
            self.rho = MLP(2 * h, out_features, hidden_features=h)
        else:
            self.gn = GNBlock(
                in_features, out_features, edge_out_features=h, hidden_features=h, aggr=block
            )

    def forward(self, x: Tensor) -> Tensor:
        if self.block == "attention":
            return self._attention(x)
        return self._gn_dense(x)

    def _attention(self, x: Tensor) -> Tensor:
        r"""The attention of the module docstring without a ``H x H`` product per entity: with
        :math:`h_j = W_2 z_j + b_2`, :math:`z_j` the hidden layer of :math:`\phi`, the score
        :math:`q \cdot W_k h_j` is :math:`(W_2^\top W_k^\top q) \cdot z_j` plus a term alike
        for every ``j``, and :math:`\sum_j \alpha_j h_j = W_2 \sum_j \alpha_j z_j + b_2`: only
        the first layer runs per entity (1.5x faster at N = 10, forward and backward)."""
        first, last = self.phi[0], self.phi[-1]
        z = _but_last(self.phi, x)  # [*, M, H]: the hidden layer of phi on every entity
        own = self.phi(x[..., 0, :])  # h_0, agent i's own embedding
        query = (self.query(own) @ self.key.weight) @ last.weight
        score = (z * query.unsqueeze(-2)).sum(dim=-1) / math.sqrt(first.out_features)
        pooled = last((score.softmax(dim=-1).unsqueeze(-1) * z).sum(dim=-2))
        return self.rho(torch.cat([own, self.value(pooled)], dim=-1))

    def _gn_dense(self, x: Tensor) -> Tensor:
        r"""Eq. 1-2 on the star graph, densely: the first layer of :math:`\phi^e` split into its
        receiver (agent i, once) and sender (each entity) terms, as ``GNBlock`` does per node;
        for ``sum`` and ``mean`` the last (linear) layer of :math:`\phi^e` applied after the
        aggregation, which it commutes with (once per agent instead of once per entity)."""
        own, others = x[..., 0, :], x[..., 1:, :]
        phi_e, f = self.gn.phi_e, self.in_features
        count = others.shape[-2]
        if count == 0:  # no entity but itself: a node without edges gets zeros
            agg = x.new_zeros(*own.shape[:-1], self.gn.edge_out_features)
        else:
            first, last = phi_e[0], phi_e[-1]
            receiver = linear(own, first.weight[:, :f], first.bias).unsqueeze(-2)
            hidden = _but_last(phi_e, receiver + linear(others, first.weight[:, f:]), 1)
            if self.block == "sum":
                agg = linear(hidden.sum(dim=-2), last.weight) + count * last.bias
            elif self.block == "mean":
                agg = last(hidden.mean(dim=-2))
            else:
                agg = last(hidden).amax(dim=-2)
        return self.gn.phi_v(torch.cat([agg, own], dim=-1))

    def forward_graph(self, x: Tensor) -> Tensor:
        """The GN blocks (``sum``, ``mean``, ``max``) as :class:`~marl_gn.graph.GNBlock`'s
        message passing on :func:`star_graph`: the reference of :meth:`forward`, slower."""
        if self.block == "attention":
            raise ValueError("forward_graph: the attention block is not a GN block")
        edge_index = star_graph(x.shape[-2], device=x.device)
        return self.gn(x, edge_index)[..., 0, :]

    def extra_repr(self) -> str:
        return f"{self.in_features} -> {self.out_features}, block={self.block!r}"


class EntityEncoder(TensorDictModuleBase):
    """Write every agent's entity encoding ``(group, "entity_embedding")`` from the node states and
    landmark positions.

    Args:
        group (str): The group whose agents observe.
        out_features (int, default 32): Encoding size ``D``.
        hidden_features (int, default 32): Width of the encoder's MLPs.
        landmarks (int, optional): Nearest landmarks each agent sees; ``None`` for all.
        agents (int, optional): Nearest other agents each agent sees; ``None`` for all.
        block (str, default "attention"): :data:`ENTITY_BLOCKS`.
        out_key (str, default "entity_embedding"): The leaf written under ``group``
            (``"critic_entity_embedding"`` for a critic's own encoder).

    Reads ``(group, "node_state")`` ``[*B, N, 4]`` and ``"landmark_pos"`` ``[*B, L, 2]``; writes
    ``(group, out_key)`` ``[*B, N, D]``.
    """

    def __init__(
        self,
        group: str,
        *,
        out_features: int = 32,
        hidden_features: int = 32,
        landmarks: int | None = None,
        agents: int | None = None,
        block: str = "attention",
        out_key: str = mkeys.ENTITY_EMBEDDING,
    ) -> None:
        super().__init__()
        for name, value in (("landmarks", landmarks), ("agents", agents)):
            if value is not None and value < 0:
                raise ValueError(f"entity.{name}: must be >= 0 or None (all), got {value}")
        self.group, self.landmarks, self.agents = group, landmarks, agents
        self.encoder = EntitySetEncoder(
            ENTITY_FEATURES, out_features, hidden_features=hidden_features, block=block
        )
        self.in_keys = [keys.group_key(group, keys.NODE_STATE), keys.LANDMARK_POS]
        self.out_keys = [keys.group_key(group, out_key)]

    @property
    def size(self) -> int:
        """Features per agent ``D``."""
        return self.encoder.out_features

    def forward(self, td):
        node_state = td.get(self.in_keys[0])
        landmark_pos = td.get(self.in_keys[1])
        # landmark_pos has no agent dimension; bring it to the node states' batch shape
        landmark_pos = landmark_pos.expand(*node_state.shape[:-2], *landmark_pos.shape[-2:])
        entities = entity_features(node_state, landmark_pos, self.landmarks, self.agents)
        td.set(self.out_keys[0], self.encoder(entities))
        return td


def entity_observation(encoder: EntityEncoder) -> TensorDictSequential:
    """The policy input of ``control.policy_obs: entity``: the encoder, then
    ``(group, "entity_observation")`` = ``[node_state, entity_embedding]``, ``4 + D`` per agent.

    Example:
        >>> from tensordict import TensorDict
        >>> module = entity_observation(EntityEncoder("agents", out_features=8))
        >>> td = TensorDict({("agents", "node_state"): torch.randn(2, 4, 4),
        ...                  "landmark_pos": torch.randn(2, 4, 2)}, [2])
        >>> module(td)["agents", "entity_observation"].shape
        torch.Size([2, 4, 12])
    """
    group = encoder.group
    concat = TensorDictModule(
        Concat(),
        in_keys=[keys.group_key(group, keys.NODE_STATE), encoder.out_keys[0]],
        out_keys=[keys.group_key(group, mkeys.ENTITY_OBSERVATION)],
    )
    return TensorDictSequential(encoder, concat)
