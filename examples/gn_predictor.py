"""The GN next-state predictor of the paper, trained in a plain PyTorch loop on TensorDict batches.

The recurrent GN module of the paper's Fig. 2 (``marl_gn.graph.GNModule``) reads every agent's
node state and action ``[vx, vy, x, y, a_1..a_5]`` on the fully connected graph of agents, carries
a hidden graph from step to step (the embedding E that GN-MADDPG's critics read) and predicts the
change of every node state. Trajectories come from marl_gn's batched torch simulator of mpe2's
simple_spread with random actions, as TensorDicts ``[episodes, steps]``; training samples windows
of consecutive steps, carries the hidden graph through each and minimizes the one-step error
(Adam, batch 200, lr 1e-3, fresh trajectories every 100 iterations: the paper's section 5.2).
It prints the one-step error on held-out episodes falling (in units of each state change's
spread: about 1 for a model that predicts no change), then recursive rollouts (every state from
the model's own predictions) against constant velocity::

    python examples/gn_predictor.py                      # 3 agents, 3000 iterations (minutes)
    python examples/gn_predictor.py --agents 6 --iterations 10000
    python examples/gn_predictor.py --tiny               # a few seconds (the tests)

``marl-gn predict`` (marl_gn/recipes/predict_state_gn.yaml) does the same with checkpoints, metrics
and plots, and writes the predictor that ``control.embedding.mode: frozen`` loads.
"""

from __future__ import annotations

import argparse

import torch
from tensordict import TensorDict

from marl_gn.envs import RandomPolicy, make_env
from marl_gn.graph import GNModule
from marl_gn.prediction import constant_velocity, position_errors, rollout

GROUP = "agents"  # simple_spread has one group of agents


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The settings; defaults follow the paper (hidden size 8, batch 200, Adam 1e-3)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--agents", type=int, default=3, help="agents (= landmarks)")
    p.add_argument("--iterations", type=int, default=3_000, help="gradient steps")
    p.add_argument("--batch-size", type=int, default=200, help="windows per gradient step")
    p.add_argument("--window", type=int, default=10, help="steps the hidden graph is carried")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--hidden", type=int, default=8, help="hidden size H of the GN module")
    p.add_argument("--episodes", type=int, default=8, help="episodes per data refresh")
    p.add_argument("--refresh-every", type=int, default=100, help="iterations per data refresh")
    p.add_argument("--steps", type=int, default=50, help="episode length")
    p.add_argument("--eval-every", type=int, default=500)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tiny", action="store_true", help="a few seconds of training (tests)")
    args = p.parse_args(argv)
    if args.tiny:
        args.iterations, args.batch_size, args.window, args.eval_every = 400, 64, 4, 100
    return args


def main(argv: list[str] | None = None) -> dict[str, float]:
    """Train and evaluate the predictor.

    Args:
        argv (list[str] | None): Command-line arguments; ``None`` reads ``sys.argv``.

    Returns:
        dict[str, float]: The held-out one-step error before training and after it (in units of
        the standard deviation of each state change), and the position errors at the last step
        of the recursive rollouts, of the model and of constant velocity.
    """
    args = parse_args(argv)
    torch.manual_seed(args.seed)

    # Environment and data: random actions in a batch of simple_spread worlds; each step as
    # (node state, action, next node state) of every agent, a TensorDict [episodes, steps].
    def env_of(num_envs: int, seed: int):
        return make_env(
            "simple_spread",
            num_agents=args.agents,
            backend="torch",
            num_envs=num_envs,
            max_steps=args.steps,
            seed=seed,
        )

    def collect(env) -> TensorDict:
        with torch.no_grad():
            td = env.rollout(args.steps, RandomPolicy(env.action_spec), break_when_any_done=False)
        return TensorDict(
            state=td[GROUP, "node_state"],
            action=td[GROUP, "action"],
            next_state=td["next", GROUP, "node_state"],
            batch_size=td.batch_size,
        )

    env, test_env = env_of(args.episodes, args.seed), env_of(32, 1_000_000 + args.seed)
    data, test = collect(env), collect(test_env)  # held-out episodes from their own seeds
    # The model predicts each change of state in units of its spread over the data.
    scale = (data["next_state"] - data["state"]).std(dim=(0, 1, 2)).clamp_min(1e-6)
    act_dim = data["action"].shape[-1]

    # Model: encoder, GN block over the fully connected agents, decoder (paper Fig. 2); it reads
    # [vx, vy, x, y, action] per agent and carries a hidden graph of size H (the paper's 8).
    model = GNModule(4 + act_dim, 4, hidden_size=args.hidden, hidden_features=args.hidden)
    optimizer = torch.optim.Adam(model.parameters(), lr=args.lr)

    def one_step_error(batch: TensorDict) -> torch.Tensor:
        """Mean squared error of the predicted (s_{t+1} - s_t) / scale over windows [B, W],
        the hidden graph carried from zeros at each window's start."""
        hidden, error = None, 0.0
        for t in range(batch.shape[1]):
            step = batch[:, t]
            out, hidden = model(torch.cat([step["state"], step["action"]], dim=-1), hidden)
            target = (step["next_state"] - step["state"]) / scale
            error = error + (out - target).square().mean()
        return error / batch.shape[1]

    def evaluate() -> float:
        with torch.no_grad():
            return one_step_error(test).item()  # whole episodes, from the first step

    # Loop: fresh trajectories every refresh_every iterations, random windows, Adam.
    errors, running = [evaluate()], 0.0
    print(f"iteration      0  held-out one-step error {errors[0]:.4f}")
    for it in range(1, args.iterations + 1):
        if it % args.refresh_every == 0:
            data = collect(env)
        episode = torch.randint(data.shape[0], (args.batch_size, 1))
        start = torch.randint(data.shape[1] - args.window + 1, (args.batch_size, 1))
        batch = data[episode, start + torch.arange(args.window)]  # [batch, window]
        loss = one_step_error(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        running += loss.item()
        if it % args.eval_every == 0 or it == args.iterations:
            errors.append(evaluate())
            train = running / (it % args.eval_every or args.eval_every)
            print(f"iteration {it:6d}  train {train:.4f}  held-out one-step error {errors[-1]:.4f}")
            running = 0.0

    # Evaluation: recursive rollouts (every state from the model's own predictions) on the
    # held-out episodes, against constant velocity (which ignores the actions).
    def step(state, action, hidden):
        out, hidden = model(torch.cat([state, action], dim=-1), hidden)
        return state + out * scale, hidden

    states = torch.cat([test["state"][:, :1], test["next_state"]], dim=1)  # s_0 .. s_T
    with torch.no_grad():
        gn = position_errors(rollout(step, states, test["action"], protocol="recursive"), states)
        cv = position_errors(
            rollout(constant_velocity, states, test["action"], protocol="recursive"), states
        )
    for h in sorted({1, 5, 20, args.steps} & set(range(1, args.steps + 1))):
        print(f"rollout step {h:3d}: position MSE  GN {gn[h - 1]:.2e}  const. vel. {cv[h - 1]:.2e}")
    return {
        "initial_error": errors[0],
        "final_error": errors[-1],
        "rollout_error": gn[-1].item(),
        "constant_velocity_error": cv[-1].item(),
    }


if __name__ == "__main__":
    main()
