"""mpe2's scenario rules on batched worlds: observations, rewards, success and colours per task.

Each function reads a :class:`~marl_gn.envs.torch_sim.TorchWorld` and follows the mpe2 1.1.1
scenario of the same name line for line (``mpe2/<task>/<task>.py``, full observability):
observation entries in mpe2's order, rewards as ``SimpleEnv._execute_world_step`` combines them
(simple_spread: ``(1 - local_ratio) * global + local_ratio * local``), the ``is_terminal`` tests of
``terminate_on_success``. All agents of all environments at once: pairwise terms are ``[B, A, A]``
tensors and the "other agents" of each agent one gather with a fixed ``[A, A - 1]`` index.

Example:
    >>> import torch
    >>> from marl_gn.envs.torch_random import BatchRandom
    >>> from marl_gn.envs.torch_sim import TorchWorld, world_spec
    >>> world = TorchWorld(world_spec("simple_push", None), num_envs=2)
    >>> world.reset(torch.ones(2, dtype=torch.bool), BatchRandom(2))
    >>> {g: o.shape[-1] for g, o in observe(world).items()}
    {'adversaries': 8, 'agents': 19}
"""

from __future__ import annotations

import torch
from torch import Tensor

from marl_gn.envs.torch_sim import TorchWorld

CAPTURE_RADIUS = 0.1  # simple_spread's success test
# Colours (mpe2's reset_world): simple_speaker_listener's landmarks, simple_push's landmarks.
LISTENER_LANDMARKS = ((0.65, 0.15, 0.15), (0.15, 0.65, 0.15), (0.15, 0.15, 0.65))
PUSH_LANDMARKS = ((0.1, 0.9, 0.1), (0.1, 0.1, 0.9))


def _others(n: int, device) -> Tensor:
    """``[n, n - 1]``: for each agent, the other agents in order."""
    idx = torch.arange(n, device=device).expand(n, n)
    return idx[~torch.eye(n, dtype=torch.bool, device=device)].view(n, n - 1)


def _goal_pos(world: TorchWorld) -> Tensor:
    """``[B, 1, 2]`` position of each environment's goal landmark."""
    idx = world.goal.clamp(min=0).view(-1, 1, 1).expand(-1, 1, 2)
    return world.landmark_pos.gather(1, idx)


def _goal_colour(table, goal: Tensor) -> Tensor:
    return torch.tensor(table, device=goal.device)[goal]


def _collisions(world: TorchWorld, rows: slice, cols: slice) -> Tensor:
    """``[B, R, C]`` whether agents ``rows`` and ``cols`` overlap (mpe2's ``is_collision``)."""
    return world.geometry().touching[:, rows, cols]


LANDMARKS, OTHERS = "landmarks", "others"


