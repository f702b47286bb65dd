"""GN-MADDPG on Cooperative Navigation, written with TorchRL's pieces and marl_gn's modules.

The paper's algorithm (Multi-Agent Reinforcement Learning using Graph Networks): a recurrent GN
module runs over all agents and gives each agent a fixed-size embedding E_i; the critic of agent
i sees (o_i, a_i, E_i) instead of MADDPG's concatenation of every observation and action, and
the policy sees (o_i, E_i). The GN module is trained by the critic loss (``joint`` mode).

One file, top to bottom: settings, environment (marl_gn's batched torch simulator of mpe2's
simple_spread), modules (``marl_gn.modules``), TorchRL's ``Collector``, replay buffer,
``DDPGLoss`` and ``SoftUpdate``, the loop, and an evaluation that prints the normalized score
(0: random actions, 1: the scripted greedy expert, on the same episodes)::

    python examples/gn_maddpg_torchrl.py                 # 3 agents, 60k frames (minutes)
    python examples/gn_maddpg_torchrl.py --agents 4 --frames 100000 --seed 1
    python examples/gn_maddpg_torchrl.py --tiny          # a few seconds (the tests)

``DDPGLoss`` recomputes every agent's action in its actor loss; with this embedding (on node
states only) critic i reads only its own action, so that is openai/maddpg's actor update. The
``marl-gn train`` recipes add more (TD3, local observations, checkpoints): recipes/.
"""

from __future__ import annotations

import argparse
import time

import torch
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import DDPGLoss, SoftUpdate, ValueEstimators

from marl_gn.envs import (
    GreedySpreadPolicy,
    RandomPolicy,
    make_env,
    mean_episode_return,
    normalized_score,
)
from marl_gn.modules import (
    GNEmbedding,
    build_gn_model,
    detach_embedding,
    gn_hidden_primer,
    make_actor,
    make_critic,
)

GROUP = "agents"  # simple_spread has one group of agents


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The settings: openai/maddpg's learning rates, discount, target rate and networks on the
    schedule of marl_gn/recipes/spread_paper.yaml (8 envs, 8 updates of 512 per 200 frames)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--agents", type=int, default=3, help="agents (= landmarks)")
    p.add_argument("--frames", type=int, default=60_000, help="environment steps to train on")
    p.add_argument("--envs", type=int, default=8, help="environments stepped together")
    p.add_argument("--warmup", type=int, default=5_000, help="frames before the first update")
    p.add_argument("--updates", type=int, default=8, help="updates per collected batch")
    p.add_argument("--batch-size", type=int, default=512)
    p.add_argument("--lr", type=float, default=1e-2, help="actor and critic learning rate")
    p.add_argument("--gn-lr", type=float, default=1e-3, help="the GN module's learning rate")
    p.add_argument("--gamma", type=float, default=0.95)
    p.add_argument("--tau", type=float, default=0.01)
    p.add_argument("--hidden", type=int, default=64, help="width of the actor and critic MLPs")
    p.add_argument("--sigma", type=float, default=0.3, help="initial exploration noise")
    p.add_argument("--eval-every", type=int, default=10_000, help="frames between evaluations")
    p.add_argument("--eval-episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tiny", action="store_true", help="a few seconds of training (tests)")
    args = p.parse_args(argv)
    if args.tiny:  # 100 updates in seconds: the critic learns, the policy hardly yet
        args.frames, args.envs, args.warmup, args.updates = 2_000, 16, 400, 20
        args.batch_size, args.hidden, args.eval_every, args.eval_episodes = 128, 32, 1_000, 10
    return args


