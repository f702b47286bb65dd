"""GN-MADDPG on TorchRL's own VMAS environment: marl_gn's GN-embedding critic in a plain script.

Agent i's policy sees its own observation o_i; its critic sees o_i, its action a_i and the GN
embedding E_i, the hidden node state of the paper's recurrent GN module (Fig. 2) run over every
agent's node state and action. The environment (``torchrl.envs.libs.vmas.VmasEnv``, navigation),
transforms, collector, replay buffer, ``DDPGLoss`` and ``SoftUpdate`` are TorchRL's; marl_gn gives
the actor, the GN embedding, the critic and the noise (``marl_gn.modules``), nothing of
``marl_gn.envs``.

Keys (group ``"agents"``, as VmasEnv names it; B = envs, N = agents, H = hidden size)::

    ("agents", "observation")    [B, N, 18]  VmasEnv's: pos(2), vel(2), pos - goal(2), lidar(12)
    ("agents", "node_state")     [B, N, 4]   what GNEmbedding reads, [vx, vy, x, y]: written here
                                             from observation[..., [2, 3, 0, 1]] (UnaryTransform)
    ("agents", "action")         [B, N, 2]   VmasEnv's force in [-1, 1]; E also reads it
    ("agents", "gn_hidden")      [B, N, H]   hidden graph h^{t-1}: zeros at every reset
                                             (the primer of GNEmbedding.make_tensordict_primer,
                                             TorchRL's recurrent-state convention), then h^t
    ("next", "agents", "gn_hidden")          h^t, written by GNEmbedding (the collector's policy)
    ("next", "agents", "reward")   [B, N, 1] VmasEnv's (shared by the agents in navigation)
    ("next", "agents", "done" | "terminated")  [B, N, 1]: VmasEnv's root flags [B, 1] expanded
                                             to the agents for DDPGLoss (as maddpg_iddpg.py does)

Another environment needs the same entries: each agent's velocity and position as
``(group, "node_state")`` = [vx, vy, x, y] (``marl_gn.keys.NODE_STATE_FIELDS``), observation and
action under the group, and a root ``"_reset"`` flag for the primer (its ``reset_key`` otherwise).

The actor loss is TorchRL's ``DDPGLoss``: every agent's action from the current policies (as in
TorchRL's maddpg_iddpg.py; marl_gn's trainer defaults to openai/maddpg's own-action update).

Run::

    python examples/gn_critic_vmas.py                       # 3 agents, 150k frames
    python examples/gn_critic_vmas.py --agents 5 --frames 300000
    python examples/gn_critic_vmas.py --tiny                # seconds: the test's settings
"""

from __future__ import annotations

import argparse
import time

import torch
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, RewardSum, TransformedEnv, UnaryTransform
from torchrl.envs.libs.vmas import VmasEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import DDPGLoss, SoftUpdate, ValueEstimators

from marl_gn.modules import (
    GNEmbedding,
    build_gn_model,
    make_actor,
    make_critic,
    make_exploration,
)

GROUP = "agents"  # VmasEnv's group of a scenario whose agents are all alike
# --tiny: 6 batches of 64 envs x 25 steps, 360 updates (about 10 s on one core)
TINY = dict(agents=2, envs=64, max_steps=25, frames=9600, warmup=1600)
TINY.update(updates=60, batch_size=128, lr=3e-3, buffer_size=10_000, eval_episodes=32)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--agents", type=int, default=3)
    p.add_argument("--envs", type=int, default=64, help="VMAS envs stepped together")
    p.add_argument("--max-steps", type=int, default=50, help="episode length")
    p.add_argument("--frames", type=int, default=150_000, help="env steps (all envs)")
    p.add_argument("--warmup", type=int, default=5_000, help="frames before updates")
    p.add_argument("--buffer-size", type=int, default=200_000)
    p.add_argument("--batch-size", type=int, default=512)
    p.add_argument("--updates", type=int, default=64, help="per collected batch")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--gamma", type=float, default=0.95)
    p.add_argument("--tau", type=float, default=0.01, help="soft update of the targets")
    p.add_argument("--max-grad-norm", type=float, default=1.0)
    p.add_argument("--sigma", type=float, default=0.3, help="initial Gaussian noise (to 0.05)")
    p.add_argument("--hidden-size", type=int, default=8, help="H of E (the paper's 8)")
    p.add_argument(
        "--embedding-inputs",
        choices=["node_state_action", "node_state"],
        default="node_state_action",
        help="what the GN module reads per agent: [node_state, action] (E_t then holds the "
        "joint action, as MADDPG's critic input) or the node state alone",
    )
    p.add_argument("--eval-episodes", type=int, default=64)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1, help="torch threads (tiny nets: 1 is fastest)")
    p.add_argument("--tiny", action="store_true", help="a few seconds of training (tests)")
    if p.parse_known_args(argv)[0].tiny:  # smaller defaults; options given still win
        p.set_defaults(**TINY)
    return p.parse_args(argv)


def make_env(args: argparse.Namespace, num_envs: int, seed: int) -> TransformedEnv:
    """VMAS navigation with the episode return and the GN node state [vx, vy, x, y]."""
    env = VmasEnv(
        scenario="navigation",
        num_envs=num_envs,
        n_agents=args.agents,
        continuous_actions=True,
        max_steps=args.max_steps,
        seed=seed,
    )
    obs, node = (GROUP, "observation"), (GROUP, "node_state")
    return TransformedEnv(
        env,
        Compose(
            RewardSum(in_keys=[env.reward_key], out_keys=[(GROUP, "episode_reward")]),
            UnaryTransform(in_keys=[obs], out_keys=[node], fn=lambda o: o[..., [2, 3, 0, 1]]),
        ),
    )


