"""How well can a critic's input predict agent i's return, as N grows? (docs/results.md)

Under a fixed behaviour policy (the unclaimed-landmark rule plus Gaussian noise on its pushes)
the torch simulator plays ``--episodes`` episodes of simple_spread; every agent at every step
``t <= 25 - H`` gives one sample: its critic input and its ``H``-step discounted return
``R_i = sum_h gamma^h r_i(t + h)`` (``H`` = 10 by default, so that no sample is cut by the end of
its episode). A critic-sized MLP (2 x 64, ReLU) is fitted to ``R_i`` by regression (Adam, the same
steps for every input) on 80% of the episodes; the number is the R^2 on the other 20%, for

- ``observation``: mpe2's o_i (its landmarks and teammates in index order) and a_i (DDPG's view);
- ``local``: the local view (its 3 nearest landmarks and 2 nearest teammates, nearest first,
  ``control.critic_obs: local``) and a_i;
- ``joint``: every agent's o_j and a_j, agent i's first (MADDPG's view);

with the shared reward (mpe2's) and the difference reward (``credit=difference``). A view that
fits less of the return leaves the policy gradient more noise.

Usage:
    python benchmarks/critic_fit.py --ns 3 6 10 --out benchmarks/results/critic_fit.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
from torch import nn

from marl_gn.envs.policies import MPE2_SENSITIVITY, steer, unclaimed_targets
from marl_gn.envs.torch_random import BatchRandom
from marl_gn.envs.torch_scenarios import observe, reward
from marl_gn.envs.torch_sim import TorchWorld, world_controls
from marl_gn.envs.torch_spec import world_spec
from marl_gn.modules.local_obs import local_observation

STEPS = 25
VIEWS = ("observation", "local", "joint")


def play(n: int, credit: str, episodes: int, sigma: float, seed: int) -> dict[str, torch.Tensor]:
    """``[E, T, N, ...]`` observations, local views, actions and rewards of the noisy rule."""
    world = TorchWorld(world_spec("simple_spread", n, credit=credit), episodes, dtype=torch.float64)
    random = BatchRandom(episodes)
    random.seed(seed)
    world.reset(torch.ones(episodes, dtype=torch.bool), random)
    gen = torch.Generator().manual_seed(seed)
    out: dict[str, list] = {"observation": [], "local": [], "action": [], "reward": []}
    for _ in range(STEPS):
        node = torch.cat([world.vel, world.pos], -1)
        target = unclaimed_targets(world.pos, world.landmark_pos)
        rule = steer(target, node, kp=15.0, kd=4.0, max_force=MPE2_SENSITIVITY, action_form="mpe2")
        noise = sigma * torch.randn(rule.shape, generator=gen)
        action = (rule + noise).clamp(0, 1)
        out["observation"].append(observe(world)["agents"].float())
        local = local_observation(node.float(), world.landmark_pos.float(), 3, 2)
        out["local"].append(local)
        out["action"].append(action)
        world.step(*world_controls(world, {"agents": action}))
        out["reward"].append(reward(world).float())
    return {k: torch.stack(v, 1) for k, v in out.items()}


def samples(data, view: str, horizon: int, gamma: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Inputs ``[E, T', N, D]`` and returns ``[E, T', N]`` of the steps ``t <= 25 - H``."""
    t_max = STEPS - horizon + 1
    r = data["reward"]
    ret = sum(gamma**h * r[:, h : h + t_max] for h in range(horizon))
    act = data["action"][:, :t_max]
    if view == "joint":
        obs = data["observation"][:, :t_max]
        per_agent = torch.cat([obs, act], -1)  # [E, T', N, D]
        n = per_agent.shape[2]
        order = torch.stack([torch.roll(torch.arange(n), -i) for i in range(n)])  # i first
        x = per_agent[:, :, order].flatten(-2)  # [E, T', N, N * D]
    else:
        x = torch.cat([data[view][:, :t_max], act], -1)
    return x, ret


def r_squared(x, y, split: int, steps: int, seed: int) -> float:
    """Held-out R^2 of a 2 x 64 MLP fitted to ``y`` from ``x`` (episodes ``:split`` train)."""
    torch.manual_seed(seed)
    xtr, ytr = x[:split].flatten(0, 2), y[:split].flatten()
    xte, yte = x[split:].flatten(0, 2), y[split:].flatten()
    mean, std = xtr.mean(0), xtr.std(0).clamp(min=1e-6)
    ym, ys = ytr.mean(), ytr.std()
    net = nn.Sequential(
        nn.Linear(x.shape[-1], 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, 1)
    )
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    for _ in range(steps):
        idx = torch.randint(len(xtr), (512,))
        pred = net((xtr[idx] - mean) / std).squeeze(-1)
        loss = (pred - (ytr[idx] - ym) / ys).square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        pred = net((xte - mean) / std).squeeze(-1) * ys + ym
    return float(1 - (pred - yte).square().mean() / yte.var())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--ns", type=int, nargs="+", default=[3, 6, 10])
    p.add_argument("--episodes", type=int, default=2000)
    p.add_argument("--horizon", type=int, default=10)
    p.add_argument("--gamma", type=float, default=0.95)
    p.add_argument("--sigma", type=float, default=0.2)
    p.add_argument("--steps", type=int, default=4000, help="Adam steps per fit")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    rows = []
    for n in a.ns:
        for credit in ("shared", "difference"):
            data = play(n, credit, a.episodes, a.sigma, a.seed)
            for view in VIEWS:
                t0 = time.perf_counter()
                x, y = samples(data, view, a.horizon, a.gamma)
                r2 = r_squared(x, y, int(0.8 * a.episodes), a.steps, a.seed)
                rows.append(
                    {"N": n, "credit": credit, "view": view, "r2": r2, "inputs": x.shape[-1]}
                )
                print(
                    f"N={n:2d} {credit:10s} {view:11s} ({x.shape[-1]:4d} inputs): held-out "
                    f"R^2 {r2:.3f} ({time.perf_counter() - t0:.0f} s)",
                    flush=True,
                )
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(a).items()}
        a.out.write_text(json.dumps({"settings": settings, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
