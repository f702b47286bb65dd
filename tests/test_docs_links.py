"""Every relative link of README.md and docs/ names a file of the repository, and every
``#anchor`` a heading of the page it points at (GitHub's slugs)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _text(page: Path) -> str:
    return re.sub(r"```.*?```", "", page.read_text(), flags=re.S)  # code blocks hold no links


def links(page: Path) -> list[tuple[str, str]]:
    """``(path, anchor)`` of every ``[text](target)`` that is in the repository (no URL); an
    anchor alone has the path ``""`` (this page)."""
    out = []
    for target in LINK.findall(_text(page)):
        if "://" in target or target.startswith("mailto:"):
            continue
        path, _, anchor = target.partition("#")
        out.append((path, anchor))
    return out


def relative_links(page: Path) -> list[str]:
    """The paths of :func:`links`, without their anchors."""
    return [p for p, _ in links(page) if p]


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, markup and punctuation dropped, spaces to
    hyphens.

    >>> slug("Do the agents learn at 6, 10 and 30 agents?")
    'do-the-agents-learn-at-6-10-and-30-agents'
    >>> slug("`marl-gn plot`")
    'marl-gn-plot'
    """
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip().lower())  # a link's text
    text = re.sub(r"[^\w\- ]", "", text.replace("`", ""))
    return text.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    """The anchors of ``page``'s headings; a repeated heading gets ``-1``, ``-2``... as on
    GitHub."""
    seen: dict[str, int] = {}
    out = set()
    for line in _text(page).splitlines():
        if m := re.match(r"#{1,6} (.+)", line):
            base = slug(m.group(1))
            n = seen.get(base, 0)
            out.add(base if n == 0 else f"{base}-{n}")
            seen[base] = n + 1
    return out


def test_links_are_found():
    assert len(PAGES) > 10
    assert "docs/integrations.md" in relative_links(ROOT / "README.md")
    assert "../examples/gn_critic_vmas.py" in relative_links(ROOT / "docs" / "integrations.md")
    assert "do-the-agents-learn-at-6-10-and-30-agents" in anchors(ROOT / "docs" / "results.md")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page):
    missing = [t for t in relative_links(page) if not (page.parent / t).exists()]
    assert not missing, f"{page.relative_to(ROOT)} links to missing files: {missing}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_anchors_resolve(page):
    broken = []
    for path, anchor in links(page):
        target = page.parent / path if path else page
        md = anchor and target.suffix == ".md" and target.is_file()
        if md and anchor not in anchors(target):
            broken.append(f"{path}#{anchor}")
    assert not broken, f"{page.relative_to(ROOT)} links to missing anchors: {broken}"
