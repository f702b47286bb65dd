"""The learning-quality study of docs/results.md (issue 22): cells of overrides, seeds, tables.

A *study* is a recipe, a schedule and a set of *cells*, each a list of ``key=value`` overrides (one
technique on or off, an algorithm, a number of agents). ``run`` trains every (cell, seed) as one
``marl-gn train`` run folder, ``ROOT/STUDY/CELL/seedK``, two at a time by default (one per core,
torch 1 thread each), skipping what is finished (a ``DONE`` marker) so that the study can be stopped
and started again and loses at most the runs in flight. ``table`` prints (or writes) the final
score of every cell over its seeds: mean and 95% percentile-bootstrap interval
(:func:`marl_gn.analysis.stats.bootstrap_ci`), of the 100-episode final evaluation
(``final/normalized_score``; for a run made before it existed, ``final_eval.json`` beside its
metrics holds the same evaluation made afterwards by ``marl-gn evaluate RUN --episodes 100``)
and of the last periodic one. ``collect`` copies the runs' data (recipes, metrics,
``final_eval.json``; no checkpoints) into the repository.

Usage:
    python benchmarks/tuning_study.py list
    python benchmarks/tuning_study.py run n3_ablation --seeds 0 1 2 --jobs 2
    python benchmarks/tuning_study.py run n3_ablation --cells tuned no_td3
    python benchmarks/tuning_study.py table n3_ablation --out docs/results/tuning/n3_ablation.md
    python benchmarks/tuning_study.py collect n3_ablation docs/results/data/tuning
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path("runs/tuning")
FINAL_EVAL = "final_eval.json"  # a later 100-episode evaluation of a run that has no final/
MARL_GN = [sys.executable, "-m", "marl_gn.cli"]
COMMON = ["threads=1", "logger.console=false", "control.checkpoint.save_buffer=false"]


def schedule(frames: int, *, num_agents: int) -> list[str]:
    """The quickstart's schedule stretched to ``frames``: ten evaluations, noise annealed over
    60% of the frames, one checkpoint at the end."""
    return [
        f"env.num_agents={num_agents}",
        f"control.total_frames={frames}",
        f"control.eval.every_frames={frames // 10}",
        f"control.exploration.annealing_frames={frames * 6 // 10}",
        f"control.checkpoint.every_frames={frames}",
    ]


@dataclass
class Study:
    """A recipe, a schedule and cells of overrides.

    Attributes:
        recipe (str): The recipe every cell starts from.
        base (list[str]): Overrides of every cell (the schedule).
        cells (dict[str, list[str]]): Cell name to its own overrides.
        seeds (tuple[int, ...]): Default seeds.
    """

    recipe: str
    base: list[str]
    cells: dict[str, list[str]]
    seeds: tuple[int, ...] = (0, 1, 2)
    doc: str = field(default="")


PAPER = [  # spread_tuned with every tuned setting off: spread_paper's settings exactly
    "control.policy_obs=observation",
    "control.td3.twin_critics=false",
    "control.td3.target_noise=0.0",
    "control.td3.policy_delay=1",
]
TD3 = [
    "control.td3.twin_critics=true",
    "control.td3.target_noise=0.1",
    "control.td3.policy_delay=2",
]
N6 = schedule(100_000, num_agents=6)
N10 = schedule(150_000, num_agents=10)
FROZEN = [
    "control.embedding.mode=frozen",
    "control.embedding.pretrain.recipe=predict_state_gn",
    "control.embedding.normalize=checkpoint",
]
KNN4 = ["control.embedding.graph=knn", "control.embedding.k=4"]
DENSITY = "env.task_kwargs.constant_density=true"
CREDIT = "env.task_kwargs.credit=difference"  # each agent's difference reward (issue 34)
MANY = [CREDIT, "control.critic_obs=local"]  # the many-agent settings: with local critics
ALGORITHMS = {
    "gn_maddpg": [],
    "maddpg": ["control.algorithm=maddpg"],
    "ddpg": ["control.algorithm=ddpg"],
}
HALF_N10 = ["control.total_frames=75000", "control.checkpoint.every_frames=75000"]


def expansion(kind: str, horizon: int) -> list[str]:
    """The overrides of value expansion by ``horizon`` steps of a ``kind`` model; a learnt one
    (not the simulator) starts with 1000 model-only updates."""
    learnt = [] if kind == "simulator" else ["control.model.warmup_updates=1000"]
    return [f"control.model.kind={kind}", f"control.model.horizon={horizon}", *learnt]


def expansion_cells(horizons: tuple[int, ...]) -> dict[str, list[str]]:
    """The value-expansion study's cells: ``model_free``, then ``simulator_hH`` for each horizon,
    then ``gn_hH``, ``mlp_hH`` and ``in_hH`` (models trained online) for each horizon, in that
    order."""
    return {
        "model_free": [],
        **{f"simulator_h{h}": expansion("simulator", h) for h in horizons},
        **{f"{kind}_h{h}": expansion(kind, h) for h in horizons for kind in ("gn", "mlp", "in")},
    }


def n30(frames: int) -> list[str]:
    """N = 30 on the constant-density world with the many-agent settings and GN-MADDPG's
    4-nearest-neighbour graph, ``frames`` long, a replay buffer of 50k transitions."""
    return [
        *schedule(frames, num_agents=30),
        "control.replay.size=50000",
        DENSITY,
        *MANY,
        *KNN4,
    ]


STUDIES: dict[str, Study] = {
    "n3_ablation": Study(
        "spread_tuned",
        [],
        {
            "tuned": [],
            "paper": PAPER,
            "plus_nstep": ["control.n_step=3"],
            "local_only": [*PAPER[1:], "control.policy_obs=local"],
            "td3_only": [*PAPER[:1], *TD3],
            "entity_policy": [*PAPER[1:], "control.policy_obs=entity"],
            "plus_layer_norm": ["control.network.layer_norm=true"],
        },
        seeds=(0,),
        doc="GN-MADDPG at N = 3 on the quickstart's schedule (260k frames): the tuned recipe, "
        "each technique off, the paper's settings, one seed per ablation cell (local_only and "
        "td3_only: seeds 0-2; tuned and paper: n3_algorithms' gn_maddpg and gn_maddpg_paper)",
    ),
    "n6_ablation": Study(
        "spread_tuned",
        N6,
        {
            "tuned": [],
            "paper": PAPER,
            "local_only": [*PAPER[1:], "control.policy_obs=local"],
            "td3_only": [*PAPER[:1], *TD3],
        },
        doc="n3_ablation's cells at N = 6 (GN-MADDPG, 100k frames, 3 seeds; the tuned cell's "
        "runs are n6_algorithms' gn_maddpg)",
    ),
    "n3_algorithms": Study(
        "spread_tuned",
        [],
        {
            "gn_maddpg": [],
            "maddpg": ["control.algorithm=maddpg"],
            "ddpg": ["control.algorithm=ddpg"],
            "gn_maddpg_paper": PAPER,
        },
        doc="DDPG, MADDPG and GN-MADDPG (joint) with the tuned settings at N = 3, and GN-MADDPG "
        "with the paper's, 3 seeds, 260k frames",
    ),
    "n6_algorithms": Study(
        "spread_tuned",
        N6,
        {
            "gn_maddpg": [],
            "maddpg": ["control.algorithm=maddpg"],
            "ddpg": ["control.algorithm=ddpg"],
            "maddpg_paper": [*PAPER, "control.algorithm=maddpg"],
        },
        doc="GN-MADDPG, MADDPG and DDPG with the tuned settings at N = 6 (100k frames, the "
        "scaling study's schedule), and MADDPG with the paper's, 3 seeds",
    ),
    "n10_algorithms": Study(
        "spread_tuned",
        N10,
        {
            "gn_maddpg": [],
            "maddpg": ["control.algorithm=maddpg"],
            "ddpg": ["control.algorithm=ddpg"],
            "gn_maddpg_hidden32": ["control.embedding.hidden_size=32"],
        },
        doc="GN-MADDPG, MADDPG and DDPG with the tuned settings at N = 10 (150k frames: the N = 6 "
        "curves flatten by 50k), 3 seeds; GN-MADDPG with an embedding of 32 numbers per agent "
        "instead of the paper's 8",
    ),
    "mve_n3": Study(
        "spread_tuned",
        [*schedule(100_000, num_agents=3), "control.algorithm=maddpg"],
        expansion_cells((3, 1, 5)),
        doc="MADDPG with the tuned settings at N = 3 (100k frames) with the critics' targets "
        "expanded by H imagined steps (issue 23): model-free, the simulator as the model, and GN, "
        "MLP and IN models trained online (1000 model-only updates first), H = 1, 3 and 5",
    ),
    "mve_n6": Study(
        "spread_tuned",
        [*N6, "control.algorithm=maddpg"],
        expansion_cells((3, 1, 5)),
        doc="mve_n3's cells at N = 6 (the n6_algorithms schedule, 100k frames)",
    ),
    "mve_n10": Study(
        "spread_tuned",
        [*N10, "control.algorithm=maddpg", *HALF_N10],
        expansion_cells((3, 1, 5)),
        doc="mve_n6's cells at N = 10 on the first half of n10_algorithms' schedule (75k of its "
        "150k frames, noise annealed over 90k as there): does expansion reach model-free's "
        "150k score in half the frames? H = 1, 3 and 5 as in mve_n6 (model_free: the "
        "n10_algorithms maddpg runs)",
    ),
    "frozen_tuned": Study(
        "spread_tuned",
        [],
        {
            "n3": FROZEN,
            "n6": [*N6, *FROZEN],
            "n10": [*N10, *FROZEN],
        },
        doc="GN-MADDPG with the paper's frozen state-prediction GN (E standardized by its "
        "predictor's statistics) and the tuned settings, at N = 3 (the quickstart's 260k "
        "frames), 6 and 10 (the n6/n10_algorithms schedules): the frozen row of the paper's "
        "claim, against the joint rows of n3/n6/n10_algorithms",
    ),
    "n30_tuned": Study(
        "spread_tuned",
        [*schedule(30_000, num_agents=30), "control.replay.size=50000"],
        {
            "gn_maddpg_knn4": KNN4,
            "maddpg": ["control.algorithm=maddpg"],
            "gn_maddpg_knn4_constant_density": [*KNN4, DENSITY],
            "maddpg_constant_density": ["control.algorithm=maddpg", DENSITY],
        },
        doc="N = 30 with the tuned settings, 30k frames (MADDPG's critic reads every agent: "
        "what fits here): the local GN-MADDPG on a 4-nearest-neighbour graph and MADDPG, on "
        "mpe2's world and on the constant-density world (side growing with sqrt(N))",
    ),
    "n6_credit": Study(
        "spread_tuned",
        [*N6, CREDIT],
        dict(ALGORITHMS),
        doc="GN-MADDPG, MADDPG and DDPG with the tuned settings at N = 6 (n6_algorithms' "
        "schedule), each agent learning from its difference reward (env.task_kwargs.credit="
        "difference; scored on the shared reward), 3 seeds",
    ),
    "n6_local_critic": Study(
        "spread_tuned",
        [*N6, *MANY],
        dict(ALGORITHMS),
        doc="n6_credit with every critic on the local view in place of o_i "
        "(control.critic_obs=local: DDPG's and GN-MADDPG's critic inputs do not grow with N)",
    ),
    "n6_local_critic_shared": Study(
        "spread_tuned",
        [*N6, "control.critic_obs=local"],
        {"gn_maddpg": [], "maddpg": ["control.algorithm=maddpg"]},
        doc="n6_local_critic's critics on the local view with mpe2's shared reward: which of "
        "the two levers does it",
    ),
    "n6_imitation": Study(
        "spread_tuned",
        [*N6, *MANY, "control.imitation.policy=unclaimed_landmark"],
        {"gn_maddpg": []},
        doc="n6_local_critic's GN-MADDPG from a warm start that imitates the unclaimed-landmark "
        "rule (a reference: how far RL climbs above the rule it starts from)",
    ),
    "n6_long": Study(
        "spread_tuned",
        [*schedule(150_000, num_agents=6), *MANY],
        {"gn_maddpg": []},
        doc="n6_local_critic's GN-MADDPG on the N = 10 schedule (150k frames, noise annealed "
        "over 90k): does N = 6 gain from the longer schedule as N = 10 did",
    ),
    "n6_view": Study(
        "spread_tuned",
        [*N6, *MANY],
        {"landmarks4_agents3": ["control.local_obs.landmarks=4", "control.local_obs.agents=3"]},
        doc="n6_local_critic's GN-MADDPG with a local view sized for N = 6 (4 landmarks, 3 "
        "teammates, against 3 and 2 chosen at N = 3), for policy and critic",
    ),
    "n10_local_critic": Study(
        "spread_tuned",
        [*N10, *MANY],
        dict(ALGORITHMS),
        doc="n6_local_critic's cells at N = 10 (n10_algorithms' schedule, 150k frames)",
    ),
    "n3_local_critic": Study(
        "spread_tuned",
        list(MANY),
        dict(ALGORITHMS),
        doc="n6_local_critic's cells at N = 3 on the quickstart's schedule (260k frames)",
    ),
    "n30_local_critic": Study(
        "spread_tuned",
        n30(30_000),
        {
            "gn_maddpg": [],
            "gn_maddpg_from_n10": [
                "control.init_from={root}/n10_local_critic/gn_maddpg/seed{seed}"
            ],
            "ddpg": ["control.algorithm=ddpg"],
        },
        doc="N = 30 on the constant-density world, 30k frames, difference rewards, critics on "
        "the local view, GN-MADDPG on a 4-nearest-neighbour graph: from scratch, and from the "
        "n10_local_critic run of the same seed (control.init_from: the policy, the critic and the "
        "GN do not depend on N); DDPG from scratch",
    ),
    "n3_quick": Study(
        "spread_tuned",
        [*schedule(100_000, num_agents=3), *MANY],
        dict(ALGORITHMS),
        doc="n3_local_critic's cells on 100k frames (its curves are level from 60k on): "
        "the quickstart's schedule since the many-agent settings",
    ),
    "n30_long": Study(
        "spread_tuned",
        n30(100_000),
        dict(ALGORITHMS),
        doc="n30_local_critic's GN-MADDPG from scratch on 100k frames (its 30k-frame curve was "
        "still rising), and MADDPG and DDPG on the same settings",
    ),
    "n6_cosine": Study(
        "spread_tuned",
        [*N6, *MANY, "control.lr_schedule=cosine"],
        {"gn_maddpg": []},
        doc="n6_local_critic's GN-MADDPG with every learning rate decayed on a cosine to 0.1x "
        "over the run: after the exploration noise reaches its floor the critics' TD error "
        "doubles, Q keeps rising and the score falls (n6_long); does a decaying rate hold the peak",
    ),
    "n30_curriculum": Study(
        "spread_n30_curriculum",
        [],
        {"gn_maddpg": []},
        doc="the curriculum N = 3 -> 6 -> 10 -> 30 in one run folder (spread_n30_curriculum: "
        "the quickstart's 100k frames, then 50k at N = 6, 75k at N = 10 and 50k at N = 30 on the "
        "constant-density world, each stage started from the one before)",
    ),
    "n10_credit": Study(
        "spread_tuned",
        [*N10, CREDIT],
        dict(ALGORITHMS),
        doc="n6_credit's cells at N = 10 (n10_algorithms' schedule, 150k frames)",
    ),
    "n6_probe": Study(
        "spread_tuned",
        N6,
        {
            "lr_1e-3": ["control.actor_lr=0.001", "control.critic_lr=0.001"],
            "wide": ["control.network.num_cells=128"],
            "sees_all": ["control.local_obs.landmarks=6", "control.local_obs.agents=5"],
            "noise_end_0.1": ["control.exploration.sigma_end=0.1"],
            "updates_16": ["control.updates_per_batch=16"],
            "batch_1024": ["control.batch_size=1024"],
            "gamma_0.99": ["control.gamma=0.99"],
            "simulator_h3": expansion("simulator", 3),
            "gn_model_h3": expansion("gn", 3),
            "in_model_h3": expansion("in", 3),
        },
        seeds=(0,),
        doc="one setting at a time on the tuned GN-MADDPG at N = 6 (100k frames; the tuned "
        "cell: n6_algorithms' gn_maddpg, 0.38): what might lift the N = 6 plateau, and "
        "GN-MADDPG's own critics with value expansion (issue 23; the GN and IN models and the "
        "simulator on seeds 0-2)",
    ),
    "n3_frozen": Study(
        "spread_paper",
        [*schedule(150_000, num_agents=3), "control.eval.every_frames=10000"],
        {
            "joint": [],
            "frozen_state_standardized": [
                "control.embedding.mode=frozen",
                "control.embedding.pretrain.recipe=predict_state_gn",
                "control.embedding.normalize=checkpoint",
            ],
            "frozen_action_standardized": [  # the pretrained-action recipe, expert at 150k
                "control.embedding.mode=frozen",
                "control.embedding.pretrain.recipe=predict_action_gn",
                "control.embedding.pretrain.expert=spread_paper",
                "control.embedding.pretrain.expert_overrides=[control.algorithm=maddpg,"
                "control.total_frames=150000,control.exploration.annealing_frames=90000,"
                "control.eval.every_frames=50000,control.checkpoint.every_frames=150000]",
                "control.embedding.normalize=checkpoint",
            ],
        },
        doc="the paper's frozen state- and action-prediction GNs with E standardized by their "
        "predictors' statistics against the GN trained with the critics, Fig. 6's protocol "
        "(150k frames; the action predictor's MADDPG expert trained for 150k frames first)",
    ),
}


def run_dir(root: Path, study: str, cell: str, seed: int) -> Path:
    """``ROOT/STUDY/CELL/seedK``."""
    return root / study / cell / f"seed{seed}"


def train_one(root: Path, name: str, study: Study, cell: str, seed: int) -> str:
    """Train one (cell, seed) unless it is done; a failed run is kept and marked ``FAILED``."""
    out = run_dir(root, name, cell, seed)
    if (out / "DONE").exists():
        return f"done before: {out}"
    if out.exists():
        shutil.rmtree(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    from marl_gn.config import merge_overrides

    cell_overrides = [
        o.replace("{seed}", str(seed)).replace("{root}", str(root)) for o in study.cells[cell]
    ]
    args = merge_overrides(study.base, cell_overrides, [f"seed={seed}"], COMMON, [f"run.dir={out}"])
    t0 = time.perf_counter()
    proc = subprocess.run(
        [*MARL_GN, "train", study.recipe, *args, "--no-progress"],
        capture_output=True,
        text=True,
    )
    (out.parent / f"seed{seed}.log").write_text(proc.stdout + proc.stderr)
    if proc.returncode != 0:
        out.mkdir(parents=True, exist_ok=True)
        (out / "FAILED").touch()
        return f"FAILED ({proc.returncode}): {out}"
    (out / "DONE").touch()
    return f"{time.perf_counter() - t0:.0f} s: {out}: {proc.stdout.strip().splitlines()[-2:]}"


def scores(path: Path) -> dict[str, float]:
    """The run's last periodic score (``eval``, 20 episodes) and, where it has one, its final
    100-episode evaluation (``final``)."""
    from marl_gn.runs import read_metrics

    metrics = read_metrics(path)
    out = {}
    for key in ("final/normalized_score", "eval/normalized_score"):
        if metrics.get(key):
            out[key.split("/")[0]] = metrics[key][-1][1]
    later = path / FINAL_EVAL
    if "final" not in out and later.exists():
        out["final"] = json.loads(later.read_text())["final/normalized_score"]
    return out


def _interval(values: list[float]) -> str:
    from marl_gn.analysis.stats import bootstrap_ci

    if not values:
        return "-"
    ci = bootstrap_ci(np.array(values))
    return f"{float(ci.mean):.2f} [{float(ci.low):.2f}, {float(ci.high):.2f}]"


def table(root: Path, name: str, study: Study, seeds) -> str:
    """Markdown table: every cell's scores over its finished seeds, mean and 95% interval, for
    the final 100-episode evaluation and for the last periodic (20-episode) one. Finished: a
    ``DONE`` marker, or (in collected data, which have none) a final evaluation."""
    lines = [
        "| cell | overrides | seeds | final, 100 episodes | last periodic, 20 episodes | "
        "per seed (final, else periodic) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for cell, overrides in study.cells.items():
        runs = [run_dir(root, name, cell, s) for s in seeds]
        found = [(r, scores(r)) for r in runs if (r / "metrics.csv").exists()]
        found = [f for r, f in found if f and ((r / "DONE").exists() or "final" in f)]
        if not found:
            continue
        final = [f["final"] for f in found if "final" in f]
        last = [f["eval"] for f in found if "eval" in f]
        each = ", ".join(f"{f.get('final', f.get('eval')):.2f}" for f in found)
        shown = " ".join(overrides) or "(the study's base)"
        n_final = f" ({len(final)} with final)" if len(final) != len(found) else ""
        lines.append(
            f"| {cell} | `{shown}` | {len(found)}{n_final} | {_interval(final)} | "
            f"{_interval(last)} | {each} |"
        )
    return "\n".join(lines) + "\n"


def collect(root: Path, name: str, dest: Path) -> int:
    """Copy every finished run's ``recipe.yaml`` and ``metrics.csv`` to ``dest/STUDY/...``, and
    those of its stage folders (a curriculum's ``curriculum/curriculum/...``)."""
    count = 0
    for done in sorted((root / name).glob("*/seed*/DONE")):
        for src in [done.parent, *sorted(p.parent for p in done.parent.rglob("*/recipe.yaml"))]:
            target = dest / name / src.relative_to(root / name)
            target.mkdir(parents=True, exist_ok=True)
            for f in ("recipe.yaml", "metrics.csv", FINAL_EVAL):
                if (src / f).exists():
                    shutil.copy2(src / f, target / f)
        count += 1
    return count


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("action", choices=("list", "run", "table", "collect"))
    p.add_argument("study", nargs="?")
    p.add_argument("dest", nargs="?", help="collect: the destination folder")
    p.add_argument("--root", type=Path, default=ROOT)
    p.add_argument("--seeds", type=int, nargs="+")
    p.add_argument("--cells", nargs="+", help="only these cells")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", type=Path, help="table: write it there too")
    a = p.parse_args(argv)
    if a.action == "list":
        for name, s in STUDIES.items():
            print(f"{name}: {s.recipe}, cells {', '.join(s.cells)}; {s.doc}")
        return 0
    if a.study not in STUDIES:
        p.error(f"unknown study {a.study!r}; choose one of {sorted(STUDIES)}")
    study = STUDIES[a.study]
    seeds = a.seeds or study.seeds
    cells = a.cells or list(study.cells)
    unknown = sorted(set(cells) - set(study.cells))
    if unknown:
        p.error(f"unknown cells {unknown}; the study has {list(study.cells)}")
    if a.action == "run":
        jobs = [(cell, seed) for seed in seeds for cell in cells]
        with ThreadPoolExecutor(a.jobs) as pool:
            for line in pool.map(lambda j: train_one(a.root, a.study, study, *j), jobs):
                print(line, flush=True)
    elif a.action == "table":
        text = table(a.root, a.study, study, seeds)
        print(text)
        if a.out:
            a.out.parent.mkdir(parents=True, exist_ok=True)
            a.out.write_text(text)
    else:
        if a.dest is None:
            p.error("collect needs a destination folder")
        print(f"{collect(a.root, a.study, Path(a.dest))} runs copied to {a.dest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
