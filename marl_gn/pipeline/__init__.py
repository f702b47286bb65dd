"""A training recipe from start to end: the paper's pipeline of prediction, then control.

:func:`~marl_gn.pipeline.stages.train_recipe` is what ``marl-gn train`` and a sweep's job run:
with ``control.embedding.pretrain`` set it trains, in one run folder, an expert (optional), a
GN predictor, then GN-MADDPG with the predictor's embedding; with ``control.curriculum`` set, a
chain of control recipes (N = 3, then 6, ...), each started from the one before; otherwise it is
:func:`marl_gn.control.train`. It sits above both learning layers, which import neither it nor
each other's stages.
"""

from marl_gn.pipeline.stages import (
    CURRICULUM_DIR,
    EXPERT_DIR,
    PRETRAIN_DIR,
    STAGE_FILE,
    check_training,
    stage_model,
    stage_recipes,
    train_recipe,
)

__all__ = [
    "CURRICULUM_DIR",
    "EXPERT_DIR",
    "PRETRAIN_DIR",
    "STAGE_FILE",
    "check_training",
    "stage_model",
    "stage_recipes",
    "train_recipe",
]
