"""mpe2's particle world as batched torch tensors: the world of each task, resets and physics.

:class:`WorldSpec` holds what mpe2's ``Scenario.make_world`` fixes for a task (sizes, ``accel``,
``max_speed``, which entities move, collide or speak); :class:`TorchWorld` holds the state of
``num_envs`` such worlds as ``[B, A, 2]`` / ``[B, L, 2]`` tensors and steps them all at once with
mpe2 1.1.1's ``World.step`` (``mpe2/_mpe_utils/core.py``)::

    u_i  = accel_i * [a_right - a_left, a_up - a_down]        (accel: 5 where the task sets none)
    f_i  = u_i + sum_j c k log(1 + exp(-(|p_i - p_j| - r_i - r_j) / k)) (p_i - p_j) / |p_i - p_j|
    p_i' = p_i + v_i dt                                       (movable entities only)
    v_i' = v_i (1 - damping) + f_i / m dt,  clipped to |v_i'| <= max_speed_i
    c_i' = communication action (zeros for silent agents)

The contact sum runs over every pair of colliding entities (agents and, in simple_tag, the
obstacles) as ``[B, A, A]`` and ``[B, A, L]`` operations on the pairwise differences of
:class:`Geometry`, computed once per state and shared with the observations and rewards.
Scenario rules (observations, rewards) live in :mod:`marl_gn.envs.torch_scenarios`.

Example:
    >>> import torch
    >>> world = TorchWorld(world_spec("simple_spread", 3), num_envs=2)
    >>> world.reset(torch.ones(2, dtype=torch.bool), BatchRandom(2))
    >>> world.pos.shape, world.landmark_pos.shape
    (torch.Size([2, 3, 2]), torch.Size([2, 3, 2]))
"""

from __future__ import annotations

import functools

import torch
from torch import Tensor

from marl_gn.envs.torch_random import BatchRandom
from marl_gn.envs.torch_spec import (  # noqa: F401 (re-exported: the world specs)
    CONTACT_FORCE,
    CONTACT_MARGIN,
    DAMPING,
    DT,
    INF,
    MOVE_DIM,
    SENSITIVITY,
    TASK_KWARGS,
    Role,
    WorldSpec,
    spread_world_scale,
    world_spec,
)


class Geometry:
    """Pairwise terms of one state of the worlds, each computed once and shared by the contact
    forces of the next step, the observations, the rewards and the metrics.

    Differences are ``p_i - p_j`` (agent ``i`` minus agent ``j``) and ``p_i - q_l`` (agent minus
    landmark), held in buffers that the next state overwrites: use them before the world moves.

    Attributes:
        aa_dx, aa_dy, aa_dist (Tensor): Agent-agent differences and distances ``[B, A, A]``
            (``inf`` on the diagonal).
        la_dx, la_dy, la_dist (Tensor): Agent-landmark differences and distances ``[B, A, L]``.
    """

    def __init__(self, world: TorchWorld, buffers: dict[str, Tensor]) -> None:
        self.world = world
        pos, lm = world.pos, world.landmark_pos
        for prefix, other in (("aa", pos), ("la", lm)):
            dx, dy, dist = (buffers[f"{prefix}_{k}"] for k in ("dx", "dy", "dist"))
            torch.sub(pos[..., 0].unsqueeze(2), other[..., 0].unsqueeze(1), out=dx)
            torch.sub(pos[..., 1].unsqueeze(2), other[..., 1].unsqueeze(1), out=dy)
            torch.mul(dx, dx, out=dist).addcmul_(dy, dy).sqrt_()
            if prefix == "aa":  # no agent touches itself: no contact force, no collision
                dist.diagonal(dim1=1, dim2=2).fill_(INF)
            for name, value in (("dx", dx), ("dy", dy), ("dist", dist)):
                setattr(self, f"{prefix}_{name}", value)

    @functools.cached_property
    def touching(self) -> Tensor:
        """``[B, A, A]`` bool: ``|p_i - p_j| < r_i + r_j`` (mpe2's ``is_collision``), false on
        the diagonal."""
        return torch.lt(self.aa_dist, self.world.aa_reach, out=self.world._touch_buffer)

    @functools.cached_property
    def touch_counts(self) -> Tensor:
        """``[B, A]`` int32: the number of other agents each agent touches."""
        return self.touching.sum(-1, dtype=torch.int32)

    @functools.cached_property
    def nearest_agent(self) -> Tensor:
        """``[B, L]``: distance from each landmark to its nearest agent."""
        return self.la_dist.amin(1)


