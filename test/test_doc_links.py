"""The README and ``docs/`` hold together (issue 28, a front door).

Every relative link in ``README.md`` and ``docs/*.md`` leads to a file of the repository,
and an anchor to a heading of that file (GitHub's heading ids); every page of ``docs/``
is reached from the README; no page needs a path outside the repository (the project's
interchange formats are described in ``docs/formats.md``, not borrowed from beside the
clone).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest
from markdown_it import MarkdownIt
from markdown_it.token import Token

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _tokens(page: Path) -> list[Token]:
    return MarkdownIt("commonmark", {"html": True}).enable("table").parse(page.read_text())


def _inline(tokens: list[Token]) -> Iterator[Token]:
    for token in tokens:
        if token.type == "inline":
            yield from token.children or []


def links(page: Path) -> list[str]:
    """Every link and image target of ``page``, as written."""
    found = []
    for child in _inline(_tokens(page)):
        if child.type == "link_open":
            found.append(str(child.attrs["href"]))
        elif child.type == "image":
            found.append(str(child.attrs["src"]))
    return found


def heading_ids(page: Path) -> set[str]:
    """The ids GitHub gives the headings of ``page`` (lower case, punctuation dropped,
    spaces made hyphens, repeats numbered)."""
    tokens = _tokens(page)
    ids: set[str] = set()
    for i, token in enumerate(tokens):
        if token.type != "heading_open":
            continue
        text = "".join(c.content for c in tokens[i + 1].children or [] if c.content)
        slug = re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")
        unique, n = slug, 0
        while unique in ids:
            n += 1
            unique = f"{slug}-{n}"
        ids.add(unique)
    return ids


def relative_links() -> list[tuple[Path, str]]:
    return [
        (page, href)
        for page in PAGES
        for href in links(page)
        if not urlsplit(href).scheme and not href.startswith("//")
    ]


def test_the_pages_have_relative_links_to_check() -> None:
    assert len(PAGES) >= 9, PAGES
    assert len(relative_links()) > 50


@pytest.mark.parametrize(
    ("page", "href"), relative_links(), ids=lambda x: x.name if isinstance(x, Path) else x
)
def test_every_relative_link_leads_to_a_file_and_heading_that_exist(page: Path, href: str) -> None:
    parts = urlsplit(href)
    target = (page.parent / unquote(parts.path)).resolve() if parts.path else page
    assert target.is_relative_to(ROOT), f"{page.name}: {href} leaves the repository"
    assert target.exists(), f"{page.name}: {href}: no such file"
    if parts.fragment:
        assert target.suffix == ".md", f"{page.name}: {href}: an anchor into a non-page"
        ids = heading_ids(target)
        assert parts.fragment in ids, f"{page.name}: {href}: no such heading in {target.name}"


def test_every_docs_page_is_reached_from_the_readme() -> None:
    readme = ROOT / "README.md"
    linked = {(ROOT / urlsplit(h).path).resolve() for h in links(readme) if h.startswith("docs/")}
    assert set(PAGES[1:]) <= linked, sorted(p.name for p in set(PAGES[1:]) - linked)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_no_page_needs_a_path_outside_the_repository(page: Path) -> None:
    text = page.read_text()
    assert "../shared" not in text and "CONTRACT.md" not in text, page.name
    for token in _tokens(page):
        if token.type in ("fence", "code_block"):
            assert "../" not in token.content, f"{page.name}: {token.content}"
