"""A trained policy to take away: one file, a TensorDict module, a plain TorchRL rollout.

:func:`export_policy` (``marl-gn export RUN OUT``) writes a training run's policy as one file:
the run's recipe and the policy's weights (actors and GN embedding; no critics, optimizers or
replay buffer). :func:`load_policy` (``marl_gn.load_policy``) reads that file, a run folder or its
``checkpoint.pt`` and returns the deterministic policy as a TensorDict module, at the run's
number of agents or any other its inputs allow (``share_params`` with ``policy_obs: local`` or
``entity``); :func:`policy_env` builds an environment of the run's task to run it in (the task's
own reward, the GN hidden-graph primer where the policy has a GN). Nothing here trains::

    policy = marl_gn.load_policy("runs/quickstart/policy.pt", num_agents=6)
    env = marl_gn.policy_env("runs/quickstart/policy.pt", num_agents=6, num_envs=4)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        rollout = env.rollout(25, policy)  # [4, 25]: every group's observation, action, reward

The file is a ``torch.save`` dictionary (``format: marl_gn.policy/1``), read with
``weights_only=True``: tensors, strings and numbers only, no pickled code.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase

from marl_gn.config import RecipeError, load_recipe, recipe_to_dict
from marl_gn.control.builders import build_env
from marl_gn.control.checkpoint import CHECKPOINT_FILE
from marl_gn.control.evaluation import scored_recipe
from marl_gn.control.policy import POLICY_PREFIXES, load_learner, training_run
from marl_gn.errors import FileFormatError
from marl_gn.runs.run_dir import RECIPE_FILE

POLICY_FORMAT = "marl_gn.policy/1"
"""The ``format`` entry of an exported policy file."""


def export_policy(run: str | Path, out: str | Path) -> Path:
    """Write the trained policy of the training run ``run`` to the file ``out``.

    Args:
        run (str | Path): A training run folder (``recipe.yaml`` and ``checkpoint.pt``).
        out (str | Path): The policy file to write (its folder is created).

    Returns:
        Path: ``out``.

    Raises:
        RecipeError: ``run`` holds no training run, or its GN embedding was loaded from a
            predictor (``embedding.mode: frozen`` or ``finetune``), which the file cannot hold
            (evaluate such a run from its folder: ``load_policy(RUN_DIR)``).
    """
    cfg, state = training_run(Path(run))
    if cfg.control.embedding.mode != "joint":
        raise RecipeError(
            f"the policy's GN embedding is built from a predictor checkpoint "
            f"(control.embedding.mode: {cfg.control.embedding.mode}), which an exported file "
            "does not hold; load it from its run folder instead (marl_gn.load_policy(RUN_DIR))",
            source=str(run),
        )
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    own = dataclasses.replace(  # where the run started from names folders the file does not hold
        cfg.control, init_from=None, curriculum=type(cfg.control.curriculum)()
    )
    cfg = dataclasses.replace(cfg, control=own)
    policy = {k: v for k, v in state["algo"].items() if k.startswith(POLICY_PREFIXES)}
    tmp = out.with_name(out.name + ".tmp")
    torch.save(
        {
            "format": POLICY_FORMAT,
            "recipe": recipe_to_dict(cfg),
            "frames": int(state["counters"]["frames"]),
            "algo": policy,
        },
        tmp,
    )
    tmp.replace(out)
    return out


def load_policy(source: str | Path, num_agents: int | None = None) -> TensorDictModuleBase:
    """The trained deterministic policy of ``source`` as a TensorDict module.

    Args:
        source (str | Path): An exported policy file (:func:`export_policy`), a training run
            folder, or its ``checkpoint.pt``.
        num_agents (int | None): Build it for this many agents instead of the run's.

    Returns:
        TensorDictModuleBase: Reads what the environment of :func:`policy_env` gives (every
        group's observation and node state, and the GN hidden graph where it has a GN) and
        writes every group's ``action``; in eval mode, without gradients' parameters changed.

    Raises:
        RecipeError: ``source`` is none of the three, or the policy cannot run at
            ``num_agents`` (its parameters or inputs depend on N).
        FileFormatError: A file that is not a policy or checkpoint of this version.
    """
    cfg, state = _read(Path(source))
    return load_learner(cfg, state, num_agents).policy.eval()


def policy_env(
    source: str | Path, num_agents: int | None = None, num_envs: int = 1, seed: int = 0
) -> EnvBase:
    """An environment of the task ``source``'s policy was trained on, to run it in.

    The run's task, backend, world and episode length, scored on the task's own reward (its
    training-only options, such as ``credit: difference``, at the task's values: what
    evaluations score), with a zero GN hidden graph at every reset where the policy has a GN.

    Args:
        source (str | Path): As :func:`load_policy`.
        num_agents (int | None): This many agents instead of the run's.
        num_envs (int, default 1): Environments stepped together.
        seed (int, default 0): Seed of the episodes.

    Returns:
        EnvBase: A TorchRL environment.
    """
    cfg, state = _read(Path(source))
    embedding = load_learner(cfg, state, num_agents).embedding  # H as trained (a predictor's)
    hidden = None if embedding is None else embedding.hidden_size
    return build_env(
        scored_recipe(cfg), num_envs=num_envs, num_agents=num_agents, seed=seed, hidden_size=hidden
    )


def _read(source: Path):
    """``(recipe, state)`` of an exported file, a run folder or a run's checkpoint."""
    if source.is_dir():
        return training_run(source)
    if source.name == CHECKPOINT_FILE and (source.parent / RECIPE_FILE).is_file():
        return training_run(source.parent)
    if not source.is_file():
        raise RecipeError(
            "is neither a policy file (marl-gn export) nor a training run folder",
            source=str(source),
        )
    try:
        data = torch.load(source, map_location="cpu", weights_only=True)
    except Exception as err:  # any unreadable file is a format problem
        raise FileFormatError(source, f"is not a policy file ({type(err).__name__})") from None
    if not isinstance(data, dict) or data.get("format") != POLICY_FORMAT:
        raise FileFormatError(source, f"is not a policy file of format {POLICY_FORMAT}")
    return load_recipe(data["recipe"], command="train"), data
