"""The stages of a training recipe in one run folder: curriculum, expert, prediction, control.

With ``control.embedding.pretrain.recipe`` set, :func:`train_recipe` runs::

    RUN_DIR/expert/     a control run (pretrain.expert), whose policy is the expert of
                        action prediction (predict.policy: checkpoint)      [optional]
    RUN_DIR/pretrain/   the prediction run; its predictor.pt is the embedding
    RUN_DIR/            GN-MADDPG with that embedding, frozen or finetune

With ``control.curriculum.recipe`` set instead, it runs::

    RUN_DIR/curriculum/ a control run of that recipe (with its own stages, so a chain of
                        curricula nests: RUN_DIR/curriculum/curriculum/...)
    RUN_DIR/            this recipe, its learner started from the stage's (control.init_from)

Each stage folder is a run folder of its own (``recipe.yaml``, ``metrics.csv``, ``log.txt``) and
gets ``stage.yaml`` (``status: done``) when it finishes, so that ``marl-gn train --resume
RUN_DIR`` continues where the run stopped: a finished stage is skipped, an interrupted control
stage (the expert, or the final one) resumes from its checkpoint, and an interrupted prediction
stage starts again (it has no optimizer checkpoint; it takes minutes). The final metrics of the
prediction stage are also logged into ``RUN_DIR/metrics.csv`` at step 0, as
``train/pretrain/<metric>``. The recipe saved in ``RUN_DIR`` is the one given; the embedding
checkpoint of the control stage is derived from the folder, never written back.
"""

from __future__ import annotations

import logging
import shutil
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import yaml

from marl_gn import control  # control.train is looked up at each call (tests replace it)
from marl_gn.config import LoggerConfig, RecipeConfig, RecipeError, load_recipe, merge_overrides
from marl_gn.config.algorithms import algorithm_spec
from marl_gn.config.control import CurriculumConfig, PretrainConfig
from marl_gn.config.yaml_files import read_yaml
from marl_gn.control.checkpoint import CHECKPOINT_FILE, load_checkpoint
from marl_gn.control.embedding import TARGET_INPUTS, LoadedModel, check_loaded_model
from marl_gn.control.trainer import TrainResult
from marl_gn.prediction.train import PREDICTOR_FILE, train_predictor
from marl_gn.runs.metrics import FINAL_EVALUATION, MetricLogger, read_metrics
from marl_gn.runs.run_dir import (
    LOG_FILE,
    METRICS_FILE,
    PRETRAIN_DIR,
    RECIPE_FILE,
    add_recipe_notes,
    create_run_dir,
    setup_logging,
)

EXPERT_DIR = "expert"
CURRICULUM_DIR = "curriculum"
STAGE_FILE = "stage.yaml"
"""In a finished stage folder: ``status: done`` (and the prediction stage's final metrics)."""

log = logging.getLogger("marl_gn")


@dataclass(frozen=True)
class StageRecipes:
    """The resolved recipe of every stage of a training recipe.

    Attributes:
        expert (RecipeConfig | None): The expert's control recipe, run in ``RUN_DIR/expert``.
        pretrain (RecipeConfig | None): The prediction recipe, run in ``RUN_DIR/pretrain``.
        control (RecipeConfig): The control recipe; with pretraining, its embedding checkpoint
            is ``RUN_DIR/pretrain/predictor.pt``; with a curriculum, its ``init_from`` is
            ``RUN_DIR/curriculum``.
        curriculum (RecipeConfig | None): The curriculum stage's recipe, run (with its own
            stages) in ``RUN_DIR/curriculum``.
    """

    expert: RecipeConfig | None
    pretrain: RecipeConfig | None
    control: RecipeConfig
    curriculum: RecipeConfig | None = None


