"""The documentation stands alone: every link in the README and in ``docs/`` resolves to
a file of the repository, the README stays short and indexes every docs page, and
nothing the project ships points to notes outside the repository."""

from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
DOCS = REPO / "docs"
README_MAX_LINES = 250
# Markdown whose links must resolve: what a reader of the repository meets first.
LINKED_PAGES = (README, *sorted(DOCS.glob("*.md")), REPO / "results" / "figure4" / "README.md")
# Where the project's code, configs and docs live; none may point outside the repository.
SELF_CONTAINED = (README, DOCS, REPO / "src", REPO / "configs")
# The design notes outside the repository, however a reference spells them.
OUTSIDE_REFERENCE = re.compile(r"\.\./shared/|shared/DESIGN|DESIGN\.md")

FENCE = re.compile(r"^( {0,3})(`{3,}|~{3,})")
CODE_SPAN = re.compile(r"(`+)(.+?)\1", re.DOTALL)  # a span may wrap onto the next line
# [text](target) and ![alt](target); the target may be <bracketed> and carry a "title".
INLINE_LINK = re.compile(
    r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]"  # the text, which may hold one level of [brackets]
    r"\(\s*(<[^>]*>|[^\s)]+)(?:\s+\"[^\"]*\")?\s*\)"
)
# [label]: target, alone on its line but for a title ("[0.00, 0.60]: five seeds" is prose).
REFERENCE_DEFINITION = re.compile(
    r"^ {0,3}\[[^\]]+\]:\s*(<[^>]*>|\S+)(?:\s+(?:\"[^\"]*\"|'[^']*'|\([^)]*\)))?\s*$"
)
EXTERNAL = re.compile(r"^(?:[a-zA-Z][a-zA-Z0-9+.-]*:|//)")  # http:, https:, mailto:, //host
# A path into the repository's inputs, as code spans and blocks name them (`python
# scripts/x.py`, `configs/rl/y.yaml`); outputs (runs/, results/, outputs/) may not exist yet.
REPO_PATH = re.compile(r"^(?:scripts|src|configs|tests|notebooks)/[\w./-]*$")
CODE_BLOCK_TEXT = re.compile(
    r"^ {0,3}(`{3,}|~{3,})[^\n]*\n(.*?)^ {0,3}\1", re.MULTILINE | re.DOTALL
)
TOKEN_SEPARATORS = re.compile(r"[\s\"'=,;()\[\]]+")


def link_targets(markdown: str) -> list[str]:
    """The link targets of ``markdown``, outside fenced code blocks and code spans."""
    targets = []
    fence = None
    for line in markdown.splitlines():
        opening = FENCE.match(line)
        if fence is not None:
            if opening and opening.group(2)[0] == fence[0] and len(opening.group(2)) >= len(fence):
                fence = None
            continue
        if opening:
            fence = opening.group(2)
            continue
        prose = CODE_SPAN.sub("", line)
        found = [match.group(1) for match in INLINE_LINK.finditer(prose)]
        definition = REFERENCE_DEFINITION.match(prose)
        if definition:
            found.append(definition.group(1))
        targets.extend(target.strip("<>") for target in found)
    return targets


def broken_links(page: Path, repo: Path = REPO) -> list[str]:
    """The local link targets of ``page`` that name no file or folder inside ``repo``.

    Anchors are stripped; web links are not followed. A target is relative to the page,
    or to the repository root when it starts with ``/`` (as GitHub reads it)."""
    broken = []
    for target in link_targets(page.read_text(encoding="utf-8")):
        if EXTERNAL.match(target):
            continue
        path = unquote(target.split("#", 1)[0])
        if not path:
            continue  # an anchor in the page itself
        resolved = (repo / path.lstrip("/")) if path.startswith("/") else (page.parent / path)
        resolved = resolved.resolve()
        if not resolved.is_relative_to(repo.resolve()) or not resolved.exists():
            broken.append(target)
    return broken


def named_paths(markdown: str) -> list[str]:
    """The repository paths (scripts, sources, configs, tests, notebooks) that the code
    spans and code blocks of ``markdown`` name; placeholders (``<k>``, ``*``, ``{a,b}``,
    ``…``) are not paths."""
    code = [match.group(2) for match in CODE_BLOCK_TEXT.finditer(markdown)]
    prose = CODE_BLOCK_TEXT.sub("", markdown)
    code += [match.group(2) for match in CODE_SPAN.finditer(prose)]
    tokens = (token.rstrip(".:") for chunk in code for token in TOKEN_SEPARATORS.split(chunk))
    return [token for token in tokens if REPO_PATH.match(token)]


