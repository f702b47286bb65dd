"""Prediction checkpoints: the whole state of a ``marl-gn predict`` run, which ``--resume`` reads.

``RUN_DIR/predict_checkpoint.pt`` holds plain containers of tensors and numbers only::

    {"format": "marl_gn.predict/1", "model": state_dict, "optimizer": state_dict,
     "counters": {"iteration", "refreshes", "logged_at", "running_loss", "elapsed_s"},
     "rng": {"torch", "numpy", "python"}, "sampler": the window sampler's generator state,
     "env": the training simulator's own random state (:func:`env_random_state`),
     "data": the trajectories trained on now, "eval_data": the held-out ones,
     "scale": [4], "wandb_id": str | None}

It is written with :func:`marl_gn.io.atomic_save` (temporary file, fsync, rename), so a kill at
any moment leaves the previous checkpoint or the new one, never a torn file, and read with
``torch.load(weights_only=True)``. Beside it, ``predictor.pt`` is the model alone, which the
control layer loads as its GN embedding.

Example:
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     state = {"counters": {"iteration": 7}}
    ...     path = save_prediction_checkpoint(Path(d) / CHECKPOINT_FILE, state)
    ...     load_prediction_checkpoint(path)["counters"]
    {'iteration': 7}
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from marl_gn.config import RecipeConfig, RecipeError
from marl_gn.config.checks import PREDICT_RESUMABLE, check_resume
from marl_gn.errors import first_line, os_error
from marl_gn.io import atomic_save, load_torch_file
from marl_gn.runs.metrics import read_metrics
from marl_gn.runs.run_dir import METRICS_FILE
from marl_gn.runs.seeding import (
    random_states,
    unpack_random_states,
)

FORMAT = "marl_gn.predict/1"
CHECKPOINT_FILE = "predict_checkpoint.pt"
"""The file a prediction run resumes from, in its run folder (``predictor.pt`` is the model)."""


def save_prediction_checkpoint(path: str | Path, state: dict[str, Any]) -> Path:
    """Write ``state`` (plus the format tag) atomically to ``path``.

    Raises:
        ResourceError: The disk filled up (or another problem of the machine, as a one-line
            :class:`~marl_gn.errors.MarlGnError`); the previous checkpoint is left whole.
    """
    path = Path(path)
    try:
        return atomic_save({"format": FORMAT, **state}, path)
    except OSError as err:
        error = os_error(err, f"writing {path}", hint=_then(path))
        if error is None:
            raise
        raise error from None


def _then(path: Path) -> str:
    """What to do once space is freed, with or without an earlier checkpoint."""
    if path.is_file():
        return (
            "the last checkpoint is kept: free space, then continue with "
            f"`marl-gn predict --resume {path.parent}`"
        )
    return "no checkpoint was written yet: free space, then start the run again"


def load_prediction_checkpoint(path: str | Path, *, mmap: bool = False) -> dict[str, Any]:
    """Read a prediction checkpoint with ``torch.load(weights_only=True)``.

    Args:
        path (str | Path): The file (``RUN_DIR/predict_checkpoint.pt``).
        mmap (bool, default False): Map the file (read the counters without the data).

    Raises:
        MissingFileError: No checkpoint at ``path``.
        FileFormatError: The file is empty, truncated or not a prediction checkpoint.
    """
    return load_torch_file(path, what="a marl_gn prediction checkpoint", format=FORMAT, mmap=mmap)


def check_prediction_resume(
    before: RecipeConfig, after: RecipeConfig
) -> list[tuple[str, Any, Any]]:
    """The changes of a resumed prediction run's recipe, refusing those it cannot honour.

    Returns:
        The allowed changes (:data:`~marl_gn.config.checks.PREDICT_RESUMABLE`), to apply and
        record.

    Raises:
        RecipeError: Listing every change that would alter the model, the task or the data.

    Example:
        >>> from marl_gn.config import load_recipe
        >>> saved = load_recipe("predict_state_gn")
        >>> longer = load_recipe("predict_state_gn", ["predict.iterations=9000"])
        >>> check_prediction_resume(saved, longer)
        [('predict.iterations', 3000, 9000)]
        >>> faster = load_recipe("predict_state_gn", ["predict.lr=0.1"])
        >>> check_prediction_resume(saved, faster)
        Traceback (most recent call last):
        ...
        marl_gn.config.errors.RecipeError: --resume: a resumed run cannot change predict.lr \
