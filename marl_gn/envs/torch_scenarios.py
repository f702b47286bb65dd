"""mpe2's scenario rules on batched worlds: observations, rewards, success and colours per task.

Each function reads a :class:`~marl_gn.envs.torch_sim.TorchWorld` and follows the mpe2 1.1.1
scenario of the same name line for line (``mpe2/<task>/<task>.py``, full observability):
observation entries in mpe2's order, rewards as ``SimpleEnv._execute_world_step`` combines them
(simple_spread: ``(1 - local_ratio) * global + local_ratio * local``), the ``is_terminal`` tests of
``terminate_on_success``. All agents of all environments at once: pairwise terms are ``[B, A, A]``
tensors and the "other agents" of each agent one gather with a fixed ``[A, A - 1]`` index.

Example:
    >>> import torch
    >>> from marl_gn.envs.torch_sim import TorchWorld, world_spec
    >>> world = TorchWorld(world_spec("simple_push", None), num_envs=2)
    >>> world.reset(torch.ones(2, dtype=torch.bool), torch.Generator().manual_seed(0))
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


def _flat(x: Tensor) -> Tensor:
    return x.flatten(-2)


def _rel(world: TorchWorld) -> tuple[Tensor, Tensor]:
    """Landmarks and other agents relative to each agent: ``[B, A, 2L]``, ``[B, A, 2(A-1)]``."""
    pos = world.pos
    lm = _flat(world.landmark_pos.unsqueeze(1) - pos.unsqueeze(2))
    others = _flat(pos[:, _others(pos.shape[1], pos.device)] - pos.unsqueeze(2))
    return lm, others


def _goal_pos(world: TorchWorld) -> Tensor:
    """``[B, 1, 2]`` position of each environment's goal landmark."""
    idx = world.goal.clamp(min=0).view(-1, 1, 1).expand(-1, 1, 2)
    return world.landmark_pos.gather(1, idx)


def _goal_colour(table, goal: Tensor) -> Tensor:
    return torch.tensor(table, device=goal.device)[goal]


def _collisions(world: TorchWorld, rows: slice, cols: slice) -> Tensor:
    """``[B, R, C]`` whether agents ``rows`` and ``cols`` overlap (mpe2's ``is_collision``)."""
    p = world.pos
    d = (p[:, rows].unsqueeze(2) - p[:, cols].unsqueeze(1)).square().sum(-1).sqrt()
    size = torch.tensor(world.spec.agent_size, dtype=p.dtype, device=p.device)
    return d < size[rows, None] + size[None, cols]


def observe(world: TorchWorld) -> dict[str, Tensor]:
    """Each group's observations, mpe2's ``Scenario.observation`` for all agents.

    Args:
        world (TorchWorld): The worlds.

    Returns:
        dict[str, Tensor]: Group name to ``[B, N_group, obs]`` float32.
    """
    s, sl = world.spec, world.spec.group_slices()
    vel, pos = world.vel, world.pos
    task = s.task
    if task == "simple_speaker_listener":
        speaker = _goal_colour(LISTENER_LANDMARKS, world.goal).unsqueeze(1).to(pos.dtype)
        rel = _flat(world.landmark_pos - pos[:, 1:2])
        listener = torch.cat([vel[:, 1], rel, world.comm[:, 0]], -1).unsqueeze(1)
        return {"speaker": speaker, "listener": listener}
    lm, others = _rel(world)
    if task == "simple_spread":
        comm = _flat(world.comm[:, _others(s.num_agents, pos.device)])
        return {"agents": torch.cat([vel, pos, lm, others, comm], -1)}
    adv, good = sl["adversaries"], sl["agents"]
    if task == "simple_tag":
        n_adv, n_good = adv.stop, good.stop - good.start
        good_vel = vel[:, good]  # [B, G, 2]
        adv_sees = _flat(good_vel).unsqueeze(1).expand(-1, n_adv, -1)
        good_sees = (
            _flat(good_vel[:, _others(n_good, pos.device)]) if n_good > 1 else vel[:, good, :0]
        )
        head = torch.cat([vel, pos, lm, others], -1)
        return {
            "adversaries": torch.cat([head[:, adv], adv_sees], -1),
            "agents": torch.cat([head[:, good], good_sees], -1),
        }
    goal_rel = _goal_pos(world) - pos  # [B, A, 2]
    if task == "simple_adversary":
        return {
            "adversaries": torch.cat([lm, others], -1)[:, adv],
            "agents": torch.cat([goal_rel, lm, others], -1)[:, good],
        }
    # simple_push: one adversary (agent 0) and one good agent (agent 1)
    colour = _push_agent_colour(world.goal).unsqueeze(1).to(pos.dtype)
    lm_colours = torch.tensor(PUSH_LANDMARKS, dtype=pos.dtype, device=pos.device)
    lm_colours = lm_colours.flatten().expand(len(pos), 1, 6)
    good_obs = [vel[:, good], goal_rel[:, good], colour, lm[:, good], lm_colours, others[:, good]]
    return {
        "adversaries": torch.cat([vel, lm, others], -1)[:, adv],
        "agents": torch.cat(good_obs, -1),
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

    Args:
        world (TorchWorld): The worlds, after :meth:`~TorchWorld.step`.

    Returns:
        Tensor: ``[B, A]``.
    """
    s, sl = world.spec, world.spec.group_slices()
    pos, task = world.pos, world.spec.task
    if task == "simple_spread":
        all_agents = slice(0, s.num_agents)
        d_lm = (world.landmark_pos.unsqueeze(2) - pos.unsqueeze(1)).square().sum(-1).sqrt()
        glob = -d_lm.min(-1).values.sum(-1, keepdim=True)  # [B, 1]
        hits = _collisions(world, all_agents, all_agents).sum(-1) - 1  # minus the agent itself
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
        d_lm = (world.landmark_pos.unsqueeze(2) - world.pos.unsqueeze(1)).square().sum(-1).sqrt()
        return (d_lm.min(-1).values < CAPTURE_RADIUS).all(-1)
    if s.task == "simple_tag":
        sl = s.group_slices()
        return _collisions(world, sl["adversaries"], sl["agents"]).any(1).all(-1)
    return none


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
