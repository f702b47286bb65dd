"""Every relative link of README.md and docs/ names a file of the repository."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def relative_links(page: Path) -> list[str]:
    """The targets of ``[text](target)`` that are paths in the repository (no URL, no anchor
    alone), without their ``#anchor``."""
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)  # code blocks hold no links
    targets = [t.split("#")[0] for t in LINK.findall(text)]
    return [t for t in targets if t and "://" not in t and not t.startswith("mailto:")]


def test_links_are_found():
    assert len(PAGES) > 10
    assert "docs/integrations.md" in relative_links(ROOT / "README.md")
    assert "../examples/gn_critic_vmas.py" in relative_links(ROOT / "docs" / "integrations.md")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page):
    missing = [t for t in relative_links(page) if not (page.parent / t).exists()]
    assert not missing, f"{page.relative_to(ROOT)} links to missing files: {missing}"
