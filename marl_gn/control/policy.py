"""A trained policy from a training run: its recipe and checkpoint, possibly at another N.

:func:`load_learner` rebuilds the learner of a run and loads the policy's weights (actors and GN
embedding); :func:`load_run_learner` does it from a run folder. ``marl-gn evaluate`` and the
prediction layer's expert (``predict.policy: checkpoint``) use them.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

from marl_gn.config import RecipeError, load_recipe
from marl_gn.config.algorithms import algorithm_spec
from marl_gn.control.algorithm import MultiAgentDDPG, build_algorithm, group_dims
from marl_gn.control.builders import build_env
from marl_gn.control.checkpoint import CHECKPOINT_FILE, load_checkpoint
from marl_gn.runs.run_dir import PREDICTOR_FILE, PRETRAIN_DIR, RECIPE_FILE

POLICY_PREFIXES = ("actors.", "embedding.")
"""The ``state_dict`` entries of a policy (the rest are critics, targets and noise)."""

log = logging.getLogger("marl_gn")


def _graph_at(cfg, env):
    """``cfg`` with a k-NN embedding's ``k`` cut to ``n - 1`` for the ``n`` agents of ``env``
    where it exceeds it: the k-NN graph that reaches every agent is the full graph, as at any
    larger k.

    Raises:
        RecipeError: A k-NN embedding with fewer than 2 agents (no neighbour at all).
    """
    e = cfg.control.embedding
    n = sum(len(agents) for agents in env.base_env.group_map.values())
    if not algorithm_spec(cfg.control.algorithm).has_embedding or e.graph != "knn" or e.k <= n - 1:
        return cfg
    if n < 2:
        raise RecipeError(
            f"a k-NN embedding needs at least 2 agents, got {n}", source="--num-agents"
        )
    log.info("%d agents: the k-NN embedding (k = %d) is the full graph", n, e.k)
    embedding = dataclasses.replace(e, k=n - 1)
    return dataclasses.replace(cfg, control=dataclasses.replace(cfg.control, embedding=embedding))


def load_learner(cfg, state: dict, num_agents: int | None = None):
    """The trained learner with its policy weights from a checkpoint, possibly at another N.

    Args:
        cfg (RecipeConfig): The run's recipe.
        state (dict): The training checkpoint (:func:`marl_gn.control.load_checkpoint`).
        num_agents (int | None): Build for this many agents instead of ``env.num_agents``.

    Returns:
        MultiAgentDDPG: With the actors' (and GN embedding's) trained weights. A k-NN embedding
        (``control.embedding.graph: knn``) at fewer than ``k + 1`` agents is the full graph.

    Raises:
        RecipeError: The policy's inputs or parameters depend on the number of agents it was
            trained for.
    """
    env = build_env(cfg, num_envs=1, num_agents=num_agents)
    if num_agents is not None and num_agents != cfg.env.num_agents:
        if not cfg.control.share_params:
            raise RecipeError(
                f"the policy has parameters per agent (control.share_params: false) and cannot "
                f"run at {num_agents} agents",
                source="--num-agents",
            )
        if cfg.control.agent_id:
            raise RecipeError(
                f"the policy reads a one-hot id of the agent's index in its group, sized for "
                f"{cfg.env.num_agents} agents (control.agent_id: true), and cannot run at "
                f"{num_agents} agents",
                source="--num-agents",
            )
        trained = group_dims(build_env(cfg, num_envs=1))
        for g, (_, obs, _) in group_dims(env).items():
            if cfg.control.policy_obs == "observation" and obs != trained[g][1]:
                raise RecipeError(
                    f"the policy reads o_i, which has {trained[g][1]} numbers per agent in "
                    f"{cfg.env.task} with {cfg.env.num_agents} agents but {obs} with "
                    f"{num_agents}; train with control.policy_obs=local or entity for a policy "
                    "that runs at any N",
                    source="--num-agents",
                )
        cfg = _graph_at(cfg, env)
    algo = build_algorithm(cfg, env)
    policy = {k: v for k, v in state["algo"].items() if k.startswith(POLICY_PREFIXES)}
    fits = _fitting(algo.state_dict(), policy)
    wrong = [k for k in policy if k not in fits]
    if wrong:
        raise RecipeError(
            f"the checkpoint's policy does not fit this recipe (e.g. {wrong[0]}): another "
            "recipe wrote it; use the checkpoint.pt of the run this recipe.yaml belongs to",
            source="checkpoint",
        )
    algo.load_state_dict(policy, strict=False)
    return algo


def _fitting(own: dict, saved: dict) -> dict:
    """The entries of ``saved`` that ``own`` (a ``state_dict``) has under the same name and
    shape."""
    return {k: v for k, v in saved.items() if k in own and own[k].shape == v.shape}


def _fresh(algo: MultiAgentDDPG) -> set[str]:
    """The ``state_dict`` entries of ``algo`` that a run starts afresh, not learnt weights: the
    exploration schedules (under every name that shares them), the update count, the
    discount."""
    noise = {t.data_ptr() for m in algo.explorations.values() for t in m.state_dict().values()}
    return {
        k
        for k, v in algo.state_dict().items()
        if v.data_ptr() in noise or k == "update_count" or "_value_estimator" in k
    }


def init_weights(algo: MultiAgentDDPG, source: str | Path) -> list[str]:
    """Copy into ``algo`` every tensor of a training run's learner that fits it
    (``control.init_from``): the same name and shape; the rest keep their initial values.

    Args:
        algo (MultiAgentDDPG): The learner, as built.
        source (str | Path): A run folder or a ``checkpoint.pt``.

    Returns:
        list[str]: The names of the learnt tensors left as they were: critics whose shapes
        depend on N (MADDPG's, or any critic on ``o_i``) and parts the source does not have.
        The exploration schedules, the update count and the discount always start afresh.

    Raises:
        RecipeError: No checkpoint there, or a tensor of the policy (actors, GN module) that
            does not fit (another task, network size or policy input): a policy is copied
            whole or not at all.
    """
    path = Path(source)
    path = path / CHECKPOINT_FILE if path.is_dir() else path
    if not path.is_file():
        raise RecipeError(f"no training checkpoint at {path}", source="control.init_from")
    saved = load_checkpoint(path)["algo"]
    own = {k: v for k, v in algo.state_dict().items() if k not in _fresh(algo)}
    fits = _fitting(own, saved)
    misfit = [k for k in own if k.startswith(POLICY_PREFIXES) and k not in fits]
    if misfit:
        raise RecipeError(
            f"the policy's weights do not fit the checkpoint {path} (e.g. {misfit[0]}): it was "
            "trained for another task, network size or policy input",
            source="control.init_from",
        )
    algo.load_state_dict(fits, strict=False)
    kept = [k for k in own if k not in fits]
    log.info("control.init_from: %d tensors from %s, %d kept", len(fits), path, len(kept))
    if kept:
        log.warning("control.init_from: not in or not fitting %s: %s", path, ", ".join(kept[:5]))
    return kept


def run_recipe(run_dir: str | Path):
    """The recipe of the training run in ``run_dir`` as the run trained with it.

    A run of a recipe with a pretraining stage (``control.embedding.pretrain``, e.g.
    ``spread_gn_maddpg_pretrained_state``) keeps ``embedding.checkpoint: null`` in its
    ``recipe.yaml`` and trained with the stage's ``RUN_DIR/pretrain/predictor.pt``: that
    checkpoint is filled in.

    Args:
        run_dir (str | Path): The run folder.

    Returns:
        RecipeConfig: The recipe, its embedding checkpoint resolved.
    """
    run_dir = Path(run_dir)
    cfg = load_recipe(run_dir / RECIPE_FILE, command="train")
    e = cfg.control.embedding
    stage = run_dir / PRETRAIN_DIR / PREDICTOR_FILE
    if e.mode != "joint" and e.checkpoint is None and e.pretrain.recipe and stage.is_file():
        emb = dataclasses.replace(e, checkpoint=str(stage), pretrain=type(e.pretrain)())
        cfg = dataclasses.replace(cfg, control=dataclasses.replace(cfg.control, embedding=emb))
    return cfg


def load_run_learner(run_dir: str | Path, num_agents: int | None = None) -> MultiAgentDDPG:
    """The trained learner of the training run in ``run_dir`` (its ``recipe.yaml`` and
    ``checkpoint.pt``), with the policy's weights.

    Raises:
        RecipeError: ``run_dir`` holds no training run, or the policy does not fit.
    """
    cfg, state = training_run(run_dir)
    return load_learner(cfg, state, num_agents=num_agents)


def training_run(run_dir: str | Path) -> tuple:
    """``(recipe, checkpoint)`` of the training run in ``run_dir``: :func:`run_recipe` and its
    ``checkpoint.pt``.

    Raises:
        RecipeError: ``run_dir`` holds no training run.
    """
    run_dir = Path(run_dir)
    if not (run_dir / RECIPE_FILE).is_file() or not (run_dir / CHECKPOINT_FILE).is_file():
        raise RecipeError(
            f"holds no training run ({RECIPE_FILE} and {CHECKPOINT_FILE})", source=str(run_dir)
        )
    return run_recipe(run_dir), load_checkpoint(run_dir / CHECKPOINT_FILE)
