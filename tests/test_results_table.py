"""The figures the README and the results page quote come from the run data: the headline table
is the one ``benchmarks/results_table.py`` builds from docs/results/data, and the results page's
contents list every section."""

import re
from pathlib import Path

import pytest
from test_docs_links import slug

from commandline import benchmark_module

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def results_table():
    return benchmark_module("results_table")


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


def _fig6_score(row: str) -> float:
    """Fig. 6 (the paper's method): the mean over seeds of ``row``'s evaluation at 150k frames."""
    import csv

    scores = []
    for path in sorted((ROOT / "docs/results/data/fig6_pipeline" / row).glob("seed*/metrics.csv")):
        with path.open() as f:
            scores += [
                float(r["value"])
                for r in csv.DictReader(f)
                if r["metric"] == "eval/normalized_score" and float(r["step"]) == 150_000
            ]
    assert len(scores) == 3, row
    return sum(scores) / len(scores)


def test_the_answers_quote_fig_6_as_its_data_give():
    answers = " ".join((ROOT / "docs" / "results.md").read_text().split("## Contents")[0].split())
    quoted = {"gn_maddpg_lr1e-3": 0.46, "maddpg": 0.49, "gn_action": 0.41, "gn_state": 0.19}
    for row, value in quoted.items():
        assert round(_fig6_score(row), 2) == value, row
    assert "(0.46 against 0.49, intervals overlapping)" in answers
    assert "(0.41 from action prediction, 0.19 from state prediction)" in answers


def test_the_readme_quotes_the_scores_before_the_many_agent_settings_as_their_data_give(
    results_table,
):
    means = [
        sum(r["final/normalized_score"] for r in runs) / len(runs)
        for study in ("n6_algorithms", "n10_algorithms")
        for a in results_table.ALGORITHMS
        if (runs := results_table.cell(study, a))
    ]
    assert len(means) == 6
    span = f"{min(means):.2f}-{max(means):.2f} in mean at 6 and 10 agents"
    assert span in " ".join((ROOT / "README.md").read_text().split())