def stage_recipes(cfg: RecipeConfig, run_dir: str | Path) -> StageRecipes:
    """Resolve the stages of ``cfg`` for the run folder ``run_dir``.

    The expert and prediction recipes get ``cfg``'s ``seed``, ``env.task``, ``env.num_agents``,
    ``env.backend`` and ``env.task_kwargs`` (then their own overrides win nothing over these),
    their run folder, and the prediction recipe the expert's folder as ``predict.expert``.

    Raises:
        RecipeError: A stage's recipe does not load or does not fit (named by its file), an
            expert with stages of its own, a prediction stage whose model cannot be the
            embedding (:func:`stage_model`), or ``control.embedding.aux_weight`` asks a
            state-prediction loss of an action predictor's decoder.
    """
    pre, run_dir = cfg.control.embedding.pretrain, Path(run_dir)
    if cfg.control.curriculum.recipe:
        return _curriculum(cfg, run_dir)
    if not pre.recipe:
        return StageRecipes(None, None, cfg)
    n = "null" if cfg.env.num_agents is None else cfg.env.num_agents
    common = [
        f"seed={cfg.seed}",
        f"env.task={cfg.env.task}",
        f"env.num_agents={n}",
        f"env.backend={cfg.env.backend}",
        f"logger.console={str(cfg.logger.console).lower()}",
    ]
    # the stage's seed, task and N are the run's (common comes after), whatever its overrides say
    expert = None
    data = []
    if pre.expert:
        expert_dir = run_dir / EXPERT_DIR
        expert = load_recipe(
            pre.expert,
            merge_overrides(pre.expert_overrides, common, [f"run.dir={expert_dir}"]),
            command="train",
        )
        expert = _same_world(expert, cfg)
        if expert.control.embedding.pretrain.recipe:
            raise RecipeError(
                f"{pre.expert} has stages of its own (control.embedding.pretrain.recipe: "
                f"{expert.control.embedding.pretrain.recipe}), which an expert stage does not run; "
                "give an expert recipe without pretraining",
                key="control.embedding.pretrain.expert",
            )
        data = ["predict.policy=checkpoint", f"predict.expert={expert_dir}"]
    pretrain = load_recipe(
        pre.recipe,
        merge_overrides(pre.overrides, common, data, [f"run.dir={run_dir / PRETRAIN_DIR}"]),
        command="predict",
    )
    pretrain = _same_world(pretrain, cfg)
    if cfg.control.embedding.aux_weight > 0 and pretrain.predict.target != "state":
        raise RecipeError(
            f"predicts the change of the node states with the GN decoder, and {pre.recipe} "
            f"trains an action predictor (predict.target: {pretrain.predict.target}): its "
            "decoder has no state target; use aux_weight 0",
            key="control.embedding.aux_weight",
        )
    stage_model(pre.recipe, pretrain)
    emb = replace(  # the control stage proper: the pretrained embedding, no stages of its own
        cfg.control.embedding,
        checkpoint=str(run_dir / PRETRAIN_DIR / PREDICTOR_FILE),
        pretrain=PretrainConfig(),
    )
    control = replace(cfg, control=replace(cfg.control, embedding=emb))
    return StageRecipes(expert, pretrain, control)


def _curriculum(cfg: RecipeConfig, run_dir: Path) -> StageRecipes:
    """The stages of a recipe with ``control.curriculum``: the stage's recipe in
    ``RUN_DIR/curriculum`` (this run's seed, threads, device, console and
    ``control.checkpoint.save_buffer``), then this recipe started from it."""
    c, key = cfg.control, "control.curriculum.recipe"
    clash = "control.embedding.pretrain.recipe" if c.embedding.pretrain.recipe else None
    clash = "control.init_from" if c.init_from else clash
    if clash:
        raise RecipeError(
            f"a curriculum stage sets where the learner starts, and so does {clash}; give one",
            key=key,
        )
    stage_dir = run_dir / CURRICULUM_DIR
    threads = "null" if cfg.threads is None else cfg.threads
    common = [
        f"seed={cfg.seed}",
        f"threads={threads}",
        f"device={cfg.device}",
        f"logger.console={str(cfg.logger.console).lower()}",
        f"control.checkpoint.save_buffer={str(c.checkpoint.save_buffer).lower()}",
        f"run.dir={stage_dir}",
    ]
    stage = load_recipe(
        c.curriculum.recipe,
        merge_overrides(c.curriculum.overrides, common),
        command="train",
    )
    if stage.env.task != cfg.env.task:
        raise RecipeError(
            f"{c.curriculum.recipe} trains {stage.env.task} and this recipe {cfg.env.task}: a "
            "curriculum stage's learner starts this run only on the same task",
            key=key,
        )
    own = replace(c, init_from=str(stage_dir), curriculum=CurriculumConfig())
    return StageRecipes(None, None, replace(cfg, control=own), curriculum=stage)


def _same_world(stage: RecipeConfig, cfg: RecipeConfig) -> RecipeConfig:
    """``stage`` with the run's ``env.task_kwargs`` (the world its node states come from),
    whatever the stage's recipe says."""
    return replace(stage, env=replace(stage.env, task_kwargs=dict(cfg.env.task_kwargs)))


