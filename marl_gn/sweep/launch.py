"""The Hydra side of a sweep: its command line, its config, the launch and the job function.

:func:`marl_gn.sweep.run.run_sweep` calls :func:`launch`, which runs Hydra's public
``hydra.main`` in multirun mode with the plan's launcher; Hydra calls :func:`sweep_job` once per
point and seed, in this process (``basic``) or in the launcher's workers.
"""

from __future__ import annotations

import logging
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import yaml

from marl_gn.config.yaml_files import read_yaml
from marl_gn.interrupts import deferred_interrupts, interrupt_on_signals
from marl_gn.runs.run_dir import LOG_FILE, remove_unstarted_run, setup_logging
from marl_gn.sweep.job import EXIT_INTERRUPTED, run_job
from marl_gn.sweep.plan import JOB_FILE, PARALLELISM, SWEEP_FILE, SweepPlan

_CONFIG_NAME = "marl_gn_sweep"  # the primary config's name in Hydra's ConfigStore

log = logging.getLogger("marl_gn")


def hydra_overrides(plan: SweepPlan) -> list[str]:
    """The command line Hydra's multirun gets: launcher, logging, then the sweeps and seeds."""
    out = [
        f"hydra/launcher={plan.launcher}",
        "hydra/job_logging=none",  # the run folders' log.txt is marl_gn's own
        "hydra/hydra_logging=none",
    ]
    if plan.jobs is not None:
        out.append(f"hydra.launcher.{PARALLELISM[plan.launcher]}={plan.jobs}")
    out += plan.hydra
    out += [f"{k}={','.join(v)}" for k, v in plan.grid.items()]
    return [*out, f"seed={','.join(map(str, plan.seeds))}"]


def _hydra_config(plan: SweepPlan, sweep_dir: Path) -> dict[str, Any]:
    """The primary config: Hydra's folders, then a placeholder for every swept key."""
    subdir = "${hydra.job.override_dirname}/seed${seed}" if plan.grid else "seed${seed}"
    config: dict[str, Any] = {
        "hydra": {
            "sweep": {"dir": str(sweep_dir), "subdir": subdir},
            "job": {"chdir": False, "config": {"override_dirname": {"exclude_keys": ["seed"]}}},
            "output_subdir": None,  # no .hydra/ folder in every run folder
        },
        "seed": None,
    }
    for key in plan.grid:
        *parents, last = key.split(".")
        node = config
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = None
    return config


def launch(plan: SweepPlan, sweep_dir: Path) -> None:
    """Hand every job of ``plan`` to its Hydra launcher (``hydra.main`` in multirun mode)."""
    import hydra
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name=_CONFIG_NAME, node=_hydra_config(plan, sweep_dir))
    app = hydra.main(version_base="1.3", config_path=None, config_name=_CONFIG_NAME)(sweep_job)
    # hydra.main is Hydra's public entry point and reads its command line from sys.argv.
    argv = sys.argv
    sys.argv = [argv[0] if argv else "marl-gn", "--multirun", *hydra_overrides(plan)]
    try:
        app()
    except SystemExit as err:
        if err.code:
            raise RuntimeError(f"Hydra could not launch the sweep (exit code {err.code})") from None
    finally:
        sys.argv = argv


def sweep_job(cfg: Any) -> str:
    """Hydra's task function: run the recipe's command for one point and seed.

    The run folder is Hydra's job output folder; the point is the job's Hydra overrides. Every
    exception is caught and recorded in the run folder's ``job.yaml`` (and the traceback in its
    ``log.txt``), so one failed run never stops the others.

    SIGINT and SIGTERM interrupt the job as they do ``marl-gn train`` (in a launcher's worker
    too): a job with no result yet leaves no folder (the summary counts it missing), a later one
    its run folder with ``status: interrupted``, which ``marl-gn train --resume`` continues.

    Returns:
        str: ``"done"`` or ``"failed"``.

    Raises:
        KeyboardInterrupt: The command was interrupted (Ctrl-C): the sweep stops.
    """
    from hydra.core.hydra_config import HydraConfig

    hc = HydraConfig.get()
    run_dir, sweep_dir = Path(hc.runtime.output_dir), Path(hc.sweep.dir)
    plan_data = read_yaml(sweep_dir / SWEEP_FILE)
    plan = SweepPlan.from_dict(plan_data)
    seed = int(cfg.seed)
    point = [o for o in hc.overrides.task if o.partition("=")[0] != "seed"]
    tag = f"[{hc.job.num + 1}/{plan.num_jobs}] {' '.join([*point, f'seed={seed}'])}"
    show = plan_data.get("progress", True)
    job = {"status": "running", "command": plan.command, "point": point, "seed": seed}
    with interrupt_on_signals():
        try:
            setup_logging(run_dir / LOG_FILE)
            _write_job(run_dir, job)
            if show:
                print(f"sweep {tag}: {run_dir}", flush=True)
            start = time.perf_counter()
            if run_job(plan, [*point, f"seed={seed}"], run_dir) == EXIT_INTERRUPTED:
                raise KeyboardInterrupt
        except KeyboardInterrupt:
            with deferred_interrupts():
                if not remove_unstarted_run(run_dir, _made_by_hydra(run_dir, sweep_dir)):
                    _write_job(run_dir, {**job, "status": "interrupted"})
            raise
        except Exception as err:
            message = f"{type(err).__name__}: {err}".strip().splitlines()[0]
            log.error("sweep job failed: %s (traceback in %s)", message, run_dir / LOG_FILE)
            with (run_dir / LOG_FILE).open("a") as f:  # the traceback in the run's log only
                f.write(traceback.format_exc())
            _write_job(run_dir, {**job, "status": "failed", "error": message})
            if show:
                print(f"sweep {tag}: FAILED ({message})", flush=True)
            return "failed"
        seconds = round(time.perf_counter() - start, 1)
        _write_job(run_dir, {**job, "status": "done", "seconds": seconds})
        if show:
            print(f"sweep {tag}: done in {seconds} s", flush=True)
        return "done"


def _made_by_hydra(run_dir: Path, sweep_dir: Path) -> Path:
    """The outermost folder of ``run_dir`` below the sweep folder (``<point>`` or the seed's)."""
    try:
        return sweep_dir / run_dir.relative_to(sweep_dir).parts[0]
    except (ValueError, IndexError):
        return run_dir


def _write_job(run_dir: Path, job: dict[str, Any]) -> None:
    tmp = run_dir / (JOB_FILE + ".tmp")
    tmp.write_text(yaml.safe_dump(job, sort_keys=False))
    tmp.replace(run_dir / JOB_FILE)
