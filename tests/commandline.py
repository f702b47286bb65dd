"""The ``marl-gn`` command line of this environment, tiny overrides and the benchmark scripts as
modules, for the tests."""

import importlib.util
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"

SCRIPT = Path(sys.executable).with_name("marl-gn")
COMMAND = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "marl_gn.cli"]

TINY = [
    "env.num_envs=2",
    "control.total_frames=200",
    "control.frames_per_batch=50",
    "control.warmup_frames=100",
    "control.batch_size=32",
    "control.replay.size=1000",
    "control.network.num_cells=16",
    "control.eval.every_frames=100",
    "control.eval.episodes=2",
    "control.eval.final_episodes=0",
    "control.checkpoint.every_frames=100",
    "control.log_every_frames=50",
    "logger.console=false",
]
"""Overrides that make any control recipe train 200 frames (3 updates) in seconds (with no final
evaluation: the tests that check it turn it on)."""


def overridden(*lists):
    """Overrides joined with each key once, a later list's value replacing an earlier one's
    (``marl-gn`` refuses a key given twice)."""
    merged: dict[str, str] = {}
    for overrides in lists:
        for override in overrides:
            merged[override.partition("=")[0]] = override
    return list(merged.values())


TINY_PREDICT = (
    "[predict.iterations=30,predict.eval_every=10,predict.eval_episodes=4,"
    "predict.episodes_per_refresh=4]"
)
"""Overrides of a prediction stage (``control.embedding.pretrain.overrides``) that train it in
seconds."""
TINY_EXPERT = (
    "[control.algorithm=maddpg,"
    + ",".join(o for o in TINY if not o.startswith(("control.log_every", "logger.")))
    + "]"
)
"""Overrides of an expert stage (``control.embedding.pretrain.expert_overrides``): the recipe's
MADDPG expert, tiny."""
TINY_STAGES = {
    "spread_gn_maddpg_pretrained_state": [f"control.embedding.pretrain.overrides={TINY_PREDICT}"],
    "spread_gn_maddpg_pretrained_action": [
        f"control.embedding.pretrain.overrides={TINY_PREDICT}",
        f"control.embedding.pretrain.expert_overrides={TINY_EXPERT}",
    ],
}
"""Per recipe with stages, what makes its stages tiny too."""

RECIPE_DIR = Path(__file__).resolve().parents[1] / "marl_gn" / "recipes"


def train_recipes(*, curricula: bool = False) -> list[str]:
    """Every shipped recipe of ``marl-gn train``, by name; a curriculum recipe
    (``control.curriculum``, whose stages train whole recipes first) only with ``curricula``:
    tests/pipeline/test_stages.py trains a tiny chain instead."""
    from marl_gn.config import load_recipe, recipe_command

    found = []
    for p in sorted(RECIPE_DIR.glob("*.yaml")):
        cfg = load_recipe(p)
        if recipe_command(cfg) == "train" and (curricula or not cfg.control.curriculum.recipe):
            found.append(p.stem)
    return found


def check_pretrained_run(run_dir: Path, recipe: str) -> None:
    """What a pretrained recipe's run folder holds once its stages are done: each stage marked
    done, the predictor of its target, its metrics next to the control run's, and the control
    run's GN weights equal to the predictor's (frozen)."""
    import torch
    import yaml

    from marl_gn.graph.checkpoint import load_predictor
    from marl_gn.runs import read_metrics

    target = "state" if "state" in recipe else "action"
    for stage in ["pretrain"] + (["expert"] if target == "action" else []):
        assert yaml.safe_load((run_dir / stage / "stage.yaml").read_text())["status"] == "done"
    model, info = load_predictor(run_dir / "pretrain" / "predictor.pt")
    assert info["meta"]["target"] == target and model.in_features == (9 if target == "state" else 4)
    metrics = read_metrics(run_dir)
    assert any(name.startswith("train/pretrain/") for name in metrics)
    assert "eval/normalized_score" in metrics
    state = torch.load(run_dir / "checkpoint.pt", weights_only=True)["algo"]
    for name, value in model.state_dict().items():
        assert torch.equal(state[f"embedding.model.{name}"], value), name


def benchmark_module(name: str):
    """``benchmarks/<name>.py`` imported as the module ``name`` (registered in ``sys.modules``,
    whose dataclasses look their module up; the folder on the path, for its own imports)."""
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module
