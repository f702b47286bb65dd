"""The figures the README and the results page quote come from the run data: the headline table
is the one ``benchmarks/results_table.py`` builds from docs/results/data, and the results page's
contents list every section."""

import importlib.util
import re
import sys
from pathlib import Path

import pytest
from test_docs_links import slug

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "results_table.py"


@pytest.fixture(scope="module")
def results_table():
    spec = importlib.util.spec_from_file_location("results_table", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("page", ["README.md", "docs/results.md"])
def test_the_quoted_table_is_the_one_the_data_give(results_table, page):
    text = (ROOT / page).read_text()
    assert results_table.replaced(text, results_table.table()) == text, (
        f"{page}: the results table is stale; python benchmarks/results_table.py --write"
    )


def test_the_table_reads_each_seeds_final_evaluation(results_table):
    runs = results_table.cell("n6_local_critic", "gn_maddpg")
    assert len(runs) == 3  # seeds 0-2
    scores = sorted(round(r["final/normalized_score"], 2) for r in runs)
    assert scores == [0.75, 0.76, 0.79]  # the per-seed scores of the results page
    row = next(line for line in results_table.table().splitlines() if line.startswith("| 6 |"))
    assert "0.77 [" in row and row.endswith("| 0.56 | 0.72 |")


def test_the_results_page_lists_every_section_it_holds():
    text = (ROOT / "docs" / "results.md").read_text()
    sections = [
        h for h in re.findall(r"^## (.+)$", text, re.M) if h not in ("The answers", "Contents")
    ]
    contents = text.split("## Contents", 1)[1].split("\n## ", 1)[0]
    listed = re.findall(r"- \[(.+?)\]\(#(.+?)\)", contents)
    assert [name for name, _ in listed] == sections
    assert all(anchor == slug(name) for name, anchor in listed)


def test_the_metrics_page_quotes_the_codes_wandb_reach_timeout():
    from marl_gn.runs.wandb_mode import REACH_TIMEOUT_S

    words = {2.0: "two", 3.0: "three", 5.0: "five"}
    text = " ".join((ROOT / "docs" / "metrics.md").read_text().split())
    assert f"within {words[REACH_TIMEOUT_S]} seconds (`REACH_TIMEOUT_S`)" in text