def expand_done(batch):
    """VmasEnv's done flags [*B, 1] (one per env) as per-agent flags [*B, N, 1] for the loss."""
    reward = batch.get(("next", GROUP, "reward"))
    for key in ("done", "terminated"):
        flag = batch.get(("next", key)).unsqueeze(-1).expand(reward.shape)
        batch.set(("next", GROUP, key), flag)
    return batch


def evaluate(env: TransformedEnv, policy, args: argparse.Namespace) -> float:
    """Mean episode return per agent of the deterministic policy, on the same starts each time
    (reseeding VMAS, whose random state its environments share: runs stay reproducible)."""
    env.set_seed(args.seed + 1)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.rollout(args.max_steps, policy, break_when_any_done=False)
    done = td.get(("next", "done")).squeeze(-1)  # every env ends an episode within max_steps
    return td.get(("next", GROUP, "episode_reward")).mean((-2, -1))[done].mean().item()


def main(argv: list[str] | None = None) -> dict[str, float]:
    """Train, evaluating before and after; returns the metrics printed at the end."""
    args = parse_args(argv)
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)

    # Environments: training and evaluation
    env = make_env(args, args.envs, args.seed)
    env_test = make_env(args, args.eval_episodes, args.seed + 1)
    n_agents = len(env.group_map[GROUP])
    obs_dim = env.observation_spec[GROUP, "observation"].shape[-1]
    act_spec = env.action_spec[GROUP, "action"]
    act_dim = act_spec.shape[-1]

    # Modules: decentralized actor on o_i, GN embedding over all agents, critic on [o_i, a_i, E_i]
    actor = make_actor(
        GROUP, obs_dim=obs_dim, action_spec=act_spec, n_agents=n_agents, share_params=True
    )
    gn_model = build_gn_model(
        "joint", inputs=args.embedding_inputs, action_dim=act_dim, hidden_size=args.hidden_size
    )
    embedding = GNEmbedding(gn_model, {GROUP: n_agents})
    critic = make_critic(
        "gn_maddpg",
        GROUP,
        dims={GROUP: (n_agents, obs_dim, act_dim)},
        share_params=True,
        embedding=embedding,
    )
    noise = make_exploration(
        "gaussian",
        env.action_spec,
        GROUP,
        sigma_init=args.sigma,
        sigma_end=0.05,
        annealing_frames=args.frames // 2,
    )
    # The collector's policy ends with the embedding: it writes h^t, which the env step carries
    # to the next step's ("agents", "gn_hidden") and the replay buffer stores with the transition.
    collector_policy = TensorDictSequential(actor, noise, embedding)
    env.append_transform(embedding.make_tensordict_primer())  # zero h at every (partial) reset

    # Collector and replay buffer
    collector = Collector(
        env,
        collector_policy,
        frames_per_batch=args.envs * args.max_steps,  # max_steps steps of every env
        total_frames=args.frames,
        postproc=expand_done,
        auto_register_policy_transforms=False,
    )
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(args.buffer_size), batch_size=args.batch_size
    )

    # Loss: TD(0) on the per-agent reward and done flags; targets of actor and critic
    loss = DDPGLoss(actor, critic, delay_actor=True, delay_value=True)
    loss.set_keys(
        state_action_value=(GROUP, "state_action_value"),
        reward=(GROUP, "reward"),
        done=(GROUP, "done"),
        terminated=(GROUP, "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=args.gamma)
    target_updater = SoftUpdate(loss, tau=args.tau)
    optim = torch.optim.Adam(loss.parameters(), lr=args.lr)

    # Loop: collect, store, update, anneal the noise
    untrained = evaluate(env_test, actor, args)
    print(f"untrained policy: eval return {untrained:.3f}")
    frames, updates, start = 0, 0, time.time()
    for batch in collector:
        frames += batch.numel()
        buffer.extend(batch.reshape(-1))
        if frames >= args.warmup:
            for _ in range(args.updates):
                out = loss(buffer.sample())
                total = out["loss_actor"] + out["loss_value"]
                optim.zero_grad()
                total.backward()
                torch.nn.utils.clip_grad_norm_(loss.parameters(), args.max_grad_norm)
                optim.step()
                target_updater.step()
                updates += 1
        noise.step(batch.numel())
        done = batch.get(("next", "done")).squeeze(-1)
        ret = batch.get(("next", GROUP, "episode_reward")).mean((-2, -1))[done].mean().item()
        fps = frames / (time.time() - start)
        print(f"frames {frames:7d}  train return {ret:6.3f}  updates {updates:5d}  {fps:5.0f} fps")
    collector.shutdown()

    # Evaluation: the same episodes as the untrained policy's
    result = {
        "eval_return_untrained": untrained,
        "eval_return": evaluate(env_test, actor, args),
        "train_return": ret,
        "frames": frames,
        "updates": updates,
        "seconds": time.time() - start,
    }
    print("  ".join(f"{k} {v:.4g}" for k, v in result.items()))
    return result


if __name__ == "__main__":
    main()