class TorchWorld:
    """The state of ``num_envs`` mpe2 worlds of one task, stepped together.

    Args:
        spec (WorldSpec): The task's world.
        num_envs (int): Batch size ``B``.
        device (str | torch.device, default "cpu"): Where the state lives and is stepped.
        dtype (torch.dtype, default torch.float32): Precision of the state and the physics.

    Attributes:
        pos, vel (Tensor): Agent positions and velocities ``[B, A, 2]``.
        comm (Tensor): Agent communication states ``[B, A, dim_c]``.
        landmark_pos (Tensor): ``[B, L, 2]``.
        goal (Tensor): Goal landmark index ``[B]`` (int64; ``-1``: the task has none).
    """

    def __init__(
        self,
        spec: WorldSpec,
        num_envs: int,
        device: str | torch.device = "cpu",
        dtype: torch.dtype = torch.float32,
    ):
        self.spec, self.num_envs, self.dtype = spec, num_envs, dtype
        self.device = dev = torch.device(device)
        a, lm = spec.num_agents, spec.num_landmarks
        self.pos = torch.zeros(num_envs, a, 2, device=dev, dtype=dtype)
        self.vel = torch.zeros(num_envs, a, 2, device=dev, dtype=dtype)
        self.comm = torch.zeros(num_envs, a, spec.dim_c, device=dev, dtype=dtype)
        self.landmark_pos = torch.zeros(num_envs, lm, 2, device=dev, dtype=dtype)
        self.goal = torch.full((num_envs,), -1, dtype=torch.long, device=dev)
        self.accel = torch.tensor(spec.accel, dtype=dtype, device=dev)[:, None]
        self.max_speed = torch.tensor(spec.max_speed, dtype=dtype, device=dev)[:, None]
        self.movable = torch.tensor(spec.movable, device=dev)[:, None]
        self.limited = bool(torch.isfinite(self.max_speed).any())
        r = torch.tensor(spec.agent_size, dtype=dtype, device=dev)
        r_lm = torch.tensor(spec.landmark_size, dtype=dtype, device=dev)
        c = torch.tensor(spec.agent_collide, device=dev)
        c_lm = torch.tensor(spec.landmark_collide, dtype=torch.bool, device=dev)
        self.aa_reach = r[:, None] + r[None, :]  # [A, A]
        self.la_reach = r[:, None] + r_lm[None, :]  # [A, L]
        eye = torch.eye(a, dtype=torch.bool, device=dev)
        self.others = torch.arange(a, device=dev).expand(a, a)[~eye].view(a, a - 1)  # [A, A-1]
        # Pairs with a contact force (never an agent with itself); landmarks never move.
        self.aa_contact = c[:, None] & c[None, :] & ~eye
        self.la_contact = c[:, None] & c_lm[None, :]
        # Per pair kind: skip it (no pair collides), all pairs (no mask; the agent-agent
        # diagonal has d = inf, hence no force), or a 0/1 mask. Decided here, not per step.
        self._contact_masks: dict[str, Tensor | None] = {}
        for prefix, pairs in (("aa", self.aa_contact | eye), ("la", self.la_contact)):
            if bool(pairs.any()) and (prefix == "la" or bool(self.aa_contact.any())):
                self._contact_masks[prefix] = None if bool(pairs.all()) else pairs.to(dtype)
        self._zero = torch.zeros((), dtype=dtype, device=dev)
        shapes = {"aa": (num_envs, a, a), "la": (num_envs, a, lm)}
        self._buffers = {
            f"{p}_{k}": torch.empty(shape, dtype=dtype, device=dev)
            for p, shape in shapes.items()
            for k in ("dx", "dy", "dist", "pen", "tmp")
        }
        self._touch_buffer = torch.empty(num_envs, a, a, dtype=torch.bool, device=dev)
        self._geometry: Geometry | None = None

    def geometry(self) -> Geometry:
        """The pairwise terms of the current state (computed at the first call after a change)."""
        if self._geometry is None:
            self._geometry = Geometry(self, self._buffers)
        return self._geometry

    def load(self, **state: Tensor) -> None:
        """Overwrite state tensors (``pos``, ``vel``, ``comm``, ``landmark_pos``, ``goal``).

        Args:
            **state (Tensor): New values, each of the attribute's shape.
        """
        for name, value in state.items():
            old = getattr(self, name)
            setattr(self, name, torch.as_tensor(value).to(old).reshape(old.shape))
        self._geometry = None

    def reset(self, mask: Tensor, random: BatchRandom) -> None:
        """mpe2's ``reset_world`` where ``mask`` is true: agents uniform in ``[-1, 1]^2``,
        landmarks in ``[-r, r]^2`` (both times ``world_scale``), zero velocities and
        communication, a uniform goal.

        Args:
            mask (Tensor): bool ``[B]``, the environments to reset.
            random (BatchRandom): The per-environment streams (only the masked ones move on).
        """
        s, a, lm = self.spec, self.spec.num_agents, self.spec.num_landmarks
        m = mask.to(self.device).view(-1, 1, 1)
        u = random.uniform(m.view(-1), 2 * (a + lm) + 1)
        xy = u[:, :-1].to(self.dtype).view(-1, a + lm, 2)
        pos = xy[:, :a] * 2 - 1
        landmarks = xy[:, a:] * (2 * s.landmark_range) - s.landmark_range
        if s.world_scale != 1.0:  # skipped in mpe2's world: its draws stay bit for bit
            pos, landmarks = pos * s.world_scale, landmarks * s.world_scale
        self.pos = torch.where(m, pos, self.pos)
        self.landmark_pos = torch.where(m, landmarks, self.landmark_pos)
        self.vel = self.vel.masked_fill(m, 0.0)
        self.comm = self.comm.masked_fill(m, 0.0)
        if s.num_goals:
            goal = (u[:, -1] * s.num_goals).long().clamp(max=s.num_goals - 1)
            self.goal = torch.where(m.view(-1), goal, self.goal)
        self._geometry = None

    def _pair_forces(self, prefix: str, contact: Tensor | None) -> Tensor:
        """``[B, A, 2]``: sum over the pairs of ``contact`` (0/1; ``None``: all pairs) of
        ``c (p_i - p_j) / d * pen``,
        ``pen = k log(1 + exp(-(d - r_i - r_j) / k))``, from the geometry's buffers."""
        g, k = self.geometry(), CONTACT_MARGIN
        dx, dy, dist = (getattr(g, f"{prefix}_{x}") for x in ("dx", "dy", "dist"))
        pen = self._buffers[f"{prefix}_pen"]
        torch.sub(getattr(self, f"{prefix}_reach"), dist, out=pen).div_(k)
        torch.logaddexp(self._zero, pen, out=pen)  # mpe2's np.logaddexp(0, .)
        pen.mul_(k * CONTACT_FORCE).div_(dist)  # 0 where d = inf (an agent and itself)
        if contact is not None:
            pen.mul_(contact)
        fx = torch.mul(pen, dx, out=self._buffers[f"{prefix}_tmp"]).sum(-1)
        fy = torch.mul(pen, dy, out=self._buffers[f"{prefix}_tmp"]).sum(-1)
        return torch.stack([fx, fy], -1)

    def contact_force(self) -> Tensor:
        """Sum of mpe2's soft contact forces on each agent, ``[B, A, 2]`` (agents with agents
        and with colliding landmarks; zero for agents that do not collide)."""
        force = torch.zeros_like(self.pos)
        for prefix, mask in self._contact_masks.items():
            force = force + self._pair_forces(prefix, mask)
        return force

    def step(self, u: Tensor, c: Tensor) -> None:
        """One ``World.step``: integrate with physical actions ``u`` (already scaled by the
        sensitivity) and set the communication state to ``c``.

        Args:
            u (Tensor): ``[B, A, 2]``; ignored for immovable agents.
            c (Tensor): ``[B, A, dim_c]``; zeros for silent agents.
        """
        force = u + self.contact_force()
        pos = self.pos + self.vel * DT
        vel = self.vel * (1 - DAMPING) + force * DT  # mass 1 in every task
        if self.limited:
            speed = (vel[..., :1].square() + vel[..., 1:].square()).sqrt()
            vel = torch.where(speed > self.max_speed, vel / speed * self.max_speed, vel)
        self.pos = torch.where(self.movable, pos, self.pos)
        self.vel = torch.where(self.movable, vel, self.vel)
        self.comm = c
        self._geometry = None


