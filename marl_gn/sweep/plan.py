"""Sweeps: one recipe over a grid of overrides times seeds, run through Hydra's multirun launchers.

A sweep is planned, validated, launched, then summarized:

1. :func:`plan_sweep` reads the grid in Hydra's override grammar (``control.actor_lr=0.01,0.001``,
   ``range(2,5)``, ``choice(a,b)``; an override without a sweep is a fixed setting of every run)
   and the seeds (:func:`parse_seeds`), and loads and checks the recipe of every point and seed,
   so that a bad key or value fails at once with the :class:`~marl_gn.config.RecipeError` of
   ``marl-gn train`` or ``marl-gn predict``, before any job runs.
2. :func:`marl_gn.sweep.run.run_sweep` writes ``sweep.yaml`` and hands the jobs to a Hydra
   launcher: ``basic`` (one after the other, in this process), ``joblib`` (parallel processes),
   ``submitit_local`` or ``submitit_slurm`` (a SLURM cluster). Each job,
   :func:`marl_gn.sweep.launch.sweep_job`, runs the recipe's command
   (``train`` or ``predict``, :func:`marl_gn.sweep.job.run_job`) in its process into its own run
   folder. Hydra's logging is off, its
   files stay inside the sweep folder, and the working directory does not change.
3. :func:`marl_gn.sweep.summary.summarize_sweep` aggregates the runs' final metrics per
   grid point into ``summary.csv`` and ``summary.md``: the mean and 95% bootstrap interval over
   seeds (:func:`marl_gn.analysis.stats.bootstrap_ci`) of the last logged value of each ``eval/*``
   metric (train runs) or ``predict/*`` metric (predict runs).

The sweep folder::

    SWEEP_DIR/                        default runs/sweeps/<recipe name>/<YYYYmmdd-HHMMSS>
      sweep.yaml                      the plan: recipe, command, seeds, grid, overrides, launcher
      multirun.yaml                   Hydra's record of the multirun
      <point>/seed<S>/                one run folder per point and seed: recipe.yaml,
                                      metrics.csv, log.txt, what the command writes, plus
                                      job.yaml (status: running, done, failed, interrupted)
                                      and stdout.txt (what the command printed)
      summary.csv, summary.md

``<point>`` is Hydra's ``override_dirname``: the point's overrides sorted and joined by commas
(``control.actor_lr=0.001,env.num_agents=6``); with seeds alone the run folders are
``SWEEP_DIR/seed<S>``. A job that fails is marked ``failed`` in its ``job.yaml`` and the others go
on; the summary counts the seeds done per point and names the run folders that are not.
"""

from __future__ import annotations

import importlib.util
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime
from itertools import product
from pathlib import Path
from typing import Any

from marl_gn.config import RecipeError, load_recipe, recipe_command, resolve_recipe_path
from marl_gn.runs.run_dir import timestamped_dir

LAUNCHERS = ("basic", "joblib", "submitit_local", "submitit_slurm")
"""Hydra launchers a sweep can use (``hydra/launcher=<name>``)."""
SWEEP_FILE = "sweep.yaml"
"""The plan in the sweep folder (:meth:`SweepPlan.to_dict`)."""
JOB_FILE = "job.yaml"
"""In each run folder: the job's ``status``, ``command``, ``point``, ``seed`` (and ``error``)."""

_PLUGINS = {
    "joblib": ("hydra_plugins.hydra_joblib_launcher", "hydra-joblib-launcher"),
    "submitit_local": ("hydra_plugins.hydra_submitit_launcher", "hydra-submitit-launcher"),
    "submitit_slurm": ("hydra_plugins.hydra_submitit_launcher", "hydra-submitit-launcher"),
}
PARALLELISM = {"joblib": "n_jobs", "submitit_slurm": "array_parallelism"}
"""The Hydra launcher setting that ``--jobs`` sets, by launcher."""
_RESERVED = {"seed": "use --seeds", "run.dir": "the sweep sets each run's folder"}

log = logging.getLogger("marl_gn")


def parse_seeds(text: str) -> tuple[int, ...]:
    """Seeds from ``"0-4"`` (inclusive), ``"0,2,5"``, ``"3"`` or a mix (``"0-2,7"``).

    Raises:
        RecipeError: A part that is not a seed or a range ``a-b`` with ``a <= b``, or a seed twice.

    Example:
        >>> parse_seeds("0-4"), parse_seeds("0,2,5"), parse_seeds("3"), parse_seeds("0-1,7")
        ((0, 1, 2, 3, 4), (0, 2, 5), (3,), (0, 1, 7))
    """
    seeds: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.strip().partition("-")
        if not lo.isdigit() or (sep and not hi.isdigit()) or (sep and int(hi) < int(lo)):
            raise RecipeError(
                f"expected seeds like 0-4, 0,2,5 or 3, got {part.strip()!r}", source="--seeds"
            )
        seeds += range(int(lo), int(hi if sep else lo) + 1)
    if len(set(seeds)) != len(seeds):
        raise RecipeError(f"a seed is given twice in {text!r}", source="--seeds")
    return tuple(seeds)


