"""A local observation of fixed size, so that one policy runs at any number of agents.

MPE's observation ``o_i`` of Cooperative Navigation holds the relative position of *every* landmark
and *every* other agent, so its size grows with ``N`` and no policy trained on it runs at another
``N``. :class:`LocalObservation` builds instead, from the physical state that the environment
writes (``(group, "node_state")`` and ``"landmark_pos"``), agent i's own velocity and position
followed by the relative positions of its ``k`` nearest landmarks and ``m`` nearest teammates,
nearest first, each with a presence flag (a slot is zeros with flag 0 when fewer exist)::

    [vx, vy, x, y,  (dx, dy, 1) x k landmarks,  (dx, dy, 1) x m agents]   size 4 + 3 (k + m)

With ``k = N`` and ``m = N - 1`` it holds what ``o_i`` holds about positions (``o_i`` has no
presence flags, and sorts by index, not distance). Together with the GN embedding ``E_i``, which
summarizes all agents whatever their number, it is the N-independent policy input of
``control.policy_obs: local`` (``marl-gn evaluate RUN --num-agents N``).

Example:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> module = LocalObservation("agents", landmarks=2, agents=1)
    >>> state = torch.tensor([[[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]])  # [vx, vy, x, y]
    >>> landmarks = torch.tensor([[[0.0, 3.0], [0.5, 0.0]]])
    >>> td = TensorDict({("agents", "node_state"): state, "landmark_pos": landmarks}, [1])
    >>> module(td)["agents", "local_observation"][0, 0].tolist()
    [0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 1.0, 0.0, 3.0, 1.0, 1.0, 0.0, 1.0]
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch
from tensordict.nn import TensorDictModuleBase
from torch import Tensor

from marl_gn import keys
from marl_gn.compat import tensor_version
from marl_gn.modules import keys as mkeys

SLOT = 3  # dx, dy, present

_PASSES: list[tuple[tuple, tuple[Tensor, ...], Tensor, int]] | None = None
"""The passes of :func:`shared_local_observations` while it is active: the key, the inputs
(held, so that their memory cannot pass to another tensor while the block lasts), the result and
its version."""


@contextmanager
def shared_local_observations() -> Iterator[None]:
    """Within the block, :class:`LocalObservation` calls on the same input tensors share one pass.

    One update reads the local view up to four times on two inputs (the actor and the critic at
    ``t``, the target actor and the target critic at ``t + 1``). A call whose node states and
    landmark positions are the very tensors of an earlier call (the same memory, shape, strides
    and version), with the same ``landmarks`` and ``agents``, returns the earlier result, which
    is what a second pass computes bit for bit (the view has no parameters). Inputs that require
    gradients are never shared, and nothing is shared outside the block. A block inside another
    starts from the outer block's passes (those of :meth:`LocalObservation.share` among them).
    """
    global _PASSES
    outer = _PASSES
    _PASSES = [] if outer is None else list(outer)
    try:
        yield
    finally:
        _PASSES = outer


def _key(sizes: tuple[int, int], tensors: tuple[Tensor, ...]) -> tuple:
    return (
        *sizes,
        *(
            (t.data_ptr(), tuple(t.shape), t.stride(), t.dtype, t.device, tensor_version(t))
            for t in tensors
        ),
    )


def local_observation_size(landmarks: int, agents: int) -> int:
    """Size of :func:`local_observation` per agent: ``4 + 3 * (landmarks + agents)``."""
    return keys.NODE_STATE_DIM + SLOT * (landmarks + agents)


def nearest(dist: Tensor, k: int) -> tuple[Tensor, Tensor]:
    """The ``min(k, M)`` smallest of ``dist`` ``[..., M]``, nearest first.

    The one nearest-entity selection of the modules layer (:func:`local_observation` and
    :func:`~marl_gn.modules.entity.entity_features`).

    Returns:
        (Tensor, LongTensor): Their distances and indices, ``[..., min(k, M)]`` each.
    """
    return dist.topk(min(k, dist.shape[-1]), dim=-1, largest=False)


def gather_rows(x: Tensor, idx: Tensor) -> Tensor:
    """Rows ``idx`` ``[..., k]`` of ``x`` ``[..., M, F]`` along ``M``: ``[..., k, F]``."""
    return x.gather(-2, idx.unsqueeze(-1).expand(*idx.shape, x.shape[-1]))


def relative_positions(node_state: Tensor, landmark_pos: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Every landmark's and every agent's position relative to each agent ``i``.

    Args:
        node_state (Tensor): ``[*B, N, 4]``, columns ``[vx, vy, x, y]``.
        landmark_pos (Tensor): ``[*B, L, 2]``.

    Returns:
        (Tensor, Tensor, Tensor): ``rel_l`` ``[*B, N, L, 2]`` (landmark l - agent i), ``rel_a``
        ``[*B, N, N, 2]`` (agent j - agent i) and the agents' distances ``[*B, N, N]``, infinite
        for ``j = i`` (an agent is not its own teammate).
    """
    pos = node_state[..., keys.POS_SLICE]
    n = pos.shape[-2]
    rel_l = landmark_pos.unsqueeze(-3) - pos.unsqueeze(-2)  # [*B, N, L, 2]: landmark l - agent i
    rel_a = pos.unsqueeze(-3) - pos.unsqueeze(-2)  # [*B, N, N, 2]: agent j - agent i
    self_mask = torch.eye(n, dtype=torch.bool, device=pos.device)
    dist_a = rel_a.norm(dim=-1).masked_fill(self_mask, float("inf"))
    return rel_l, rel_a, dist_a


