"""The documentation site builds and what it shows is true.

This test IS the site's build in the test command (``python3 dev.py test`` runs it):

* ``mkdocs build --strict`` of ``mkdocs.yml`` succeeds (a broken link or anchor, a page left
  out of the navigation, an API reference that names no object or a docstring mkdocstrings
  warns about fails it), and a page with a broken link does fail it;
* every ```python block of every page runs (a page's blocks in order, in one namespace, as
  the README's do: ``doc_snippets``), and output it shows is the output it prints;
* every ```bash command line that runs ``rr-toolkit`` or a study parses with its own parser;
* every ``--flag`` a page names exists in some verb's or study's ``--help``;
* every page the README links to exists and is in the site's navigation, and so does every
  file it links to; LICENSE, CITATION.cff and CHANGELOG.md agree with pyproject.toml.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import doc_snippets
import pytest
import yaml
from distributions import write_distribution

from rr_toolkit.core.errors import RRToolkitError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = doc_snippets.ROOT
DOCS = ROOT / "docs"
PAGES = sorted(path.relative_to(DOCS).as_posix() for path in DOCS.rglob("*.md"))


def _text(page: str) -> str:
    return (DOCS / page).read_text(encoding="utf-8")


def _mkdocs(config: Path, site: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(site), "-f", str(config)],
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )


def test_the_site_builds_strictly(tmp_path: Path) -> None:
    done = _mkdocs(ROOT / "mkdocs.yml", tmp_path / "site")
    assert done.returncode == 0, done.stderr
    assert "WARNING" not in done.stderr, done.stderr
    built = {p.relative_to(tmp_path / "site").as_posix() for p in (tmp_path / "site").rglob("*")}
    for page in PAGES:
        stem = page.removesuffix(".md").removesuffix("index")  # "api/index" -> "api/"
        html = f"{stem}index.html" if not stem or stem.endswith("/") else f"{stem}/index.html"
        assert html in built, page
    assert {"animation.png", "report.png"} <= built
    api = (tmp_path / "site" / "api" / "solvers" / "index.html").read_text(encoding="utf-8")
    assert "get_solver" in api and "ExactSolver" in api  # generated from the docstrings
    changelog = (tmp_path / "site" / "changelog" / "index.html").read_text(encoding="utf-8")
    assert "Unreleased" in changelog  # CHANGELOG.md included, not copied


def test_a_broken_link_fails_the_build(tmp_path: Path) -> None:
    """The configuration's strictness, on a page with a link to a page that does not exist."""
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "index.md").write_text("# Home\n\nSee [the missing page](missing.md).\n")
    config = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    config = re.sub(r"(?ms)^nav:.*?\n\n", "", config).replace("docs_dir: docs", f"docs_dir: {docs}")
    (tmp_path / "CHANGELOG.md").write_text("# Changelog\n")
    (tmp_path / "mkdocs.yml").write_text(config)
    done = _mkdocs(tmp_path / "mkdocs.yml", tmp_path / "site")
    assert done.returncode != 0
    assert "missing.md" in done.stderr


def test_every_page_is_in_the_navigation() -> None:
    config = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    section = config.split("\nnav:\n", 1)[1].split("\n\n", 1)[0]  # the rest has !relative tags
    nav = yaml.safe_load("nav:\n" + section)

    def leaves(item: object) -> list[str]:
        if isinstance(item, str):
            return [item]
        if isinstance(item, dict):
            return [leaf for value in item.values() for leaf in leaves(value)]
        assert isinstance(item, list)
        return [leaf for value in item for leaf in leaves(value)]

    assert sorted(leaves(nav["nav"])) == PAGES


@pytest.fixture
def kkt_plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """docs/plugins.md's solver, installed as its page says (module + entry point ``kkt``)."""
    source = doc_snippets.blocks(_text("plugins.md"), "python")[0].code
    write_distribution(
        tmp_path, "my_rr_solver", source, "rr_toolkit.solvers", "kkt = my_rr_solver:KKTSolver"
    )
    monkeypatch.syspath_prepend(str(tmp_path))


PYTHON_PAGES = [page for page in PAGES if doc_snippets.blocks(_text(page), "python")]


@pytest.mark.parametrize("page", PYTHON_PAGES)
def test_python_blocks_run(
    page: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, request: pytest.FixtureRequest
) -> None:
    if page == "plugins.md":
        request.getfixturevalue("kkt_plugin")
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    assert doc_snippets.run_python_blocks(_text(page), f"docs/{page}", monkeypatch) >= 1


def test_the_shown_output_is_compared() -> None:
    """Getting started shows what its first closed loop prints; that block is checked."""
    text = _text("getting-started.md")
    first = doc_snippets.blocks(text, "python")[0]
    assert doc_snippets.expected_output(text, first) == (
        "2000 cycles, diverged: False\nfallback cycles: 307\nbelow 1 mm after 0.591 s\n"
    )


