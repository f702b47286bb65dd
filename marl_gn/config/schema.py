"""The recipe schema: every setting of every ``marl-gn`` command, typed and documented.

A recipe YAML file maps onto :class:`RecipeConfig`; each section is a dataclass below. The
docstring under each field is the setting's documentation (``docs/recipes.md`` is generated from
it). Values that follow from settings (sizes of networks, numbers of updates) are computed by the
builders and logged; they are never written back here.
"""

from __future__ import annotations

import re
import typing
from dataclasses import dataclass, field
from typing import Any, Literal

from marl_gn.config.control import ControlConfig
from marl_gn.config.fields import setting
from marl_gn.config.predict import PredictConfig

Task = Literal[
    "simple_spread", "simple_speaker_listener", "simple_tag", "simple_adversary", "simple_push"
]
TASKS = typing.get_args(Task)


def _check_device(value: str) -> str | None:
    if not re.fullmatch(r"(cpu|cuda|mps)(:\d+)?", value):
        return f"invalid device {value!r} (allowed: cpu, cuda, cuda:N, mps)"
    return None


MAX_SEED = 2**31 - 1
"""The largest ``seed``: torch's generator reads only the low 32 bits of a seed (0 and 2**32 draw
the same networks), VMAS refuses seeds of 2**32 and above, and the training episodes' seeds
(``2**40 + seed * 2**32 + ...``, :func:`marl_gn.control.training.batch_seed`) stay below 2**64."""

MAX_NAME = 100
"""The longest recipe name: it names a folder (file systems allow 255 bytes per name)."""


def _check_name(value: str) -> str | None:
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", value) or set(value) == {"."}:
        return (
            f"invalid name {value!r} (allowed: letters, digits, '_', '.', '-', not only dots: "
            "it names the run's folder)"
        )
    if len(value) > MAX_NAME:
        return f"a name of {len(value)} characters (allowed: at most {MAX_NAME})"
    return None


@dataclass
class EnvConfig:
    """The environment: a Multi-agent Particle Environment task (``marl_gn.envs.make_env``)."""

    task: Task = "simple_spread"
    """MPE task. ``simple_spread`` is Cooperative Navigation, the paper's control task."""
    num_agents: int | None = setting(None, ge=1)
    """Number of agents (simple_spread: also the number of landmarks); null for the task default."""
    backend: Literal["pettingzoo", "vmas", "torch"] = "torch"
    """Simulator: ``torch`` (mpe2's tasks as a batched torch simulator, step for step mpe2's,
    CPU or CUDA: docs/envs.md), ``pettingzoo`` (mpe2 itself, the reference) or ``vmas``
    (vectorized, its own semantics, optional extra)."""
    num_envs: int = setting(1, ge=1)
    """Number of environments stepped together in one batched TensorDict."""
    max_steps: int = setting(25, ge=1)
    """Episode length in steps (MPE default 25)."""
    task_kwargs: dict[str, Any] = field(default_factory=dict)
    """Extra keyword arguments of the task, passed to the simulator as they are (the torch
    backend's simple_spread also takes ``world_scale``, ``constant_density``, ``credit`` and
    ``coverage``, docs/envs.md)."""


@dataclass
class WandbConfig:
    """Weights & Biases settings, used when ``wandb`` is in ``logger.backends``."""

    mode: Literal["auto", "offline", "online"] = "auto"
    """``auto``: online when credentials and the network are there, else offline (never hangs)."""
    project: str = "marl_gn"
    """W&B project."""
    entity: str | None = None
    """W&B entity (user or team); null for the default of the logged-in user."""
    group: str | None = None
    """Run group in the dashboard; null groups runs by recipe name."""
    tags: list[str] = field(default_factory=list)
    """Tags attached to the run."""


@dataclass
class LoggerConfig:
    """Where metrics go. The run folder's ``metrics.csv`` is always written."""

    backends: list[Literal["wandb", "tensorboard"]] = field(default_factory=list)
    """Loggers besides the CSV file: any of ``wandb``, ``tensorboard``."""
    wandb: WandbConfig = field(default_factory=WandbConfig)
    """Weights & Biases settings."""
    console: bool = True
    """Echo logged metrics to the log file and the terminal."""


@dataclass
class RunConfig:
    """Where a run writes its folder."""

    root: str = "runs"
    """Parent folder of runs; a run goes to ``<root>/<name>/<timestamp>``."""
    dir: str | None = None
    """Exact run folder, instead of ``<root>/<name>/<timestamp>``."""


@dataclass
class RecipeConfig:
    """A whole recipe: what to run and how. Load one with :func:`marl_gn.config.load_recipe`."""

    name: str = setting("recipe", check=_check_name)
    """Name of the recipe, used for the run folder and the W&B group (default: the file's stem)."""
    summary: str = ""
    """One line for ``marl-gn recipes``: what the recipe is for and how long it takes. A recipe's
    own (not inherited through ``extends``)."""
    seed: int = setting(0, ge=0, le=MAX_SEED)
    """Seeds Python, NumPy, torch and the environments; at most 2**31 - 1 (torch reads the low 32
    bits of a seed, and the training episodes' seeds are derived from it)."""
    deterministic: bool = False
    """Use deterministic algorithms in torch (slower; errors on ops that have none)."""
    device: str = setting("cpu", check=_check_device)
    """Torch device for models and, with VMAS, the simulator."""
    threads: int | None = setting(1, ge=1)
    """Torch intra-op CPU threads; null keeps torch's default (one per core). The models are
    small, so one thread is usually fastest and leaves the other cores to the simulators."""
    env: EnvConfig = field(default_factory=EnvConfig)
    """The environment."""
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    """Metric logging."""
    run: RunConfig = field(default_factory=RunConfig)
    """The run folder."""
    control: ControlConfig = field(default_factory=ControlConfig)
    """Training of the control algorithms (``marl-gn train``, ``marl-gn evaluate``)."""
    predict: PredictConfig = field(default_factory=PredictConfig)
    """Prediction tasks (``marl-gn predict``)."""
