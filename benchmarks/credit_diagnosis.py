"""How much of an agent's reward its own action explains, as N grows (docs/results.md).

Under a fixed behaviour policy (the scripted "unclaimed landmark" rule plus Gaussian noise on the
action, the kind of data a critic learns from), agent ``i``'s H-step discounted return ``R_i`` from
a state depends on every agent's first action and on the noise of the steps after. The share of its
variance that agent ``i``'s own first action explains is the first-order Sobol index

    S_i = Var(E[R_i | a_i]) / Var(R_i)

(per state, then averaged over states and agents), estimated with Jansen's pick-freeze estimator:
``K`` runs from the state with fresh draws of everything (``f(B)``), and for each agent ``K`` runs
that share agent ``i``'s first action with them and redraw the rest (``f(A_B^i)``);
``V_i = Var f(B) - mean (f(B) - f(A_B^i))^2 / 2``. ``S_i`` is the part of the critic's target that
``Q_i(s, a_i, ...)`` can attribute to ``a_i``: what the policy gradient of agent ``i`` learns from.
The rest is noise to a critic that does not read the other agents' actions (DDPG, the local view)
and has to be explained by the other agents' actions for one that does (MADDPG, GN-MADDPG).

Every number: the torch simulator in float64, mpe2's simple_spread (``local_ratio`` 0.5), the
shared reward (``credit=shared``, mpe2's) and the difference reward (``credit=difference``).

Usage:
    python benchmarks/credit_diagnosis.py --ns 3 6 10 30 \
        --out benchmarks/results/credit_diagnosis.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

from marl_gn.envs.policies import MPE2_SENSITIVITY, steer, unclaimed_targets
from marl_gn.envs.torch_random import BatchRandom
from marl_gn.envs.torch_scenarios import reward
from marl_gn.envs.torch_sim import TorchWorld, world_controls
from marl_gn.envs.torch_spec import world_spec


def rule(world: TorchWorld) -> torch.Tensor:
    """The unclaimed-landmark rule's action ``[B, N, 5]`` for every world."""
    node = torch.cat([world.vel, world.pos], -1)
    target = unclaimed_targets(world.pos, world.landmark_pos)
    kw = {"kp": 15.0, "kd": 4.0, "max_force": MPE2_SENSITIVITY, "action_form": "mpe2"}
    return steer(target, node, **kw).to(world.dtype)


def start_states(n: int, states: int, at: tuple[int, ...], sigma: float, seed: int, **kw):
    """``states`` worlds per time in ``at`` reached by the noisy rule from mpe2's starts:
    ``(pos, vel, landmark_pos)``, each ``[len(at) * states, ...]``."""
    world = TorchWorld(world_spec("simple_spread", n, **kw), states, dtype=torch.float64)
    random = BatchRandom(states)
    random.seed(seed)
    world.reset(torch.ones(states, dtype=torch.bool), random)
    gen = torch.Generator().manual_seed(seed)
    out = []
    for t in range(max(at) + 1):
        if t in at:
            out.append((world.pos.clone(), world.vel.clone(), world.landmark_pos.clone()))
        noise = sigma * torch.randn((*world.pos.shape[:2], 5), generator=gen, dtype=world.dtype)
        world.step(*world_controls(world, {"agents": (rule(world) + noise).clamp(0, 1)}))
    return tuple(torch.cat(x) for x in zip(*out, strict=True))


def returns(world: TorchWorld, state, first, noise, gamma: float) -> torch.Tensor:
    """``[M, N]`` discounted returns of ``len(noise) + 1`` steps from ``state`` (repeated to the
    ``M`` worlds): ``first`` the first actions, then the rule plus ``noise[h]``."""
    world.load(pos=state[0], vel=state[1], landmark_pos=state[2])
    total = torch.zeros(first.shape[:2], dtype=world.dtype)
    action = first
    for h in range(len(noise) + 1):
        world.step(*world_controls(world, {"agents": action.clamp(0, 1)}))
        total += gamma**h * reward(world).to(world.dtype)
        if h < len(noise):
            action = rule(world) + noise[h]
    return total