def _assemble(world: TorchWorld, rows: slice, parts: list) -> Tensor:
    """One group's observations ``[B, n, obs]`` float32, written part by part into one new
    tensor: a tensor ``[B, n | 1, w]`` is copied; :data:`LANDMARKS` and :data:`OTHERS` (mpe2's
    ``e.p_pos - agent.p_pos`` for every landmark / other agent, the large parts) are computed
    straight into their slice; an int ``w`` is ``w`` zeros."""
    s, pos = world.spec, world.pos[:, rows]
    b, n = pos.shape[:2]
    size = {LANDMARKS: 2 * s.num_landmarks, OTHERS: 2 * (s.num_agents - 1)}
    widths = [size.get(p, p) if isinstance(p, str | int) else p.shape[-1] for p in parts]
    out = torch.empty(b, n, sum(widths), device=world.device)
    at = 0
    for part, w in zip(parts, widths, strict=True):
        view = out[..., at : at + w]
        at += w
        if isinstance(part, int):
            view.zero_()
        elif isinstance(part, str):
            _relative(world, rows, part, view.unflatten(-1, (w // 2, 2)))
        else:
            view.copy_(part.expand(b, n, w))
    return out


def _relative(world: TorchWorld, rows: slice, part: str, out: Tensor) -> None:
    """Write ``e.p_pos - agent.p_pos`` for the landmarks or the other agents of ``rows`` into
    ``out`` ``[B, n, E, 2]``. Where ``out`` allows it, the ``(x, y)`` pairs are handled as complex
    numbers: the same subtractions, with a long inner loop instead of one of length 2."""
    pos, idx = world.pos, world.others[rows].flatten()
    b, n = out.shape[:2]
    even = out.storage_offset() % 2 == 0 and all(st % 2 == 0 for st in out.stride()[:-2])
    if even and out.stride(-1) == 1:
        pos, out = torch.view_as_complex(pos), torch.view_as_complex(out)
        lm = torch.view_as_complex(world.landmark_pos)
        other = lm.unsqueeze(1) if part is LANDMARKS else pos.index_select(1, idx).view(b, n, -1)
        torch.sub(other, pos[:, rows].unsqueeze(2), out=out)
    else:
        lm = world.landmark_pos.unsqueeze(1)
        other = lm if part is LANDMARKS else pos.index_select(1, idx).view(b, n, -1, 2)
        torch.sub(other, pos[:, rows].unsqueeze(2), out=out)


def observe(world: TorchWorld) -> dict[str, Tensor]:
    """Each group's observations, mpe2's ``Scenario.observation`` for all agents.

    Args:
        world (TorchWorld): The worlds.

    Returns:
        dict[str, Tensor]: Group name to ``[B, N_group, obs]`` float32.
    """
    s, sl = world.spec, world.spec.group_slices()
    vel, pos, task = world.vel, world.pos, s.task
    if task == "simple_speaker_listener":
        speaker = _goal_colour(LISTENER_LANDMARKS, world.goal).unsqueeze(1)
        listener = [vel[:, 1:], LANDMARKS, world.comm[:, :1]]
        return {"speaker": speaker, "listener": _assemble(world, slice(1, 2), listener)}
    if task == "simple_spread":
        agents = slice(0, s.num_agents)
        if all(s.silent):  # the others' comm slots hold their state.c: zeros when silent
            comm = s.dim_c * (s.num_agents - 1)
        else:
            comm = world.comm[:, world.others].flatten(-2)
        return {"agents": _assemble(world, agents, [vel, pos, LANDMARKS, OTHERS, comm])}
    adv, good = sl["adversaries"], sl["agents"]
    if task == "simple_tag":
        n_good = good.stop - good.start
        good_vel = vel[:, good]  # [B, G, 2]
        adv_sees = good_vel.flatten(1).unsqueeze(1)
        good_sees = good_vel[:, _others(n_good, pos.device)].flatten(-2) if n_good > 1 else 0
        head = [vel[:, adv], pos[:, adv], LANDMARKS, OTHERS]
        return {
            "adversaries": _assemble(world, adv, [*head, adv_sees]),
            "agents": _assemble(
                world, good, [vel[:, good], pos[:, good], LANDMARKS, OTHERS, good_sees]
            ),
        }
    goal_rel = _goal_pos(world) - pos  # [B, A, 2]
    if task == "simple_adversary":
        return {
            "adversaries": _assemble(world, adv, [LANDMARKS, OTHERS]),
            "agents": _assemble(world, good, [goal_rel[:, good], LANDMARKS, OTHERS]),
        }
    # simple_push: one adversary (agent 0) and one good agent (agent 1)
    colour = _push_agent_colour(world.goal).unsqueeze(1)
    lm_colours = torch.tensor(PUSH_LANDMARKS, device=pos.device).flatten().view(1, 1, 6)
    good_obs = [vel[:, good], goal_rel[:, good], colour, LANDMARKS, lm_colours, OTHERS]
    return {
        "adversaries": _assemble(world, adv, [vel[:, adv], LANDMARKS, OTHERS]),
        "agents": _assemble(world, good, good_obs),
    }


def _push_agent_colour(goal: Tensor) -> Tensor:
    """simple_push's good agent: grey with ``+0.5`` in the channel of its goal's colour."""
    base = torch.full((len(goal), 3), 0.25, device=goal.device, dtype=torch.float64)
    return base + 0.5 * torch.nn.functional.one_hot(goal + 1, 3).to(base.dtype)


def _bound(x: Tensor) -> Tensor:
    """simple_tag's penalty for leaving the arena, per coordinate ``|x|``."""
    return torch.where(
        x < 0.9, 0.0, torch.where(x < 1.0, (x - 0.9) * 10, torch.exp(2 * x - 2).clamp(max=10))
    )


def reward(world: TorchWorld) -> Tensor:
    """Every agent's reward after a step, ``[B, A]`` float32 (agents in simulator order).

    simple_spread's global part is mpe2's shared ``G = -sum_l min_j d(j, l)`` or, with
    ``credit="difference"``, agent ``i``'s difference reward ``D_i = G - G_{-i}`` (Wolpert and
    Tumer's, ``G_{-i}`` with agent ``i`` removed from the world): the sum, over the landmarks
    that ``i`` is the nearest agent to, of the second-nearest agent's distance minus ``i``'s;
    0 for an agent nearest to none. ``D_i`` changes with agent ``i``'s position exactly as ``G``
    does (``G_{-i}`` does not depend on it), and does not grow with ``N``. With
    ``coverage="mean"`` either is divided by the number of landmarks (a scale that does not grow
    with N). A step's reward reads the positions after it, ``p + v dt`` with the velocity from
    before it (:mod:`~marl_gn.envs.torch_sim`), so it does not depend on that step's action:
    the one-step "agent ``i`` at a default action" counterfactual of difference rewards is 0
    here, which is why agent ``i`` is removed instead.

    Args:
        world (TorchWorld): The worlds, after :meth:`~TorchWorld.step`.

    Returns:
        Tensor: ``[B, A]``.
    """
    s, sl = world.spec, world.spec.group_slices()
    pos, task = world.pos, world.spec.task
    if task == "simple_spread":
        g = world.geometry()
        glob = -g.nearest_agent.sum(-1, keepdim=True)  # [B, 1]
        if s.credit == "difference":
            glob = _difference(g.la_dist)
        if s.coverage == "mean":
            glob = glob / s.num_landmarks
        hits = g.touch_counts
        return glob * (1 - s.local_ratio) + (-hits.to(pos.dtype)) * s.local_ratio
    if task == "simple_speaker_listener":
        d2 = (pos[:, 1:2] - _goal_pos(world)).square().sum(-1)
        return (-d2).expand(-1, 2)
    adv, good = sl["adversaries"], sl["agents"]
    if task == "simple_tag":
        hit = _collisions(world, adv, good).to(pos.dtype)  # [B, n_adv, G]
        adv_rew = (10 * hit.sum((1, 2))).unsqueeze(1).expand(-1, adv.stop)
        good_rew = -10 * hit.sum(1) - _bound(pos[:, good].abs()).sum(-1)
        return torch.cat([adv_rew, good_rew], 1)
    d_goal = (pos - _goal_pos(world)).square().sum(-1).sqrt()  # [B, A]
    nearest_good = d_goal[:, good].min(-1, keepdim=True).values
    if task == "simple_adversary":
        adv_rew = -d_goal[:, adv]
        good_rew = (-nearest_good + d_goal[:, adv].sum(-1, keepdim=True)).expand(-1, good.stop - 1)
        return torch.cat([adv_rew, good_rew], 1)
    return torch.cat([nearest_good - d_goal[:, adv], -d_goal[:, good]], 1)  # simple_push


def _difference(la_dist: Tensor) -> Tensor:
    """``[B, A]``: each agent's difference reward of simple_spread's coverage term from the
    agent-landmark distances ``[B, A, L]`` (:func:`reward`)."""
    two = la_dist.topk(2, dim=1, largest=False)  # [B, 2, L], nearest and second-nearest agent
    margin = two.values[:, 1] - two.values[:, 0]  # [B, L]
    out = torch.zeros(la_dist.shape[:2], dtype=la_dist.dtype, device=la_dist.device)
    return out.scatter_add_(1, two.indices[:, 0], margin)


def terminal(world: TorchWorld) -> Tensor:
    """mpe2's ``is_terminal`` per environment, ``[B]`` bool (false unless
    ``terminate_on_success``): every landmark covered (simple_spread), every prey caught
    (simple_tag).

    Args:
        world (TorchWorld): The worlds.

    Returns:
        Tensor: ``[B]`` bool.
    """
    s = world.spec
    none = torch.zeros(world.num_envs, dtype=torch.bool, device=world.device)
    if not s.terminate_on_success:
        return none
    if s.task == "simple_spread":
        return (world.geometry().nearest_agent < CAPTURE_RADIUS).all(-1)
    if s.task == "simple_tag":
        sl = s.group_slices()
        return _collisions(world, sl["adversaries"], sl["agents"]).any(1).all(-1)
    return none


def spread_metrics(world: TorchWorld) -> dict[str, Tensor]:
    """simple_spread's metrics (:func:`marl_gn.envs.metrics.spread_metrics`) from the geometry
    the rewards already computed.

    Args:
        world (TorchWorld): simple_spread worlds.

    Returns:
        dict[str, Tensor]: ``collisions``, ``min_dist_sum``, ``landmarks_covered``, ``[B]``.
    """
    g = world.geometry()
    return {
        "collisions": (g.touch_counts.sum(-1) // 2).float(),
        "min_dist_sum": g.nearest_agent.sum(-1).float(),
        "landmarks_covered": (g.nearest_agent < CAPTURE_RADIUS).sum(-1).float(),
    }


def colours(world: TorchWorld, env_index: int) -> tuple[Tensor, Tensor]:
    """The colours mpe2's ``reset_world`` gives the agents and landmarks of one environment.

    Args:
        world (TorchWorld): The worlds.
        env_index (int): Which environment.

    Returns:
        tuple[Tensor, Tensor]: Agent colours ``[A, 3]`` and landmark colours ``[L, 3]`` in
        ``[0, 1]``.
    """
    s = world.spec
    goal = int(world.goal[env_index])
    adv = torch.tensor(s.adversary)[:, None]
    agents = torch.full((s.num_agents, 3), 0.25)
    landmarks = torch.full((s.num_landmarks, 3), 0.25)
    if s.task == "simple_spread":
        agents[:] = torch.tensor([0.35, 0.35, 0.85])
    elif s.task == "simple_speaker_listener":
        landmarks = torch.tensor(LISTENER_LANDMARKS)
        agents[1] = landmarks[goal] + 0.45
    elif s.task == "simple_tag":
        agents = torch.where(
            adv, torch.tensor([0.85, 0.35, 0.35]), torch.tensor([0.35, 0.85, 0.35])
        )
    elif s.task == "simple_adversary":
        agents = torch.where(
            adv, torch.tensor([0.85, 0.35, 0.35]), torch.tensor([0.35, 0.35, 0.85])
        )
        landmarks[:] = 0.15
        landmarks[goal] = torch.tensor([0.15, 0.65, 0.15])
    else:  # simple_push
        landmarks = torch.tensor(PUSH_LANDMARKS)
        agents[0] = torch.tensor([0.75, 0.25, 0.25])
        agents[1] = _push_agent_colour(torch.tensor([goal]))[0].float()
    return agents, landmarks
