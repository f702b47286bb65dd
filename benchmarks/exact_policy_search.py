"""Can the tuned recipe's policy, on its local view, beat the scripted rules when it learns from the
exact return instead of a critic? (docs/results.md, the diagnosis of "Do the agents learn?")

The policy class of ``spread_tuned`` (one shared MLP, 2 x 64 hidden units, on agent i's local
view: its velocity and position, its 3 nearest landmarks and 2 nearest teammates, nearest first;
a tanh onto mpe2's [0, 1]^5 pushes) is trained by evolution strategies (OpenAI-ES: antithetic
Gaussian perturbations of every weight, centred-rank fitness, Adam) on the exact mean return of
batches of simulated episodes, the shared reward of mpe2's simple_spread (``local_ratio`` 0.5).
No critic, no credit assignment: every perturbation is scored by the team's return itself, on the
same start states for every member of a generation. If this policy class, so optimized, scores
above the unclaimed-landmark rule, the policy's inputs and size are not what holds the RL agents
under it, and the critics' learning signal is.

Scores are normalized as ``final/normalized_score`` (0: uniform random actions, 1: the greedy
expert's Hungarian assignment), with the random, greedy and scripted returns measured here on the
same evaluation starts (``--eval-episodes`` from the torch simulator's seed 10**6; not the
evaluator's episodes, so comparable with the table's rules only roughly).

Usage:
    python benchmarks/exact_policy_search.py --ns 3 6 10 --generations 300 \\
        --out benchmarks/results/exact_policy_search.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import torch

from marl_gn.envs.policies import (
    MPE2_SENSITIVITY,
    hungarian_targets,
    nearest_targets,
    steer,
    unclaimed_targets,
)
from marl_gn.envs.torch_random import BatchRandom
from marl_gn.envs.torch_scenarios import reward
from marl_gn.envs.torch_sim import TorchWorld, world_controls
from marl_gn.envs.torch_spec import world_spec
from marl_gn.modules.local_obs import local_observation, local_observation_size

STEPS, LANDMARKS, TEAMMATES = 25, 3, 2


class Population:
    """``P`` MLPs ``size -> hidden -> hidden -> 5`` (ReLU, tanh onto [0, 1]) as flat vectors."""

    def __init__(self, size: int, hidden: int) -> None:
        self.shapes = [(size, hidden), (hidden,), (hidden, hidden), (hidden,), (hidden, 5), (5,)]
        self.numel = sum(math.prod(s) for s in self.shapes)

    def init(self, gen: torch.Generator) -> torch.Tensor:
        """PyTorch's default ``nn.Linear`` initialisation, flat."""
        parts = []
        for weight, bias in zip(self.shapes[::2], self.shapes[1::2], strict=True):
            bound = 1 / math.sqrt(weight[0])  # fan-in
            for shape in (weight, bias):
                parts.append((torch.rand(shape, generator=gen) * 2 - 1).flatten() * bound)
        return torch.cat(parts)

    def act(self, theta: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """``theta`` ``[P, numel]``, inputs ``[P, M, size]``: actions ``[P, M, 5]``."""
        ws, start = [], 0
        for shape in self.shapes:
            n = math.prod(shape)
            ws.append(theta[:, start : start + n].view(-1, *shape))
            start += n
        h = torch.relu(torch.baddbmm(ws[1].unsqueeze(1), x, ws[0]))
        h = torch.relu(torch.baddbmm(ws[3].unsqueeze(1), h, ws[2]))
        return (1 + torch.tanh(torch.baddbmm(ws[5].unsqueeze(1), h, ws[4]))) / 2


def worlds(n: int, count: int, seed: int) -> TorchWorld:
    """``count`` simple_spread worlds at mpe2's starts of seeds ``seed, seed + 1, ...``."""
    world = TorchWorld(world_spec("simple_spread", n), count, dtype=torch.float64)
    random = BatchRandom(count)
    random.seed(seed)
    world.reset(torch.ones(count, dtype=torch.bool), random)
    return world


def episode_return(world: TorchWorld, policy) -> torch.Tensor:
    """Every world's episode return per agent (mean over agents of the summed rewards), ``[B]``;
    ``policy(world) -> [B, N, 5]``."""
    total = torch.zeros(world.num_envs, dtype=torch.float64)
    for _ in range(STEPS):
        world.step(*world_controls(world, {"agents": policy(world)}))
        total += reward(world).mean(-1)
    return total


def scripted(rule):
    def policy(world):
        target = rule(world.pos, world.landmark_pos)
        node = torch.cat([world.vel, world.pos], -1)
        return steer(target, node, kp=15.0, kd=4.0, max_force=MPE2_SENSITIVITY, action_form="mpe2")

    return policy


def claims(pos: torch.Tensor, landmarks: torch.Tensor, k: int) -> torch.Tensor:
    """``[B, N, k]``: for agent i's ``k`` nearest landmarks (nearest first), the nearest other
    agent's distance to it minus i's (> 0: no teammate is closer, the landmark is i's to take)."""
    d = torch.cdist(pos, landmarks)  # [B, N, L]
    two = d.topk(2, dim=1, largest=False)  # [B, 2, L]
    first_is_i = two.indices[:, :1] == torch.arange(pos.shape[1]).view(1, -1, 1)
    other = torch.where(first_is_i, two.values[:, 1:2], two.values[:, :1])  # [B, N, L]
    idx = d.topk(min(k, d.shape[-1]), dim=-1, largest=False).indices
    return (other - d).gather(-1, idx)


def population_policy(net: Population, theta: torch.Tensor, n: int, with_claims: bool = False):
    """The policy of ``P`` members on worlds laid out ``[P * E]``, ``E`` per member; with
    ``with_claims`` the local view carries :func:`claims` of its landmarks as well."""
    p = len(theta)

    def policy(world):
        node = torch.cat([world.vel, world.pos], -1).float()
        obs = local_observation(node, world.landmark_pos.float(), LANDMARKS, TEAMMATES)
        if with_claims:
            extra = claims(world.pos.float(), world.landmark_pos.float(), LANDMARKS)
            obs = torch.cat([obs, extra], -1)
        return net.act(theta, obs.view(p, -1, obs.shape[-1])).reshape(-1, n, 5)

    return policy


def centred_ranks(x: torch.Tensor) -> torch.Tensor:
    ranks = torch.empty_like(x)
    ranks[x.argsort()] = torch.arange(len(x), dtype=x.dtype)
    return ranks / (len(x) - 1) - 0.5


def search(n: int, a) -> dict:
    gen = torch.Generator().manual_seed(a.seed)
    size = local_observation_size(LANDMARKS, TEAMMATES) + (LANDMARKS if a.claims else 0)
    net = Population(size, a.hidden)
    theta = net.init(gen)
    adam_m, adam_v = torch.zeros_like(theta), torch.zeros_like(theta)
    refs = {}
    for name, policy in (
        ("greedy", scripted(hungarian_targets)),
        ("nearest_landmark", scripted(nearest_targets)),
        ("unclaimed_landmark", scripted(unclaimed_targets)),
    ):
        refs[name] = float(episode_return(worlds(n, a.eval_episodes, 10**6), policy).mean())
    rand_gen = torch.Generator().manual_seed(0)
    refs["random"] = float(
        episode_return(
            worlds(n, a.eval_episodes, 10**6),
            lambda w: torch.rand(w.num_envs, n, 5, generator=rand_gen),
        ).mean()
    )

    def score(ret: float) -> float:
        return (ret - refs["random"]) / (refs["greedy"] - refs["random"])

    curve, t0 = [], time.perf_counter()
    half = a.population // 2
    for g in range(a.generations):
        eps = torch.randn(half, net.numel, generator=gen)
        members = torch.cat([theta + a.sigma * eps, theta - a.sigma * eps])
        world = repeated(worlds(n, a.episodes, a.seed * 10**5 + g * a.episodes), a.population)
        with torch.no_grad():
            ret = episode_return(world, population_policy(net, members, n, a.claims))
        fitness = centred_ranks(ret.view(a.population, a.episodes).mean(1)).float()
        grad = -(fitness[:half] - fitness[half:]) @ eps / (a.population * a.sigma)
        grad += a.weight_decay * theta
        adam_m = 0.9 * adam_m + 0.1 * grad
        adam_v = 0.999 * adam_v + 0.001 * grad.square()
        step = (
            a.lr
            * (adam_m / (1 - 0.9 ** (g + 1)))
            / ((adam_v / (1 - 0.999 ** (g + 1))).sqrt() + 1e-8)
        )
        theta = theta - step
        if (g + 1) % a.eval_every == 0 or g + 1 == a.generations:
            ev = worlds(n, a.eval_episodes, 10**6)
            with torch.no_grad():
                r = float(
                    episode_return(ev, population_policy(net, theta[None], n, a.claims)).mean()
                )
            curve.append(
                {
                    "generation": g + 1,
                    "episodes": (g + 1) * a.population * a.episodes,
                    "return": r,
                    "normalized_score": score(r),
                }
            )
            print(
                f"N={n} generation {g + 1}: {score(r):.3f} ({time.perf_counter() - t0:.0f} s)",
                flush=True,
            )
    return {
        "N": n,
        "references": {k: score(v) for k, v in refs.items()},
        "reference_returns": refs,
        "final": curve[-1]["normalized_score"],
        "curve": curve,
        "seconds": time.perf_counter() - t0,
    }


def repeated(world: TorchWorld, times: int) -> TorchWorld:
    """``times`` copies of ``world``'s batch, one after the other (every member of a
    generation starts from the same states)."""
    out = TorchWorld(world.spec, world.num_envs * times, dtype=world.dtype)
    out.load(**{k: getattr(world, k).repeat(times, 1, 1) for k in ("pos", "vel", "landmark_pos")})
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--ns", type=int, nargs="+", default=[3, 6, 10])
    p.add_argument("--generations", type=int, default=300)
    p.add_argument("--population", type=int, default=64, help="members (antithetic pairs x 2)")
    p.add_argument("--episodes", type=int, default=16, help="episodes per member per generation")
    p.add_argument("--sigma", type=float, default=0.05)
    p.add_argument("--lr", type=float, default=0.02)
    p.add_argument("--weight-decay", type=float, default=0.005)
    p.add_argument("--hidden", type=int, default=64)
    p.add_argument("--eval-episodes", type=int, default=200)
    p.add_argument("--eval-every", type=int, default=25)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--claims", action="store_true", help="the local view with landmark claims")
    p.add_argument("--out", type=Path)
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    rows = [search(n, a) for n in a.ns]
    for r in rows:
        refs = ", ".join(f"{k} {v:.2f}" for k, v in r["references"].items())
        print(f"N={r['N']}: ES policy {r['final']:.3f} ({refs}; {r['seconds']:.0f} s)")
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(a).items()}
        a.out.write_text(json.dumps({"settings": settings, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