def stage_model(name: str, pretrain: RecipeConfig) -> LoadedModel:
    """The GN module that the prediction stage ``pretrain`` (of recipe ``name``) will write, for
    :func:`~marl_gn.control.embedding.check_loaded_model`.

    Raises:
        RecipeError: A model that cannot be the embedding (not ``gn``, edge features, an action
            predictor on observations).
    """
    p, key = pretrain.predict, "control.embedding.pretrain.recipe"
    problem = None
    if p.model.name != "gn":
        problem = f"trains a {p.model.name!r} model"
    elif p.model.edge_features:
        problem = "trains a GN module with edge features (predict.model.edge_features)"
    elif p.target == "action" and p.inputs != "node_state":
        problem = f"trains an action predictor on {p.inputs} (predict.inputs)"
    if problem:
        raise RecipeError(
            f"{name} {problem}; the embedding needs a 'gn' model on node states without edge "
            "features (set it in control.embedding.pretrain.overrides)",
            key=key,
        )
    return LoadedModel(
        f"the prediction stage ({name})",
        TARGET_INPUTS[p.target],
        p.model.hidden_size,
        p.model.hidden_size,  # a predictor's MLPs are as wide as its hidden state
        p.model.message_passing_steps,
        target=p.target,
        task=pretrain.env.task,
        backend=pretrain.env.backend,
        num_agents=pretrain.env.num_agents,
    )


def check_training(
    cfg: RecipeConfig, run_dir: str | Path | None = None, *, resume: bool = False
) -> list[str]:
    """Refuse what :func:`train_recipe` could not honour, before any folder or stage exists.

    Resolves the stages (:func:`stage_recipes`) and checks the embedding that the control stage
    loads against the recipe (:func:`~marl_gn.control.embedding.check_loaded_model`): the
    prediction stage's model, or the predictor in ``control.embedding.checkpoint``, read from
    the file. On ``resume`` only a prediction stage still to run is checked (the run started
    with the rest, and a resumed run cannot change the embedding), and the run must have
    something left to do (:func:`_check_frames_left`: frames, or its final evaluation).

    Args:
        cfg (RecipeConfig): The training recipe.
        run_dir (str | Path | None): The run folder, where known (its stage folders are named
            in the stages' recipes); default ``run.dir`` or ``run.root``.
        resume (bool, default False): ``cfg`` continues the run in ``run_dir``.

    Returns:
        list[str]: The settings honoured differently, for the run's ``recipe.yaml``.

    Raises:
        RecipeError, MissingFileError, FileFormatError: What cannot be honoured or read.
    """
    run_dir = Path(run_dir if run_dir is not None else cfg.run.dir or cfg.run.root)
    if resume:
        _check_frames_left(cfg, run_dir)
    stages = stage_recipes(cfg, run_dir)
    stage_dir = run_dir / CURRICULUM_DIR
    if stages.curriculum is not None and not is_done(stage_dir):  # the whole chain, first
        check_training(stages.curriculum, stage_dir, resume=_started(stage_dir))
    e = cfg.control.embedding
    if not algorithm_spec(cfg.control.algorithm).has_embedding or e.mode == "joint":
        return []
    if stages.pretrain is not None:
        if resume and is_done(run_dir / PRETRAIN_DIR):
            return []
        return check_loaded_model(cfg, stage_model(e.pretrain.recipe, stages.pretrain))
    if e.checkpoint and not resume:
        return check_loaded_model(cfg, LoadedModel.of_checkpoint(e.checkpoint, e.mode))
    return []


def _check_frames_left(cfg: RecipeConfig, run_dir: Path) -> None:
    """Refuse a resume with nothing to do: a ``control.total_frames`` below the frames of the
    run's checkpoint (it cannot be untrained), or as many with the final evaluation done (or
    none asked: ``control.eval.final_episodes`` 0). A run stopped at its last batch or in its
    final evaluation resumes to run it."""
    checkpoint = run_dir / CHECKPOINT_FILE
    if not checkpoint.is_file():
        return
    done = int(load_checkpoint(checkpoint, mmap=True)["counters"]["frames"])  # not the buffer
    total, batch = cfg.control.total_frames, cfg.control.frames_per_batch
    if total < done:
        raise RecipeError(
            f"{total} is below the {done} frames {run_dir} has trained; give at least "
            f"{done + batch} to train it longer, or evaluate it as it is (marl-gn evaluate "
            f"{run_dir})",
            source="--resume",
            key="control.total_frames",
        )
    if total == done and _final_evaluation_done(cfg, run_dir, done):
        raise RecipeError(
            f"{run_dir} is finished ({done} of control.total_frames {total} frames, its final "
            f"evaluation done); to train it longer: marl-gn train --resume {run_dir} "
            f"control.total_frames={done + batch} (or more)",
            source="--resume",
        )


def _final_evaluation_done(cfg: RecipeConfig, run_dir: Path, frames: int) -> bool:
    if cfg.control.eval.final_episodes == 0:
        return True
    logged = read_metrics(run_dir) if (run_dir / METRICS_FILE).is_file() else {}
    final = (
        s for name, series in logged.items() if name.startswith(FINAL_EVALUATION) for s in series
    )
    return any(step == frames for step, _ in final)


def is_done(stage_dir: str | Path) -> bool:
    """Whether the stage in ``stage_dir`` finished (its ``stage.yaml`` says ``done``)."""
    path = Path(stage_dir) / STAGE_FILE
    return path.is_file() and (read_yaml(path) or {}).get("status") == "done"


