"""``marl-gn dashboard PROJECT [--entity E] [--report] [--out FILE]``: a W&B dashboard of a project.

Builds the dashboard of the runs that ``marl-gn train`` and ``marl-gn predict`` logged to the W&B
project PROJECT (:mod:`marl_gn.analysis.dashboards`): normalized score and return against frames
(paper Fig. 6), collisions, the training cost against N and the prediction errors against the
horizon (Fig. 7), the runs grouped by job type (the algorithm, or the predictor) then N
(``--group-by``), each group drawn as the mean over its seeds with a band (``--band``). With W&B
credentials (``WANDB_API_KEY``, or ``wandb login``) and a server that answers within 3 s, it saves
the dashboard as a workspace view of the project (and, with ``--report``, as a report too) and
prints its URL; otherwise, or with ``WANDB_MODE=offline``, it writes the dashboard's
specification (its panels and the W&B view of its workspace) to FILE (default
``dashboard.json``) and says so in one line. Needs the ``dashboard`` extra
(``pip install 'marl-gn[dashboard]'``).
"""

from __future__ import annotations

import argparse
import os

NAME = "dashboard"
HELP = "save a W&B workspace (and report) of a project's runs: the paper's figures"
DEFAULT_OUT = "dashboard.json"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from marl_gn.analysis.dashboards import BANDS, DEFAULT_GROUP_BY, RUN_ATTRIBUTES

    parser.add_argument("project", metavar="PROJECT", help="W&B project (logger.wandb.project)")
    parser.add_argument(
        "--entity", default=None, help="W&B entity (default: the logged-in user's default)"
    )
    parser.add_argument("--report", action="store_true", help="also save a report of the panels")
    parser.add_argument(
        "--out",
        metavar="FILE",
        default=None,
        help=f"write the specification here (JSON; offline default: {DEFAULT_OUT})",
    )
    parser.add_argument(
        "--group-by",
        nargs="+",
        metavar="KEY",
        default=list(DEFAULT_GROUP_BY),
        help=f"runs-table grouping: {' or '.join(RUN_ATTRIBUTES)}, or recipe keys "
        f"(default: {' '.join(DEFAULT_GROUP_BY)})",
    )
    parser.add_argument(
        "--band",
        choices=BANDS,
        default=BANDS[0],
        help="band around a group's mean over its runs (default: minmax)",
    )


def offline_reason() -> str | None:
    """Why the dashboard cannot be saved now: ``WANDB_MODE=offline``, no credentials, or a W&B
    server that does not answer within ``REACH_TIMEOUT_S``; None when it can be saved."""
    from marl_gn.runs.wandb_mode import (
        REACH_TIMEOUT_S,
        can_reach,
        has_wandb_credentials,
        wandb_base_url,
    )

    if (mode := os.environ.get("WANDB_MODE")) in ("offline", "dryrun", "disabled"):
        return f"WANDB_MODE={mode}"
    url = wandb_base_url()
    if not has_wandb_credentials(url):
        return f"no W&B credentials for {url}"
    if not can_reach(url):
        return f"{url} does not answer within {REACH_TIMEOUT_S:g} s"
    return None


def _save(spec, report: bool) -> list[str]:
    """Save the workspace (and the report) of ``spec``; their URLs."""
    import requests
    import wandb

    from marl_gn.analysis.dashboards import build_report, build_workspace
    from marl_gn.errors import ResourceError, first_line

    where = f"{spec.entity or '(default entity)'}/{spec.project}"
    try:
        entity = spec.entity or wandb.Api(timeout=20).default_entity
        if not entity:
            raise ResourceError("W&B has no default entity for this API key: pass --entity")
        urls = [build_workspace(spec, entity=entity).save().url]
        if report:
            urls.append(build_report(spec, entity=entity).save().url)
    except (wandb.errors.Error, requests.RequestException, ValueError) as err:
        raise ResourceError(
            f"W&B did not save the dashboard of {where}: {first_line(err)}"
        ) from None
    return urls


def run(args: argparse.Namespace) -> int:
    from marl_gn.analysis.dashboards import build_workspace, dashboard_spec, write_dashboard

    spec = dashboard_spec(args.project, entity=args.entity, group_by=args.group_by, band=args.band)
    build_workspace(spec)  # the extra is there and the panels are valid, before any network
    reason = offline_reason()
    if reason is not None:
        path = write_dashboard(spec, args.out or DEFAULT_OUT, report=args.report)
        panels = sum(len(s.panels) for s in spec.sections)
        print(
            f"W&B offline ({reason}): wrote the dashboard of {args.project} ({panels} panels) "
            f"to {path}; run it again online to save it"
        )
        return 0
    for url in _save(spec, args.report):
        print(url)
    if args.out:
        print(write_dashboard(spec, args.out, report=args.report))
    return 0
