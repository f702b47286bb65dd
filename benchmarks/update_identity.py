"""Bit-identity of training before and after a change to the update: tiny runs, exact metrics.

Runs tiny trainings, one per case of ``CASES`` (the control tests' ``TINY`` schedule with 64-wide
networks and batch 64): the three algorithms, the GN embedding's inputs and graphs, prioritized
replay, TD3's critics, the local and entity views, the quickstart's learner and value expansion.
Every logged metric outside ``time/`` is written to ``--out`` as JSON (floats as ``float.hex``,
exact); with ``--compare FILE`` the script exits 1 and names the first metric of ``FILE`` that
differs or is missing; metrics that ``FILE`` lacks (new diagnostics) are listed, not compared.

Usage:
    python benchmarks/update_identity.py --out before.json          # on the old commit
    python benchmarks/update_identity.py --out after.json --compare before.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
import warnings
from pathlib import Path

import torch

warnings.filterwarnings("ignore")

TINY = [
    "env.num_envs=2",
    "control.total_frames=400",
    "control.frames_per_batch=50",
    "control.warmup_frames=100",
    "control.updates_per_batch=2",
    "control.batch_size=64",
    "control.replay.size=1000",
    "control.eval.every_frames=200",
    "control.eval.episodes=2",
    "control.checkpoint.every_frames=200",
    "control.log_every_frames=50",
    "logger.console=false",
    "deterministic=true",
]

CASES = {
    "ddpg": ["control.algorithm=ddpg"],
    "maddpg": ["control.algorithm=maddpg", "control.share_params=false"],
    "gn_maddpg": ["control.algorithm=gn_maddpg"],
    "gn_maddpg_state_action": [
        "control.algorithm=gn_maddpg",
        "control.embedding.inputs=node_state_action",
        "control.share_params=false",
    ],
    "gn_maddpg_knn_edges": [
        "control.algorithm=gn_maddpg",
        "control.embedding.graph=knn",
        "control.embedding.k=1",
        "control.embedding.edge_features=true",
    ],
    "maddpg_tag_prioritized": [
        "env.task=simple_tag",
        "control.algorithm=maddpg",
        "control.replay.prioritized=true",
    ],
    # the tuned recipe's paths: TD3 critics, the local view, the joint actor update, the entity
    # critic, value expansion, and the paper's frozen-free DDPG under TD3
    "gn_maddpg_td3_local": [
        "control.algorithm=gn_maddpg",
        "control.policy_obs=local",
        "control.td3.twin_critics=true",
        "control.td3.target_noise=0.1",
        "control.td3.target_noise_clip=0.25",
        "control.td3.policy_delay=2",
    ],
    "maddpg_td3_joint": [
        "control.algorithm=maddpg",
        "control.actor_update=joint",
        "control.td3.twin_critics=true",
        "control.td3.target_noise=0.1",
        "control.td3.target_noise_clip=0.25",
    ],
    "ddpg_td3_entity_critic": [
        "control.algorithm=ddpg",
        "control.critic_obs=entity",
        "control.td3.twin_critics=true",
        "control.td3.policy_delay=2",
    ],
    "gn_maddpg_policy_sees_e": [
        "control.algorithm=gn_maddpg",
        "control.policy_sees_embedding=true",
        "control.actor_reg=0.001",
    ],
    # the quickstart's and spread_n*'s learner: difference rewards, the local view for the
    # policy and the critic beside E_i, TD3's critics with a delayed policy
    "gn_maddpg_quickstart": [
        "control.algorithm=gn_maddpg",
        "env.task_kwargs.credit=difference",
        "control.policy_obs=local",
        "control.critic_obs=local",
        "control.td3.twin_critics=true",
        "control.td3.target_noise=0.1",
        "control.td3.target_noise_clip=0.25",
        "control.td3.policy_delay=2",
    ],
    "maddpg_mve_gn": [
        "control.algorithm=maddpg",
        "control.policy_obs=local",
        "control.model.kind=gn",
        "control.model.horizon=2",
        "control.model.warmup_updates=5",
    ],
    "maddpg_tag_td3": [
        "env.task=simple_tag",
        "control.algorithm=maddpg",
        "control.td3.twin_critics=true",
        "control.td3.target_noise=0.1",
        "control.td3.target_noise_clip=0.25",
    ],
}


def run_case(overrides: list[str], extra: list[str]) -> dict[str, list[str]]:
    """Train one tiny case; every metric outside ``time/`` as hex floats per logged step."""
    from marl_gn.config import load_recipe
    from marl_gn.control.checkpoint import CHECKPOINT_FILE
    from marl_gn.control.trainer import train
    from marl_gn.runs import read_metrics

    cfg = load_recipe("spread_paper", [*TINY, *overrides, *extra])
    with tempfile.TemporaryDirectory() as tmp:
        train(cfg, tmp)
        metrics = read_metrics(tmp)
        state = torch.load(Path(tmp) / CHECKPOINT_FILE, weights_only=True)
    out = {
        k: [f"{step}:{float(x).hex()}" for step, x in v]
        for k, v in sorted(metrics.items())
        if not k.startswith("time/")
    }
    out["checkpoint/sha256"] = [_digest(state)]
    return out


DERIVED = "/local_observation"
"""Stored local views: the buffer keeps them beside the node states they are computed from
(``MultiAgentDDPG.store_views``); the digest reads the states, not what the update derives."""


def _digest(obj) -> str:
    """SHA-256 over every tensor of a checkpoint (networks, targets, Adam states, buffer), the
    buffer's stored local views left out (:data:`DERIVED`)."""
    h = hashlib.sha256()

    def walk(x, path):
        if DERIVED in path:
            return
        if isinstance(x, torch.Tensor):
            h.update(path.encode())
            h.update(x.detach().contiguous().view(-1).view(torch.uint8).numpy().tobytes())
        elif isinstance(x, dict):
            for k in sorted(x, key=str):
                walk(x[k], f"{path}/{k}")
        elif isinstance(x, (list, tuple)):
            for i, v in enumerate(x):
                walk(v, f"{path}/{i}")

    walk(obj, "")
    return h.hexdigest()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--compare", type=Path)
    parser.add_argument("--cases", nargs="+", default=list(CASES))
    parser.add_argument("--override", nargs="*", default=[], help="added to every case")
    args = parser.parse_args()
    torch.set_num_threads(1)
    result = {name: run_case(CASES[name], args.override) for name in args.cases}
    args.out.write_text(json.dumps(result, indent=1))
    if args.compare is None:
        return
    before = json.loads(args.compare.read_text())
    for name, metrics in result.items():
        for key, values in before[name].items():  # every metric of the reference, and no other
            if metrics.get(key) != values:
                print(f"DIFFERS: {name} {key}: {values} != {metrics.get(key)}")
                sys.exit(1)
        added = sorted(set(metrics) - set(before[name]))
        print(f"identical: {name} ({len(before[name])} metrics)", end="")
        shown = ", ".join(added[:3]) + (", ..." if len(added) > 3 else "")
        print(f"; {len(added)} new, not in {args.compare.name} ({shown})" if added else "")


if __name__ == "__main__":
    main()