COMMANDS = [
    (page, line)
    for page in PAGES
    for line in doc_snippets.command_lines(_text(page))
    if doc_snippets.runs_the_toolkit(line)
]


def test_the_pages_show_commands() -> None:
    pages = {page for page, _ in COMMANDS}
    assert {"getting-started.md", "guide/closed-loop.md", "guide/studies.md"} <= pages


@pytest.mark.parametrize(("page", "line"), COMMANDS)
def test_command_lines_parse(page: str, line: str) -> None:
    doc_snippets.check_command_line(line)


def test_every_flag_the_docs_name_exists(monkeypatch: pytest.MonkeyPatch) -> None:
    """A flag a page quotes is a flag of some verb or study (docs/studies.md's example too)."""
    from study_runs import docs_study

    example = docs_study(monkeypatch).build_parser().format_help()
    helps = doc_snippets.every_help_text([example])
    named = {flag: page for page in PAGES for flag in doc_snippets.flags(_text(page))}
    assert len(named) > 40
    assert sorted(f"{flag} ({page})" for flag, page in named.items() if flag not in helps) == []


def test_every_docs_link_of_the_readme_is_a_page_of_the_site() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    links = re.findall(r"\]\(docs/([^)#]+\.md)(?:#[^)]*)?\)", readme)
    assert len(links) >= 8
    assert sorted(set(links) - set(PAGES)) == []


def _benchmark_sections() -> dict[str, str]:
    parts = re.split(r"(?m)^## (.+)$", _text("benchmarks.md"))
    return dict(zip(parts[1::2], parts[2::2], strict=True))


def test_every_benchmark_has_its_date_machine_and_command() -> None:
    """Each measured section names when, where and by which command (which must parse)."""
    sections = _benchmark_sections()
    assert len(sections) >= 4
    for title, text in sections.items():
        assert re.search(r"\b2026-\d\d-\d\d\b", text), f"{title}: no date"
        assert re.search(r"this machine|the project's machine", text), f"{title}: no machine"
        spans = re.findall(r"(?<!`)`(python3 dev\.py [^`\n]+)`(?!`)", text)
        assert spans, f"{title}: no command"
        for command in spans:
            doc_snippets.check_command_line(command)


@pytest.mark.parametrize(
    "line",
    [
        ".venv/bin/rr-toolkit simulate --no-such-flag",
        "python3 dev.py reproduce --no-such-flag",
        "python3 dev.py run python studies/adaptation.py --no-such-flag",
        "python3 dev.py run python -m rr_toolkit.studies.bench_plot --no-such-flag",
    ],
)
def test_a_command_line_with_an_unknown_flag_fails(line: str) -> None:
    assert doc_snippets.runs_the_toolkit(line)
    with pytest.raises((SystemExit, RRToolkitError)):  # the CLI's parser exits, a study's raises
        doc_snippets.check_command_line(line)


def test_a_wrong_shown_output_fails(monkeypatch: pytest.MonkeyPatch) -> None:
    page = "```python\nprint(1 + 1)\n```\n\nprints\n\n```text\n3\n```\n"
    with pytest.raises(AssertionError, match="the output it shows"):
        doc_snippets.run_python_blocks(page, "a-page", monkeypatch)
    assert doc_snippets.run_python_blocks(page.replace("3\n", "2\n"), "a-page", monkeypatch) == 1


def test_every_relative_link_of_the_readme_exists() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    targets = re.findall(r"\]\((?!https?://)([^)#\s]+)(?:#[^)]*)?\)", readme)
    assert {"LICENSE", "CHANGELOG.md", "CITATION.cff", "docs/animation.png"} <= set(targets)
    assert sorted(t for t in targets if not (ROOT / t).exists()) == []


def test_license_citation_and_changelog_agree_with_pyproject() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    citation = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    assert citation["cff-version"] == "1.2.0"
    assert citation["version"] == project["version"]
    assert citation["license"] == project["license"] == "BSD-3-Clause"
    assert citation["authors"] == [{"name": "rr-toolkit authors"}]
    license_text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert license_text.startswith("BSD 3-Clause License")
    assert "Copyright (c) 2026, the rr-toolkit authors" in license_text
    changelog = (ROOT / "CHANGELOG.md").read_text(encoding="utf-8")
    assert "## [Unreleased]" in changelog and f"## [{project['version']}]" in changelog


def test_the_errors_page_lists_every_exit_code_of_the_command_line_and_the_studies() -> None:
    """The exit-code table holds every code ``rr-toolkit`` and the studies return."""
    import re

    from rr_toolkit.cli import EXIT_CODES

    page = (DOCS / "guide" / "errors.md").read_text(encoding="utf-8")
    listed = {int(code) for code in re.findall(r"^\|\s*(\d+)\s*\|", page, flags=re.MULTILINE)}
    assert set(EXIT_CODES) <= listed, sorted(set(EXIT_CODES) - listed)
    assert {130, 143} <= listed  # a study stopped by SIGINT / SIGTERM
