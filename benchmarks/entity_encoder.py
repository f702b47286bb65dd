"""Forward+backward time of the entity encoder: its blocks, and the GN block dense vs on a graph.

For every N the scene has N agents and N landmarks (simple_spread), so each agent sees
M = 2N entities. Rows:

- ``features``: :func:`marl_gn.modules.entity.entity_features` alone (no parameters, forward);
- ``attention``, ``sum``: the whole :class:`~marl_gn.modules.EntityEncoder` (features and
  block), forward and backward, as the actor and critic run it;
- ``sum (GNBlock graph)``: the same ``sum`` block through ``GNBlock``'s PyG message passing on
  the star graph (:meth:`~marl_gn.modules.entity.EntitySetEncoder.forward_graph`), and its ratio
  to the dense computation the encoder uses (the two agree to float rounding; checked here);
- ``mlp on o_i``: for scale, a 2 x 64 MLP on MPE's observation o_i (4 + 2L + 4(N-1) numbers),
  the policy network the encoder sits in front of.

With ``--updates ALGORITHM ...`` it times instead whole updates (batch 1024, recipe defaults, the
learner and update of ``benchmarks/train_throughput.py``) of each algorithm on o_i, with the
policy on the entity encoding, with policy and critic on it, and with both on the ``sum`` block,
and prints each rate relative to the one on o_i.

Each number is the best of ``--repeats`` timings (other jobs share the CPU); torch uses one thread.

Run::

    python benchmarks/entity_encoder.py                        # B = 512, N = 3, 6, 10
    python benchmarks/entity_encoder.py --batch 1024 --nodes 3 10
    python benchmarks/entity_encoder.py --nodes 3 10 --updates maddpg ddpg
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import torch
from tensordict import TensorDict
from torch import Tensor

from marl_gn import keys
from marl_gn.graph import MLP
from marl_gn.modules import EntityEncoder
from marl_gn.modules.entity import entity_features

G = keys.AGENTS


def time_call(fn: Callable[[], Tensor], backward: bool, repeats: int, warmup: int) -> float:
    """Best seconds of one call (and backward pass): other jobs share the CPU."""
    times = []
    for i in range(warmup + repeats):
        start = time.perf_counter()
        out = fn()
        if backward:
            out.square().mean().backward()
        if i >= warmup:
            times.append(time.perf_counter() - start)
    return min(times)


def measure(n: int, args: argparse.Namespace) -> dict[str, float]:
    """Seconds of every row at ``N = n`` (and the check that both GN paths agree)."""
    t = {"repeats": args.repeats, "warmup": args.warmup}
    state, landmarks = torch.randn(args.batch, n, 4), torch.randn(args.batch, n, 2)
    td = TensorDict({(G, keys.NODE_STATE): state, keys.LANDMARK_POS: landmarks}, [args.batch])
    rows = {"features": time_call(lambda: entity_features(state, landmarks), False, **t)}
    sizes = {"out_features": args.size, "hidden_features": args.hidden}
    for block in ("attention", "sum"):
        enc = EntityEncoder(G, **sizes, block=block)
        rows[block] = time_call(
            lambda enc=enc: enc(td.clone(False)).get(enc.out_keys[0]), True, **t
        )
    x = entity_features(state, landmarks)
    torch.testing.assert_close(enc.encoder.forward_graph(x), enc.encoder(x), rtol=1e-5, atol=1e-5)
    rows["sum (dense block)"] = time_call(lambda: enc.encoder(x), True, **t)
    rows["sum (GNBlock graph)"] = time_call(lambda: enc.encoder.forward_graph(x), True, **t)
    obs = torch.randn(args.batch * n, 4 + 2 * n + 4 * (n - 1))
    mlp = MLP(obs.shape[-1], 5, hidden_features=64, num_layers=3)
    rows["mlp on o_i"] = time_call(lambda: mlp(obs), True, **t)
    return rows


UPDATE_ROWS = {
    "observation": [],
    "policy entity": ["control.policy_obs=entity"],
    "both entity": ["control.policy_obs=entity", "control.critic_obs=entity"],
    "both entity, sum": [
        "control.policy_obs=entity",
        "control.critic_obs=entity",
        "control.entity.block=sum",
    ],
}
"""The update rows of ``--updates``: recipe overrides."""


def measure_updates(algorithm: str, n: int, args: argparse.Namespace) -> dict[str, float]:
    """Updates per second of every row of :data:`UPDATE_ROWS`, interleaved, best of repeats."""
    from train_throughput import _best, _updates_s, learner, update_fn  # benchmarks/, beside

    steps = {}
    for name, overrides in UPDATE_ROWS.items():
        algo, optimizers, buffer, collector, cfg = learner(
            algorithm, n, "torch", 16, 1024, overrides
        )
        collector.shutdown()
        steps[name] = update_fn(algo, optimizers, buffer, cfg)
    rates = dict.fromkeys(steps, 0.0)
    for _ in range(args.repeats):
        for name, step in steps.items():
            rates[name] = max(rates[name], _best(lambda s=step: _updates_s(s, 4), 1))
    return rates


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batch", type=int, default=512, help="scenes per call B")
    parser.add_argument("--nodes", type=int, nargs="+", default=[3, 6, 10], help="agents N")
    parser.add_argument("--hidden", type=int, default=32, help="control.entity.hidden_features")
    parser.add_argument("--size", type=int, default=32, help="control.entity.size D")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (0: leave default)")
    parser.add_argument(
        "--updates", nargs="*", default=None, metavar="ALGORITHM", help="time whole updates"
    )
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    if args.updates:
        for n in args.nodes:
            for algorithm in args.updates:
                rates = measure_updates(algorithm, n, args)
                for name, rate in rates.items():
                    ratio = rate / rates["observation"]
                    print(f"N={n} {algorithm:9s} {name:18s} {rate:6.1f} updates/s  {ratio:.2f}x")
        return
    threads = torch.get_num_threads()
    print(f"batch {args.batch}, hidden {args.hidden}, D {args.size}, {threads} thread(s)")
    print(f"{'N':>3} {'row':<22} {'ms':>8} {'ratio':>7}")
    for n in args.nodes:
        rows = measure(n, args)
        for name, seconds in rows.items():
            ratio = ""
            if name == "sum (GNBlock graph)":
                ratio = f"{seconds / rows['sum (dense block)']:.2f}x"
            print(f"{n:>3} {name:<22} {seconds * 1e3:8.2f} {ratio:>7}")


if __name__ == "__main__":
    main()
