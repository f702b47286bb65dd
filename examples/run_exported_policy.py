"""Run a trained marl_gn policy in a plain TorchRL loop: no trainer, no recipe, one file.

    marl-gn train quickstart run.dir=runs/quickstart      # about 3 minutes
    marl-gn export runs/quickstart policy.pt
    python examples/run_exported_policy.py policy.pt --num-agents 6

``marl_gn.load_policy`` returns the deterministic policy as a TensorDict module (it reads each
agent's observation and node state and, for GN-MADDPG, the GN's hidden graph of the step
before; it writes each agent's action), and ``marl_gn.policy_env`` a TorchRL environment of the
task it was trained on, scored on the task's own reward. The quickstart's policy reads a local
view of fixed size with shared parameters, so it runs at any N. The loop is TorchRL's
``EnvBase.rollout``; the score is the mean per-agent return of the episodes.
"""

from __future__ import annotations

import argparse

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

import marl_gn


def run(path: str, num_agents: int | None = None, episodes: int = 8, steps: int = 25) -> dict:
    """Roll the policy in ``path`` out for ``episodes`` episodes side by side; returns the mean
    per-agent return and the rollout's shape."""
    policy = marl_gn.load_policy(path, num_agents=num_agents)
    env = marl_gn.policy_env(path, num_agents=num_agents, num_envs=episodes, seed=1)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        rollout = env.rollout(steps, policy)  # [episodes, steps]
    reward = rollout["next", "agents", "reward"]  # [episodes, steps, N, 1]
    return {
        "return": reward.sum(1).mean().item(),
        "shape": tuple(rollout.batch_size),
        "agents": reward.shape[2],
    }


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("policy", help="a file of `marl-gn export`, or a training run folder")
    p.add_argument("--num-agents", type=int, default=None, help="N (default: as trained)")
    p.add_argument("--episodes", type=int, default=8)
    args = p.parse_args(argv)
    out = run(args.policy, args.num_agents, args.episodes)
    print(f"{out['agents']} agents, {out['shape'][0]} episodes: mean return {out['return']:.3f}")


if __name__ == "__main__":
    main()