def parse_grid(overrides: Sequence[str]) -> tuple[dict[str, tuple[str, ...]], tuple[str, ...]]:
    """Split overrides into the grid (sweeps, ``key=v1,v2``) and fixed settings (``key=v``).

    Sweeps are read with Hydra's override grammar; the values come back as Hydra writes them
    into each job's overrides (``1e-3`` becomes ``0.001``). Fixed overrides are kept as given.

    Returns:
        ``({key: values}, fixed)``, keys in the order given.

    Raises:
        RecipeError: An override Hydra cannot read, a continuous sweep (``interval``), a key given
            twice, ``+``/``~``/``@`` forms, ``hydra.*`` keys, or a key the sweep sets itself.

    Example:
        >>> parse_grid(["control.actor_lr=1e-3,1e-2", "env.num_envs=2",
        ...             "env.num_agents=range(3,5)"])
        ({'control.actor_lr': ('0.001', '0.01'), 'env.num_agents': ('3', '4')}, ('env.num_envs=2',))
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import OverrideType

    parser = OverridesParser.create()
    grid: dict[str, tuple[str, ...]] = {}
    fixed: list[str] = []
    seen: set[str] = set()
    for text in overrides:
        source = f"override {text!r}"
        try:
            override = parser.parse_override(text)
        except Exception as err:  # Hydra raises several types; its first line says what
            problem = str(err).strip().splitlines()[0] if str(err).strip() else "invalid"
            raise RecipeError(f"not a Hydra override: {problem}", source=source) from None
        key = override.key_or_group
        if override.type != OverrideType.CHANGE or override.package is not None:
            raise RecipeError("expected key=value (no +, ~ or @ forms)", source=source)
        if key == "hydra" or key.startswith(("hydra.", "hydra/")):
            raise RecipeError("Hydra settings go in --hydra", source=source, key=key)
        if key in _RESERVED:
            raise RecipeError(f"is set by the sweep ({_RESERVED[key]})", source=source, key=key)
        if key in seen:
            raise RecipeError("is given twice", source=source, key=key)
        seen.add(key)
        if not override.is_sweep_override():
            fixed.append(text)
        elif not override.is_discrete_sweep():
            raise RecipeError("only lists of values, range() and choice() sweep", source=source)
        else:
            values = tuple(override.sweep_string_iterator())
            if not values:
                raise RecipeError("sweeps no value: the grid would have no point", source=source)
            for value in values:  # each point's overrides name its run folder
                if "/" in value or "\\" in value or value in (".", "..") or "\0" in value:
                    raise RecipeError(
                        f"the value {value!r} would make a run folder outside the sweep's "
                        "(no '/', '\\', '.' or '..' in swept values)",
                        source=source,
                        key=key,
                    )
            grid[key] = values
    for a in grid:
        for b in grid:
            if b.startswith(a + "."):
                raise RecipeError(f"overlaps the swept key {a!r}", key=b)
    return grid, tuple(fixed)


def point_dirname(point: Sequence[str], seed: int) -> str:
    """The run folder of a point and seed inside the sweep folder (Hydra's ``override_dirname``).

    Example:
        >>> point_dirname(["env.num_agents=6", "control.actor_lr=0.01"], 2)
        'control.actor_lr=0.01,env.num_agents=6/seed2'
        >>> point_dirname([], 0)
        'seed0'
    """
    name = ",".join(sorted(point))
    return f"{name}/seed{seed}" if name else f"seed{seed}"


@dataclass(frozen=True)
class SweepPlan:
    """What a sweep runs; written to and read from ``sweep.yaml``.

    Args:
        recipe (str): The recipe as given (name or file).
        recipe_path (str): Its resolved YAML file.
        command (str): ``train`` or ``predict``.
        seeds (tuple of int): Seeds of every point.
        grid (dict): ``{key: values}``, values as override text, in sweep order.
        overrides (tuple of str): Fixed overrides of every run.
        launcher (str, default "basic"): One of :data:`LAUNCHERS`.
        jobs (int, optional): Jobs at once (joblib ``n_jobs``, SLURM ``array_parallelism``).
        hydra (tuple of str): Extra Hydra overrides (``hydra.launcher.partition=dev``).
    """

    recipe: str
    recipe_path: str
    command: str
    seeds: tuple[int, ...]
    grid: dict[str, tuple[str, ...]] = field(default_factory=dict)
    overrides: tuple[str, ...] = ()
    launcher: str = "basic"
    jobs: int | None = None
    hydra: tuple[str, ...] = ()

    @property
    def points(self) -> list[tuple[str, ...]]:
        """Every grid point as its overrides (``("control.actor_lr=0.01",)``), in launch order."""
        keys = list(self.grid)
        return [
            tuple(f"{k}={v}" for k, v in zip(keys, values, strict=True))
            for values in product(*self.grid.values())
        ]

    @property
    def num_jobs(self) -> int:
        """Runs in the sweep: points times seeds."""
        return len(self.points) * len(self.seeds)

    def to_dict(self) -> dict[str, Any]:
        """Plain data for ``sweep.yaml``."""
        return {
            "recipe": self.recipe,
            "recipe_path": self.recipe_path,
            "command": self.command,
            "seeds": list(self.seeds),
            "grid": {k: list(v) for k, v in self.grid.items()},
            "overrides": list(self.overrides),
            "launcher": self.launcher,
            "jobs": self.jobs,
            "hydra": list(self.hydra),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SweepPlan:
        """The plan of a ``sweep.yaml`` (other keys there, such as ``created``, are ignored)."""
        return cls(
            **{
                **{k: v for k, v in data.items() if k in cls.__dataclass_fields__},
                "seeds": tuple(data["seeds"]),
                "grid": {k: tuple(str(x) for x in v) for k, v in data.get("grid", {}).items()},
                "overrides": tuple(data.get("overrides", ())),
                "hydra": tuple(data.get("hydra", ())),
            }
        )


def plan_sweep(
    recipe: str | Path,
    overrides: Sequence[str] = (),
    *,
    seeds: str | Sequence[int] | None = None,
    launcher: str = "basic",
    jobs: int | None = None,
    hydra: Sequence[str] = (),
) -> SweepPlan:
    """Read and validate a sweep: the recipe of every point and seed loads and passes the checks
    of its command (``check_control`` or the prediction checks).

    Args:
        recipe (str or Path): A recipe file or name.
        overrides (sequence of str): Grid sweeps ``key=v1,v2`` and fixed ``key=v`` overrides.
        seeds (str or sequence of int, optional): ``"0-4"``, ``"0,2,5"``...; default the recipe's.
        launcher (str, default "basic"): One of :data:`LAUNCHERS`.
        jobs (int, optional): Jobs at once, for ``joblib`` and ``submitit_slurm``.
        hydra (sequence of str): Extra Hydra overrides, passed as they are.

    Raises:
        RecipeError: The first bad setting, naming the point and the key.
    """
    if launcher not in LAUNCHERS:
        allowed = ", ".join(LAUNCHERS)
        raise RecipeError(
            f"invalid launcher {launcher!r} (allowed: {allowed})", source="--launcher"
        )
    if launcher in _PLUGINS and importlib.util.find_spec(_PLUGINS[launcher][0]) is None:
        package = _PLUGINS[launcher][1]
        raise RecipeError(
            f"launcher {launcher!r} needs {package}: pip install 'marl-gn[sweep]'",
            source="--launcher",
        )
    if jobs is not None and (launcher not in PARALLELISM or jobs < 1):
        raise RecipeError(
            "must be >= 1 and needs --launcher joblib or submitit_slurm", key="--jobs"
        )
    for text in hydra:
        if not text.lstrip("+~").startswith(("hydra.", "hydra/")):
            raise RecipeError("expected a Hydra setting hydra.KEY=VALUE", source=f"--hydra {text}")
    grid, fixed = parse_grid(overrides)
    path = resolve_recipe_path(recipe)
    command = recipe_command(load_recipe(path))
    base = load_recipe(path, fixed)  # its seed; each point is checked whole below
    seed_list = parse_seeds(seeds) if isinstance(seeds, str) else tuple(seeds or (base.seed,))
    plan = SweepPlan(
        recipe=str(recipe),
        recipe_path=str(path.resolve()),
        command=command,
        seeds=seed_list,
        grid=grid,
        overrides=fixed,
        launcher=launcher,
        jobs=jobs,
        hydra=tuple(hydra),
    )
    for point in plan.points:
        try:  # loading checks every setting and their relations, for the plan's command
            for seed in plan.seeds:
                load_recipe(path, [*fixed, *point, f"seed={seed}"], command=plan.command)
        except RecipeError as err:
            where = " ".join(point) or "the recipe"
            raise RecipeError(err.message, source=f"sweep point {where}", key=err.key) from None
    return plan


def default_sweep_dir(plan: SweepPlan, now: datetime | None = None) -> Path:
    """``<run.root>/sweeps/<recipe name>/<YYYYmmdd-HHMMSS>``, with a ``-1``... suffix if taken."""
    config = load_recipe(plan.recipe_path, plan.overrides)
    return timestamped_dir(Path(config.run.root) / "sweeps" / config.name, now)