def _nearest(rel: Tensor, dist: Tensor, k: int) -> Tensor:
    """The ``k`` entries of ``rel`` ``[..., M, 2]`` nearest by ``dist`` ``[..., M]`` with flags.

    Returns ``[..., k * 3]``; slots beyond ``M`` (or with infinite distance) are zeros.
    """
    lead = rel.shape[:-2]
    available = min(k, rel.shape[-2])
    out = rel.new_zeros((*lead, k, SLOT))
    if available:
        d, idx = nearest(dist, available)
        near = gather_rows(rel, idx)
        present = torch.isfinite(d).unsqueeze(-1)
        out[..., :available, :2] = torch.where(present, near, torch.zeros_like(near))
        out[..., :available, 2:] = present.to(rel.dtype)
    return out.flatten(-2)


def local_observation(node_state: Tensor, landmark_pos: Tensor, landmarks: int, agents: int):
    """Agent i's velocity, position and its nearest landmarks and teammates, fixed size.

    Args:
        node_state (Tensor): ``[*B, N, 4]``, columns ``[vx, vy, x, y]``.
        landmark_pos (Tensor): ``[*B, L, 2]``.
        landmarks (int): Nearest landmarks kept (``k``).
        agents (int): Nearest other agents kept (``m``).

    Returns:
        Tensor: ``[*B, N, 4 + 3 (k + m)]`` (see the module docstring for the layout).
    """
    rel_l, rel_a, dist_a = relative_positions(node_state, landmark_pos)
    parts = [node_state, _nearest(rel_l, rel_l.norm(dim=-1), landmarks)]
    parts.append(_nearest(rel_a, dist_a, agents))
    return torch.cat(parts, dim=-1)


class LocalObservation(TensorDictModuleBase):
    """Write ``(group, "local_observation")`` from the node states and landmark positions.

    Args:
        group (str): The group whose agents observe.
        landmarks (int, default 3): Nearest landmarks kept per agent.
        agents (int, default 2): Nearest teammates kept per agent.

    Reads ``(group, "node_state")`` ``[*B, N, 4]`` and ``"landmark_pos"`` ``[*B, L, 2]``; writes
    ``(group, "local_observation")`` ``[*B, N, size]`` with ``size`` given by :attr:`size`. It has
    no parameters: the result depends on the data only.
    """

    def __init__(self, group: str, *, landmarks: int = 3, agents: int = 2) -> None:
        super().__init__()
        if landmarks < 0 or agents < 0:
            raise ValueError(f"landmarks and agents must be >= 0, got {landmarks}, {agents}")
        self.group, self.landmarks, self.agents = group, landmarks, agents
        self.in_keys = [keys.group_key(group, keys.NODE_STATE), keys.LANDMARK_POS]
        self.out_keys = [keys.group_key(group, mkeys.LOCAL_OBSERVATION)]

    @property
    def size(self) -> int:
        """Features per agent."""
        return local_observation_size(self.landmarks, self.agents)

    def forward(self, td):
        node_state, landmark_pos = self._inputs(td)
        td.set(self.out_keys[0], self._observe(node_state, landmark_pos))
        return td

    def _inputs(self, td) -> tuple[Tensor, Tensor]:
        node_state = td.get(self.in_keys[0])
        landmark_pos = td.get(self.in_keys[1])
        # landmark_pos has no agent dimension; bring it to the node states' batch shape
        return node_state, landmark_pos.expand(*node_state.shape[:-2], *landmark_pos.shape[-2:])

    def share(self, td) -> bool:
        """Inside :func:`shared_local_observations`, make the view that ``td`` holds at this
        module's output key the result of a call on ``td``'s node states and landmarks (a
        replayed view, computed when the transition was stored: the same numbers).

        Returns:
            bool: Whether it was registered (``False`` outside the block, or where ``td`` holds
            no view).
        """
        view = td.get(self.out_keys[0], None)
        if _PASSES is None or view is None:
            return False
        node_state, landmark_pos = self._inputs(td)
        key = _key((self.landmarks, self.agents), (node_state, landmark_pos))
        _PASSES.append((key, (node_state, landmark_pos), view, tensor_version(view)))
        return True

    def _observe(self, node_state: Tensor, landmark_pos: Tensor) -> Tensor:
        """:func:`local_observation`, or the result of an equal call inside
        :func:`shared_local_observations`."""
        sizes = (self.landmarks, self.agents)
        if _PASSES is None or node_state.requires_grad or landmark_pos.requires_grad:
            return local_observation(node_state, landmark_pos, *sizes)
        key = _key(sizes, (node_state, landmark_pos))
        for past, _, result, version in _PASSES:
            if past == key and tensor_version(result) == version:
                return result
        result = local_observation(node_state, landmark_pos, *sizes)
        _PASSES.append((key, (node_state, landmark_pos), result, tensor_version(result)))
        return result
