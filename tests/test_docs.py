"""The README stays short, the docs pages it points to exist, and every link between them
(file and #anchor) resolves. That the configuration page is current:
tests/pipeline/test_config_doc.py."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]
#: The pages issue 24 asks for (uncertainty.md predates it).
REQUIRED = (
    "service",
    "formats",
    "configuration",
    "models",
    "benchmarks",
    "accuracy",
    "architecture",
    "uncertainty",
)
MAX_README_LINES = 250
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)")


def anchors(page: Path) -> set[str]:
    """GitHub's heading anchors: lower case, markup and punctuation but - and _ dropped,
    spaces as -, a repeated heading numbered."""
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.DOTALL)
    seen: dict[str, int] = {}
    out = set()
    for title in re.findall(r"^#{1,6} (.+?)\s*$", text, flags=re.MULTILINE):
        slug = re.sub(r"[^\w\- ]", "", title.lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def links(page: Path) -> list[tuple[int, str]]:
    text = re.sub(
        r"```.*?```", lambda m: "\n" * m.group(0).count("\n"), page.read_text(), flags=re.DOTALL
    )
    return [
        (text[: m.start()].count("\n") + 1, m.group(1))
        for m in LINK.finditer(text)
        if not re.match(r"[a-z]+:", m.group(1))  # http:, https:, mailto:
    ]


def broken(page: Path, root: Path = ROOT) -> list[str]:
    found = []
    for line, target in links(page):
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        where = f"{page.relative_to(root)}:{line}: {target}"
        if not dest.exists():
            found.append(f"{where}: no file {dest.relative_to(root)}")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            found.append(f"{where}: {dest.name} has no heading #{anchor}")
    return found


def test_the_readme_is_a_few_screens() -> None:
    lines = (ROOT / "README.md").read_text().count("\n")
    assert lines < MAX_README_LINES, f"README.md has {lines} lines; move detail into docs/"


@pytest.mark.parametrize("name", REQUIRED)
def test_each_docs_page_exists_and_the_readme_links_it(name: str) -> None:
    assert (DOCS / f"{name}.md").is_file(), f"docs/{name}.md is missing"
    assert f"(docs/{name}.md)" in (ROOT / "README.md").read_text(), f"README links no {name}.md"


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_every_link_resolves(page: Path) -> None:
    assert broken(page) == []


def test_the_docs_pages_mentioned_in_code_exist() -> None:
    """Error messages and docstrings that send the reader to a page name one that exists."""
    missing = []
    for folder in ("pipeline", "services", "benchmarks", "training"):
        for source in (ROOT / folder).rglob("*.py"):
            for name in re.findall(r"docs/[\w./-]+\.md", source.read_text()):
                if not (ROOT / name).is_file():
                    missing.append(f"{source.relative_to(ROOT)}: {name}")
    assert missing == []


def test_a_broken_link_is_caught(tmp_path: Path) -> None:
    (tmp_path / "a.md").write_text("# A\n\n## Two words\n\nsee [b](b.md) and [x](a.md#two-words)")
    (tmp_path / "c.md").write_text("[gone](a.md#nowhere) [fine](https://example.org/x#y)")
    assert broken(tmp_path / "a.md", tmp_path) == ["a.md:5: b.md: no file b.md"]
    assert broken(tmp_path / "c.md", tmp_path) == [
        "c.md:1: a.md#nowhere: a.md has no heading #nowhere"
    ]