(0.001 -> 0.1): the checkpoint holds a model, task and data made with the saved values; start a \
new run for these
    """
    return check_resume(before, after, PREDICT_RESUMABLE)


FINISHED_METRIC = "time/total_s"
"""Logged once, in the last row a run writes (at ``predict.iterations``, after its final
evaluation and outputs): a run whose ``metrics.csv`` has it at the checkpoint's iteration is
finished."""


def is_finished(run_dir: str | Path, iteration: int) -> bool:
    """Whether the prediction run in ``run_dir`` ended at ``iteration`` (the final evaluation,
    the outputs and its last metrics row written)."""
    path = Path(run_dir) / METRICS_FILE
    logged = read_metrics(path).get(FINISHED_METRIC, []) if path.is_file() else []
    return any(step == iteration for step, _ in logged)


def check_iterations_left(cfg: RecipeConfig, run_dir: str | Path, iteration: int) -> None:
    """Refuse a resume with nothing to do: a ``predict.iterations`` below the ``iteration`` of
    the run's checkpoint (it cannot be untrained), or as many with the run finished. A run
    stopped at its last iteration or in its final evaluation resumes to run the rest.

    Raises:
        RecipeError: Saying how many iterations a resume takes.
    """
    total = cfg.predict.iterations
    if total < iteration:
        raise RecipeError(
            f"{total} is below the {iteration} iterations {run_dir} has trained; give "
            f"predict.iterations={iteration} to finish it as it is, or more to train it longer",
            source="--resume",
            key="predict.iterations",
        )
    if total == iteration and is_finished(run_dir, iteration):
        raise RecipeError(
            f"{run_dir} is finished ({iteration} of predict.iterations {total}, its final "
            f"evaluation done); to train it longer: marl-gn predict --resume {run_dir} "
            f"predict.iterations={2 * iteration} (or any number above {iteration})",
            source="--resume",
        )


def env_random_state(env) -> dict[str, Any]:
    """What the next resets of a :func:`marl_gn.envs.make_env` simulator will draw.

    Each backend keeps its random state its own way, and ``marl_gn.envs`` offers no accessor
    for it, so this reads their attributes (``tests/prediction/test_checkpoint.py`` fails by
    backend when one changes): the torch backend's counter-based streams (a key and a reset
    count per environment), each mpe2 sub-environment's NumPy generator and the seed its next
    reset takes, and the torch, NumPy and Python states that VMAS swaps in around each call and
    the seed of its next reset.

    Raises:
        ValueError: An environment of another backend.
    """
    if env.backend == "torch":
        return {"key": env._random._key.clone(), "count": env._random._count.clone()}
    if env.backend == "pettingzoo":
        return {
            "generators": [raw.np_random.bit_generator.state for raw in env.sim_envs],
            "seeds": list(env._seeds),
        }
    if env.backend == "vmas":
        return {"states": random_states(*env._random_state), "seed": env._seed}
    raise ValueError(f"no random state known for the {env.backend!r} backend")


def set_env_random_state(env, state: dict[str, Any]) -> None:
    """Restore what :func:`env_random_state` returned into an environment built the same way."""
    if env.backend == "torch":
        env._random._key = state["key"].to(env._random.device)
        env._random._count = state["count"].to(env._random.device)
    elif env.backend == "pettingzoo":
        if len(state["generators"]) != len(env.sim_envs):
            raise ValueError(f"{len(state['generators'])} sub-environments saved")
        for raw, generator in zip(env.sim_envs, state["generators"], strict=True):
            raw.np_random.bit_generator.state = generator
        env._seeds = list(state["seeds"])
    elif env.backend == "vmas":
        env._random_state = list(unpack_random_states(state["states"]))
        env._seed = state["seed"]
    else:
        raise ValueError(f"no random state known for the {env.backend!r} backend")


def describe_load_error(err: BaseException) -> str:
    """The first line of why a checkpoint's contents do not fit the objects of the recipe."""
    if isinstance(err, KeyError):
        return f"no entry {err.args[0]!r}" if err.args else "a missing entry"
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    if len(lines) > 1 and lines[0].startswith("Error(s) in loading state_dict"):
        return lines[1].rstrip(".")  # the first mismatch that load_state_dict names
    return first_line(err) or type(err).__name__