def missing_paths(page: Path, repo: Path = REPO) -> list[str]:
    """The paths ``page`` names in code (:func:`named_paths`) that do not exist in
    ``repo``: a script that moved, a config that was renamed."""
    return [path for path in named_paths(page.read_text(encoding="utf-8"))
            if not (repo / path).exists()]  # fmt: skip


def test_link_targets_skip_code_and_read_every_link_form():
    markdown = "\n".join(
        [
            'See [a](docs/a.md#part), ![b](<img b.png> "title") and [c][ref].',
            "`[not](a_link.md)` and https://example.org are not links.",
            "```bash",
            "echo [not](in_code.md)",
            "```",
            "[ref]: results/c.md",
            "[0.00, 0.60]: five seeds are prose, not a definition.",
        ]
    )
    assert link_targets(markdown) == ["docs/a.md#part", "img b.png", "results/c.md"]


def test_broken_links_finds_a_missing_file_and_a_path_outside_the_repository(tmp_path):
    repo = tmp_path / "repo"
    (repo / "docs").mkdir(parents=True)
    (repo / "docs" / "here.md").write_text("# here\n")
    page = repo / "README.md"
    page.write_text(
        "[ok](docs/here.md#here) [anchor](#top) [web](https://example.org)\n"
        "[missing](docs/gone.md) [outside](../elsewhere/NOTES.md) [root](/docs/here.md)\n"
    )
    assert broken_links(page, repo) == ["docs/gone.md", "../elsewhere/NOTES.md"]


def test_missing_paths_finds_a_moved_script_and_skips_outputs_and_placeholders(tmp_path):
    (tmp_path / "scripts" / "analysis").mkdir(parents=True)
    (tmp_path / "scripts" / "analysis" / "early.py").write_text("")
    page = tmp_path / "page.md"
    page.write_text(
        "Run `python scripts/analysis/early.py --out runs/x` or `python scripts/early.py`.\n"
        "```bash\npython -m src.cli rl --config configs/rl/gone.yaml  # configs/rl/*.yaml\n```\n"
        "`configs/rl/<variant>.yaml` writes `results/mine/summary.md`.\n"
    )
    assert missing_paths(page, tmp_path) == ["configs/rl/gone.yaml", "scripts/early.py"]


@pytest.mark.parametrize("page", LINKED_PAGES, ids=lambda page: str(page.relative_to(REPO)))
def test_every_link_resolves_inside_the_repository(page):
    assert page.exists(), f"{page.relative_to(REPO)} is missing"
    assert broken_links(page) == [], f"{page.relative_to(REPO)} links to missing files"


@pytest.mark.parametrize("page", LINKED_PAGES, ids=lambda page: str(page.relative_to(REPO)))
def test_every_path_named_in_code_exists(page):
    assert missing_paths(page) == [], f"{page.relative_to(REPO)} names files that do not exist"


def test_readme_is_short():
    lines = README.read_text(encoding="utf-8").count("\n")
    assert lines <= README_MAX_LINES, f"README.md has {lines} lines, at most {README_MAX_LINES}"


def test_readme_indexes_every_docs_page():
    linked = {
        (README.parent / unquote(target.split("#", 1)[0])).resolve()
        for target in link_targets(README.read_text(encoding="utf-8"))
        if not EXTERNAL.match(target)
    }
    pages = sorted(DOCS.glob("*.md"))
    assert pages, "docs/ has no pages"
    missing = [page.name for page in pages if page.resolve() not in linked]
    assert missing == [], f"README.md does not link {missing}"


def test_nothing_points_outside_the_repository():
    offenders = []
    for root in SELF_CONTAINED:
        files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
        for path in files:
            if "__pycache__" in path.parts:
                continue
            try:
                text = path.read_text(encoding="utf-8")
            except UnicodeDecodeError:
                continue  # images and other binary files
            for number, line in enumerate(text.splitlines(), start=1):
                if OUTSIDE_REFERENCE.search(line):
                    offenders.append(f"{path.relative_to(REPO)}:{number}: {line.strip()}")
    assert offenders == [], "references to notes outside the repository:\n" + "\n".join(offenders)