def own_action_share(
    n: int,
    credit: str,
    *,
    states: int,
    k: int,
    horizon: int,
    sigma: float,
    gamma: float,
    seed: int,
    chunk: int,
    own: str = "first",
    **kw,
) -> dict[str, float]:
    """Mean over states and agents of ``V_i`` and ``Var(R_i)``, and their ratio ``S``; ``own``:
    the part of agent ``i``'s first action (``"first"``) or of all its actions over the horizon
    (``"all"``: its own noise at every step, against the other agents' noise)."""
    pos, vel, lm = start_states(n, states, (0, 8, 16), sigma, seed, **kw)
    gen = torch.Generator().manual_seed(seed + 1)
    num, den = 0.0, 0.0
    for s0 in range(0, len(pos), chunk):
        st = [x[s0 : s0 + chunk] for x in (pos, vel, lm)]
        c = len(st[0])
        runs = (n + 1) * k  # f(B), then f(A_B^i) for every agent i
        world = TorchWorld(
            world_spec("simple_spread", n, credit=credit, **kw), c * runs, dtype=torch.float64
        )
        state = [x.repeat_interleave(runs, 0) for x in st]
        world.load(pos=state[0], vel=state[1], landmark_pos=state[2])
        base = rule(world).view(c, n + 1, k, n, 5)
        shape = (c, 2, k, horizon, n, 5)  # [A, B] draws of every step's noise
        draws = sigma * torch.randn(shape, generator=gen, dtype=torch.float64)
        a, b = draws[:, 0], draws[:, 1]  # [c, k, H, n, 5]
        picked = a.unsqueeze(1).repeat(1, n, 1, 1, 1, 1)  # [c, n, k, H, n, 5]: A_B^i
        eye = torch.eye(n, dtype=torch.bool).view(1, n, 1, 1, n, 1)
        steps = torch.arange(horizon) < (1 if own == "first" else horizon)
        picked = torch.where(
            eye & steps.view(1, 1, 1, -1, 1, 1), b.unsqueeze(1), picked
        )  # agent i's first action (own="first") or all its actions from B
        noise = torch.cat([b.unsqueeze(1), picked], 1)  # [c, n + 1, k, H, n, 5]
        first = (base + noise[:, :, :, 0]).view(-1, n, 5)
        later = noise[:, :, :, 1:].reshape(-1, horizon - 1, n, 5).transpose(0, 1)
        r = returns(world, state, first, later, gamma).view(c, n + 1, k, n)
        fb = r[:, 0]  # [c, k, n]
        fab = torch.diagonal(r[:, 1:], dim1=1, dim2=3)  # [c, k, n]: R_i of A_B^i
        var = fb.var(1)  # [c, n]
        v_i = var - 0.5 * (fb - fab).square().mean(1)
        num += float(v_i.sum())
        den += float(var.sum())
    return {
        "own_variance": num / (len(pos) * n),
        "variance": den / (len(pos) * n),
        "share": num / den,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--ns", type=int, nargs="+", default=[3, 6, 10, 30])
    p.add_argument("--states", type=int, default=32, help="start states per time (t = 0, 8, 16)")
    p.add_argument("--k", type=int, default=64, help="pick-freeze samples per state")
    p.add_argument("--horizon", type=int, nargs="+", default=[3, 10])
    p.add_argument("--sigma", type=float, default=0.2, help="behaviour noise on each push")
    p.add_argument("--gamma", type=float, default=0.95)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--chunk", type=int, default=8, help="states simulated at once")
    p.add_argument("--local-ratio", type=float, default=0.5, help="mpe2's local_ratio")
    p.add_argument("--out", type=Path)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    rows = []
    for n in a.ns:
        for horizon in a.horizon:
            for own in ("first", "all"):
                for credit in ("shared", "difference"):
                    t0 = time.perf_counter()
                    got = own_action_share(
                        n,
                        credit,
                        states=a.states,
                        k=a.k,
                        horizon=horizon,
                        sigma=a.sigma,
                        gamma=a.gamma,
                        seed=a.seed,
                        chunk=a.chunk,
                        own=own,
                        local_ratio=a.local_ratio,
                    )
                    rows.append({"N": n, "horizon": horizon, "own": own, "credit": credit, **got})
                    print(
                        f"N={n:3d} H={horizon:2d} own={own:5s} {credit:10s} share of Var(R_i) "
                        f"{got['share']:.3f} (Var {got['variance']:.4f}; "
                        f"{time.perf_counter() - t0:.0f} s)",
                        flush=True,
                    )
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(
            json.dumps({"settings": vars(a) | {"out": str(a.out)}, "rows": rows}, indent=1) + "\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