def main(argv: list[str] | None = None) -> dict[str, float]:
    """Train and evaluate.

    Args:
        argv (list[str] | None): Command-line arguments; ``None`` reads ``sys.argv``.

    Returns:
        dict[str, float]: The normalized scores of the first (untrained) and last evaluations,
        the critic loss of the first update and the mean of the last 10.
    """
    args = parse_args(argv)
    torch.manual_seed(args.seed)
    max_steps, hidden = 25, 8  # mpe2's episode length; the size of E_i (the paper's)
    groups = {GROUP: args.agents}

    # Environment: mpe2's simple_spread as a batched torch simulator, with the GN module's
    # hidden graph carried in the TensorDict (zeros at every reset), as TorchRL carries RNN states.
    def env_of(num_envs: int, seed: int) -> TransformedEnv:
        env = make_env(
            "simple_spread",
            num_agents=args.agents,
            backend="torch",
            num_envs=num_envs,
            max_steps=max_steps,
            seed=seed,
        )
        return TransformedEnv(env, gn_hidden_primer(groups, hidden, num_envs))

    env = env_of(args.envs, args.seed)

    # Modules: the GN embedding E over all agents (node states [vx, vy, x, y] in, E_i out), a
    # shared actor on (o_i, E_i) and a shared critic on (o_i, a_i, E_i) that holds the embedding.
    gn = GNEmbedding(build_gn_model("joint", hidden_size=hidden), groups)
    obs_dim = env.observation_spec[GROUP, "observation"].shape[-1]
    action_spec = env.action_spec[GROUP, "action"]
    net = {"num_cells": args.hidden, "depth": 2}
    actor = make_actor(
        GROUP,
        obs_dim=obs_dim,
        action_spec=action_spec,
        n_agents=args.agents,
        share_params=True,
        embedding_dim=gn.hidden_size,
        **net,
    )
    critic = make_critic(
        "gn_maddpg",
        GROUP,
        dims={GROUP: (args.agents, obs_dim, action_spec.shape[-1])},
        share_params=True,
        embedding=gn,
        **net,
    )
    # The policy computes E_t and reads it detached: only the critic loss trains the GN module.
    policy = TensorDictSequential(gn, detach_embedding(GROUP), actor)
    noise = AdditiveGaussianModule(
        spec=action_spec,
        sigma_init=args.sigma,
        sigma_end=0.05,
        annealing_num_steps=max(1, args.frames // (args.envs * max_steps)),
        action_key=(GROUP, "action"),
    )

    # Collector: batches of whole episodes (envs x 25 steps), the noisy policy acting.
    frames_per_batch = args.envs * max_steps
    collector = Collector(
        env,
        TensorDictSequential(policy, noise),
        frames_per_batch=frames_per_batch,
        total_frames=args.frames,
        auto_register_policy_transforms=False,  # the primer is already there
    )
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(min(args.frames, 1_000_000)), batch_size=args.batch_size
    )

    # Loss: TorchRL's DDPGLoss with target actor and critic (their GN copies included), TD(0).
    loss = DDPGLoss(policy, critic, delay_actor=True, delay_value=True)
    loss.set_keys(
        state_action_value=(GROUP, "state_action_value"),
        reward=(GROUP, "reward"),
        done=(GROUP, "done"),
        terminated=(GROUP, "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=args.gamma)
    target_update = SoftUpdate(loss, tau=args.tau)
    gn_ids = {id(p) for p in gn.parameters()}  # trained with the critic, at a lower rate
    head = [p for p in critic.parameters() if id(p) not in gn_ids]
    actor_opt = torch.optim.Adam(actor.parameters(), lr=args.lr)
    critic_opt = torch.optim.Adam(
        [{"params": head}, {"params": list(gn.parameters()), "lr": args.gn_lr}], lr=args.lr
    )

    # Evaluation: the deterministic policy on fixed episodes, scored against random actions
    # (0) and the scripted greedy expert (1) on the same episodes.
    eval_env = env_of(args.eval_episodes, seed=10_000 + args.seed)

    def episode_return(eval_policy) -> float:
        eval_env.set_seed(10_000 + args.seed)
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            return mean_episode_return(eval_env, eval_policy)

    with torch.random.fork_rng():  # the same random actions whatever the training draws
        torch.manual_seed(args.seed)
        random_return = episode_return(RandomPolicy(eval_env.action_spec))
    greedy_return = episode_return(GreedySpreadPolicy.for_env(eval_env.base_env))

    def evaluate(frames: int) -> float:
        ret = episode_return(policy)
        score = float(normalized_score(ret, random_return, greedy_return))
        print(f"frames {frames:7d}  return per agent {ret:8.3f}  normalized score {score:6.3f}")
        return score

    # Loop: collect, store, update (critic, actor, GN module), move the targets, anneal the noise.
    scores, critic_losses, frames, start = [evaluate(0)], [], 0, time.perf_counter()
    for batch in collector:
        frames += batch.numel()
        buffer.extend(batch.reshape(-1))
        noise.step()
        for _ in range(args.updates if frames >= args.warmup else 0):
            sample = buffer.sample()
            out = loss(sample)
            # openai/maddpg's 1e-3 * mean(p^2) of the pre-tanh outputs keeps the tanh from
            # saturating (into a policy that stands still)
            param = policy(sample.select(*policy.in_keys))[GROUP, "actor_param"]
            actor_loss = out["loss_actor"] + 1e-3 * param.square().mean()
            actor_opt.zero_grad()
            critic_opt.zero_grad()
            (actor_loss + out["loss_value"]).backward()
            torch.nn.utils.clip_grad_norm_(actor.parameters(), 0.5)
            torch.nn.utils.clip_grad_norm_(critic.parameters(), 0.5)
            actor_opt.step()
            critic_opt.step()
            target_update.step()
            critic_losses.append(out["loss_value"].item())
        if frames % args.eval_every < frames_per_batch or frames >= args.frames:
            scores.append(evaluate(frames))
            recent = critic_losses[-args.updates * 10 :] or [float("nan")]
            fps = frames / (time.perf_counter() - start)
            print(f"  critic loss {sum(recent) / len(recent):.4f}  {fps:.0f} frames/s")
    collector.shutdown()
    return {
        "initial_score": scores[0],
        "final_score": scores[-1],
        "first_critic_loss": critic_losses[0],
        "last_critic_loss": sum(critic_losses[-10:]) / len(critic_losses[-10:]),
    }


if __name__ == "__main__":
    main()