def _started(stage_dir: Path) -> bool:
    """Whether a curriculum stage was started in ``stage_dir`` (it resumes, its own stages
    included)."""
    return (stage_dir / RECIPE_FILE).is_file()


def _mark_done(stage_dir: Path, **extra: Any) -> None:
    tmp = stage_dir / (STAGE_FILE + ".tmp")
    tmp.write_text(yaml.safe_dump({"status": "done", **extra}, sort_keys=False))
    tmp.replace(stage_dir / STAGE_FILE)


def _fresh(stage_dir: Path) -> None:
    """An unfinished stage that cannot resume starts again in an empty folder."""
    if stage_dir.exists():
        log.info("%s: restarting the unfinished stage", stage_dir)
        shutil.rmtree(stage_dir)


def train_recipe(
    cfg: RecipeConfig,
    run_dir: str | Path,
    *,
    resume: bool = False,
    progress: bool = False,
    on_batch=None,
) -> TrainResult:
    """Train a control recipe with its stages (see the module docstring) into ``run_dir``.

    Without ``control.embedding.pretrain`` or ``control.curriculum`` this is
    :func:`marl_gn.control.train`. What it could not honour is refused before any stage runs
    (:func:`check_training`, the whole chain of curriculum stages included); the settings
    honoured differently are logged and, on a new run, written at the top of
    ``RUN_DIR/recipe.yaml`` as comment lines (``# note: ...``).

    Args:
        cfg (RecipeConfig): The resolved recipe (saved in ``run_dir`` already).
        run_dir (str | Path): The run folder.
        resume (bool, default False): Continue an earlier call on this folder.
        progress (bool, default False): Show each stage's progress bar.
        on_batch (Callable[[int], None] | None): As :func:`marl_gn.control.train`, for the
            final control stage.

    Returns:
        TrainResult: Of the control stage; of the expert stage when that was interrupted.

    Raises:
        RecipeError, MissingFileError, FileFormatError: As :func:`check_training`.
    """
    run_dir = Path(run_dir)
    notes = check_training(cfg, run_dir, resume=resume)  # before any stage runs
    stages = stage_recipes(cfg, run_dir)
    for note in notes:
        log.info("note: %s", note)
    if notes and not resume:
        add_recipe_notes(run_dir / RECIPE_FILE, notes)
    stage_dir = run_dir / CURRICULUM_DIR
    if stages.curriculum is not None and not is_done(stage_dir):
        again = _started(stage_dir)
        log.info("stage curriculum: %s -> %s", cfg.control.curriculum.recipe, stage_dir)
        create_run_dir(stages.curriculum, resume=again)
        result = train_recipe(stages.curriculum, stage_dir, resume=again, progress=progress)
        if result.interrupted:
            return result
        _mark_done(stage_dir)
    if stages.expert is not None and not is_done(run_dir / EXPERT_DIR):
        expert_dir = run_dir / EXPERT_DIR
        again = (expert_dir / CHECKPOINT_FILE).is_file()
        if not again:
            _fresh(expert_dir)
        log.info("stage expert: %s -> %s", cfg.control.embedding.pretrain.expert, expert_dir)
        create_run_dir(stages.expert, resume=again)
        result = control.train(stages.expert, expert_dir, resume=again, progress=progress)
        if result.interrupted:
            return result
        _mark_done(expert_dir)
    if stages.pretrain is not None and not is_done(run_dir / PRETRAIN_DIR):
        pretrain_dir = run_dir / PRETRAIN_DIR
        _fresh(pretrain_dir)
        log.info("stage pretrain: %s -> %s", cfg.control.embedding.pretrain.recipe, pretrain_dir)
        create_run_dir(stages.pretrain)
        predicted = train_predictor(stages.pretrain, pretrain_dir, progress=progress)
        _mark_done(pretrain_dir, metrics=predicted.metrics)
    again = resume and (run_dir / CHECKPOINT_FILE).is_file()
    setup_logging(run_dir / LOG_FILE)
    if stages.pretrain is not None and not again:
        _log_pretraining(run_dir)
    return control.train(
        stages.control, run_dir, resume=again, progress=progress, on_batch=on_batch
    )


def _log_pretraining(run_dir: Path) -> None:
    """The prediction stage's final metrics as ``train/pretrain/*`` at step 0 of the run."""
    (run_dir / METRICS_FILE).unlink(missing_ok=True)  # a control stage that never checkpointed
    done = read_yaml(run_dir / PRETRAIN_DIR / STAGE_FILE)
    metrics = {
        "train/pretrain/" + k.removeprefix("predict/"): float(v)
        for k, v in done.get("metrics", {}).items()
    }
    with MetricLogger(run_dir, LoggerConfig(console=False), name="pretrain") as logger:
        logger.log(metrics, step=0)
