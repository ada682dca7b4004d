"""What the README says is true: its Python runs, its commands parse, its claims hold.

The machinery is ``doc_snippets``, shared with the documentation site's test (test_docs.py):

* every ```python block of README.md runs, in order, in one namespace, in a temporary working
  directory, and prints the output the README shows after it;
* every command line in a ```bash block that runs ``rr-toolkit VERB ...`` (through
  ``.venv/bin/rr-toolkit`` or ``python3 dev.py``) parses with the CLI's own parser, and
  ``python studies/NAME.py ...`` with that study's parser (flags that do not exist fail here);
* the claims about the set-up: ``.ci/run`` runs exactly the README's test command, and that
  command runs ruff, mypy and pytest;
* the README stays short (at most 10 KB), and every figure it quotes (a number with a unit) is
  on the Benchmarks page, where each figure has its date, machine and command.
"""

from __future__ import annotations

import re
from pathlib import Path

import doc_snippets
import pytest

ROOT = doc_snippets.ROOT
README = (ROOT / "README.md").read_text(encoding="utf-8")
BENCHMARKS = (ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8")

#: A figure: a number and its unit (the units the README and the Benchmarks page use).
UNITS = "µs|us|ms|s|mm|m|rad/s|rad|%|×|kHz|Hz|KB|MB|GiB"
FIGURE = re.compile(rf"(?<![\w.])(\d+(?:\.\d+)?(?:e-?\d+)?) ?({UNITS})(?![\w/])")


def test_the_readme_has_a_python_example_and_commands() -> None:
    assert len(doc_snippets.blocks(README, "python")) >= 1
    assert any("rr-toolkit" in line for line in doc_snippets.command_lines(README))


def test_python_snippets_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert doc_snippets.run_python_blocks(README, "README.md", monkeypatch) >= 1


def test_the_example_shows_its_output() -> None:
    example = doc_snippets.blocks(README, "python")[0]
    shown = doc_snippets.expected_output(README, example)
    assert shown is not None and "0.591 s" in shown  # compared with the run's by the test above


@pytest.mark.parametrize(
    "line",
    [line for line in doc_snippets.command_lines(README) if doc_snippets.runs_the_toolkit(line)],
)
def test_command_lines_parse(line: str) -> None:
    doc_snippets.check_command_line(line)


def test_ci_runs_exactly_the_readme_test_command() -> None:
    assert "python3 dev.py test" in README
    commands = [
        line.strip()
        for line in (ROOT / ".ci" / "run").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    assert "python3 dev.py test" in commands


def test_the_test_command_runs_ruff_mypy_and_pytest() -> None:
    source = (ROOT / "dev.py").read_text()
    body = source[source.index('if verb == "test"') :]
    for tool in ('"ruff"', '"mypy"', '"pytest"'):
        assert tool in body, tool


def test_every_flag_the_readme_names_exists() -> None:
    """A flag quoted anywhere in the README (prose included) is a flag of some verb or study."""
    flags = doc_snippets.flags(README)
    helps = doc_snippets.every_help_text()
    assert len(flags) >= 5
    assert sorted(f for f in flags if f not in helps) == []


def test_the_readme_is_at_most_10_kb() -> None:
    assert len(README.encode("utf-8")) <= 10_240


def test_the_figure_pattern_finds_figures() -> None:
    found = [m.group(0) for m in FIGURE.finditer("0.591 s, 5.8 µs, 2.5×, 100 %, 1e-3 rad/s; v2")]
    assert found == ["0.591 s", "5.8 µs", "2.5×", "100 %", "1e-3 rad/s"]


def test_every_figure_the_readme_quotes_is_on_the_benchmarks_page() -> None:
    figures = {m.group(0) for m in FIGURE.finditer(README)}
    assert figures  # the example's output quotes its convergence time
    on_page = {m.group(0) for m in FIGURE.finditer(BENCHMARKS)}
    assert sorted(figures - on_page) == []