def world_controls(world: TorchWorld, actions: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
    """mpe2's ``_set_action`` for every agent: the physical force ``u`` ``[B, A, 2]`` and the
    communication ``c`` ``[B, A, dim_c]`` of :meth:`TorchWorld.step`, from each group's actions
    ``[B, N_g, act]`` clipped to ``[0, 1]``.

    Example:
        >>> world = TorchWorld(world_spec("simple_spread", 1), num_envs=1)
        >>> u, c = world_controls(world, {"agents": torch.tensor([[[0.0, 0.0, 1.0, 0.0, 0.0]]])})
        >>> u.tolist()  # a push right, times the acceleration 5
        [[[5.0, 0.0]]]
    """
    s, dev, dtype = world.spec, world.device, world.dtype
    us, cs = [], []
    for g, sl in s.group_slices().items():  # one pass per role
        a = actions[g].to(dev, torch.float32).clamp(0.0, 1.0)
        b, n = a.shape[:2]
        if s.movable[sl.start]:
            # the differences in float32, as mpe2 takes them from float32 actions
            push = torch.stack([a[..., 2] - a[..., 1], a[..., 4] - a[..., 3]], -1)
            us.append(push.to(dtype) * world.accel[sl])
            a = a[..., MOVE_DIM:]
        else:
            us.append(a.new_zeros(b, n, 2, dtype=dtype))
        cs.append(a.new_zeros(b, n, s.dim_c, dtype=dtype) if s.silent[sl.start] else a.to(dtype))
    return torch.cat(us, 1), torch.cat(cs, 1)
