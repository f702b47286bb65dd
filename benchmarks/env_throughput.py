"""Environment throughput on simple_spread: raw mpe2 against the TorchRL layers over it.

Rows, for each N: raw mpe2 (``parallel_env.step`` with a dict of actions), TorchRL's own
``PettingZooWrapper`` over the same env, our PettingZoo backend (``num_envs`` 1 and 16), our torch
backend (``num_envs`` 1 and 1024, float64 and float32 simulation), our VMAS backend (``num_envs``
1, 64, 1024) and raw VMAS at the largest batch. Actions are uniform random, drawn before timing;
TorchRL envs run ``step_and_maybe_reset`` (auto-reset every 25 steps). Ratios are env-steps/s over
raw mpe2's at the same N; each row is the best of ``--repeats`` timings, which keeps rows
comparable when other jobs share the CPU.

``--scaling`` adds two tables of the torch backend alone: the cost of one batched step against N
(1024 environments) and against ``num_envs`` (N = 3).

Usage:
    python benchmarks/env_throughput.py --steps 2000 --ns 3 10 30
    python benchmarks/env_throughput.py --ns 3 10 --no-vmas --scaling
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import torch


def raw_mpe2(n: int, steps: int) -> float:
    from mpe2 import simple_spread_v3

    env = simple_spread_v3.parallel_env(N=n, continuous_actions=True)
    env.reset(seed=0)
    names = env.possible_agents
    acts = np.random.default_rng(0).uniform(0, 1, (steps, n, 5)).astype(np.float32)
    start = time.perf_counter()
    for s in range(steps):
        if not env.agents:
            env.reset()
        env.step({k: acts[s, i] for i, k in enumerate(names)})
    return steps / (time.perf_counter() - start)


def _torchrl_loop(env, group: str, iters: int, batch: int) -> float:
    td = env.reset()
    spec = env.action_spec[group, "action"]
    low, high = spec.space.low, spec.space.high
    acts = low + (high - low) * torch.rand(iters, *spec.shape, device=low.device)
    start = time.perf_counter()
    for s in range(iters):
        td[group, "action"] = acts[s]
        _, td = env.step_and_maybe_reset(td)
    return iters * batch / (time.perf_counter() - start)


def torchrl_wrapper(n: int, steps: int) -> float:
    from mpe2 import simple_spread_v3
    from torchrl.envs import PettingZooWrapper

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "tested with PettingZoo 1.24.3"
        env = PettingZooWrapper(
            simple_spread_v3.parallel_env(N=n, continuous_actions=True), use_mask=False
        )
    env.set_seed(0)
    return _torchrl_loop(env, "agent", steps, 1)


def ours(n: int, steps: int, backend: str, num_envs: int, device: str, **kwargs) -> float:
    from marl_gn.envs import make_env

    env = make_env(
        "simple_spread",
        num_agents=n,
        backend=backend,
        num_envs=num_envs,
        seed=0,
        device=device,
        **kwargs,
    )
    return _torchrl_loop(env, "agents", max(steps // num_envs, 50), num_envs)


def scaling(best, device: str) -> None:
    """The torch backend's cost per batched step against N and against ``num_envs``."""
    header = f"{'N':>4} {'envs':>6} {'dtype':>8} {'ms/step':>9} {'env-steps/s':>12}"
    print(f"\ntorch backend, simple_spread, device {device}\n{header}\n{'-' * len(header)}")
    cases = [(n, 1024) for n in (3, 10, 30, 100)]
    cases += [(3, b) for b in (1, 16, 256, 4096, 16384)]
    for n, b in cases:
        for dtype in ("float64", "float32"):
            iters = max(min(20_000 // b, 300) // max(n // 10, 1), 10)
            rate = best(ours, n, iters * b, "torch", b, device, dtype=dtype)
            print(f"{n:>4} {b:>6} {dtype:>8} {1000 * b / rate:>9.2f} {rate:>12,.0f}", flush=True)


def raw_vmas(n: int, steps: int, num_envs: int, device: str) -> float:
    import vmas

    env = vmas.make_env(
        "simple_spread", num_envs=num_envs, device=device, max_steps=25, seed=0, n_agents=n
    )
    env.reset()
    iters = max(steps // num_envs, 50)
    acts = torch.rand(iters, n, num_envs, 2, device=device) * 2 - 1
    start = time.perf_counter()
    for s in range(iters):
        _, _, dones, _ = env.step(list(acts[s]))
        if dones.all():
            env.reset()
    return iters * num_envs / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=2000, help="env steps per row at N=3")
    parser.add_argument("--ns", type=int, nargs="+", default=[3, 10, 30])
    parser.add_argument("--vmas-envs", type=int, nargs="+", default=[1, 64, 1024])
    parser.add_argument("--device", default="cpu", help="VMAS device")
    parser.add_argument("--no-vmas", action="store_true")
    parser.add_argument("--torch-envs", type=int, nargs="+", default=[1, 1024])
    parser.add_argument("--torch-device", default="cpu", help="torch backend device")
    parser.add_argument("--scaling", action="store_true", help="torch backend cost vs N, envs")
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch intra-op threads (1: small per-step tensors slow down with more on busy CPUs)",
    )
    parser.add_argument(
        "--repeats", type=int, default=3, help="best of this many timings per row (busy CPUs)"
    )
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)

    def best(fn, *fn_args, **fn_kwargs):
        return max(fn(*fn_args, **fn_kwargs) for _ in range(args.repeats))

    print(
        f"torch threads: {torch.get_num_threads()}; VMAS device: {args.device}; "
        f"best of {args.repeats}"
    )
    header = (
        f"{'N':>3} {'implementation':<28} {'envs':>5} {'env-steps/s':>12} "
        f"{'agent-steps/s':>14} {'x raw mpe2':>10}"
    )
    print(header)
    print("-" * len(header))
    for n in args.ns:
        steps = max(args.steps * 3 // n, 100)  # mpe2's cost grows ~N^2; keep rows short
        base = best(raw_mpe2, n, steps)

        def row(name: str, b: int, rate: float, n: int = n, base: float = base) -> None:
            print(
                f"{n:>3} {name:<28} {b:>5} {rate:>12,.0f} {rate * n:>14,.0f} {rate / base:>10.2f}",
                flush=True,
            )

        row("raw mpe2", 1, base)
        row("torchrl PettingZooWrapper", 1, best(torchrl_wrapper, n, steps))
        for b in (1, 16):
            row("marl_gn pettingzoo", b, best(ours, n, steps, "pettingzoo", b, "cpu"))
        dev = args.torch_device
        for b in args.torch_envs:
            row("marl_gn torch", b, best(ours, n, max(steps, 50 * b), "torch", b, dev))
        b = args.torch_envs[-1]
        rate = best(ours, n, max(steps, 50 * b), "torch", b, dev, dtype="float32")
        row("marl_gn torch float32", b, rate)
        if not args.no_vmas:
            for b in args.vmas_envs:  # at least 50 batched steps (two episodes) per row
                row("marl_gn vmas", b, best(ours, n, max(steps, 50 * b), "vmas", b, args.device))
            b = args.vmas_envs[-1]
            row("raw vmas", b, best(raw_vmas, n, max(steps, 50 * b), b, args.device))
    if args.scaling:
        scaling(best, args.torch_device)


if __name__ == "__main__":
    main()
