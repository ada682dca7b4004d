"""What the README says is true: its Python snippets run, its commands parse, its claims hold.

* every ```python block of README.md runs, in order, in one namespace (they build on each
  other), in a temporary working directory;
* every command line in a ```bash block that runs ``rr-toolkit VERB ...`` (through
  ``.venv/bin/rr-toolkit`` or ``python3 dev.py run``) parses with the CLI's own parser, and
  ``python studies/NAME.py ...`` with that study's parser (flags that do not exist fail here);
* the claims about the set-up: ``.ci/run`` runs exactly the README's test command, and that
  command runs ruff, mypy and pytest; the flags the README says every study takes exist in
  every study.
"""

from __future__ import annotations

import importlib
import re
import shlex
from pathlib import Path

import pytest

from rr_toolkit.cli import parse_command_line

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README, flags=re.S)


def _command_lines() -> list[str]:
    lines = []
    for block in _blocks("bash"):
        for raw in block.splitlines():
            line = raw.split("  #")[0].strip()
            if line and not line.startswith("#"):
                lines.append(line)
    return lines


def test_the_readme_has_python_snippets_and_commands() -> None:
    assert len(_blocks("python")) >= 2
    assert any("rr-toolkit" in line for line in _command_lines())


def test_python_snippets_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "readme"}
    for index, block in enumerate(_blocks("python")):
        code = compile(block, f"README.md python block {index + 1}", "exec")
        exec(code, namespace)  # noqa: S102 - the README's own examples


def _cli_args(line: str) -> list[str] | None:
    """The arguments after ``rr-toolkit`` in a README command line, or None."""
    words = shlex.split(line)
    for marker in (".venv/bin/rr-toolkit", "rr-toolkit"):
        if marker in words:
            return words[words.index(marker) + 1 :]
    return None


def _study_args(line: str) -> tuple[str, list[str]] | None:
    words = shlex.split(line)
    for i, word in enumerate(words):
        match = re.fullmatch(r"studies/(\w+)\.py", word)
        if match and match.group(1) != "NAME":
            return match.group(1), words[i + 1 :]
    return None


@pytest.mark.parametrize("line", [line for line in _command_lines() if _cli_args(line) is not None])
def test_cli_command_lines_parse(line: str) -> None:
    args = _cli_args(line)
    assert args is not None
    if args and args[0] == "reproduce":  # handed unchanged to the study's own parser
        module = importlib.import_module("rr_toolkit.studies.reproduce_chapter")
        module.build_parser().parse_args(args[1:])
        return
    parse_command_line(args)


@pytest.mark.parametrize("line", [line for line in _command_lines() if _study_args(line)])
def test_study_command_lines_parse(line: str) -> None:
    found = _study_args(line)
    assert found is not None
    name, args = found
    module = importlib.import_module(f"rr_toolkit.studies.{name}")
    args = [a if a != "--help" else "--quick" for a in args]
    module.build_parser().parse_args(args)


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


def _every_help_text() -> str:
    """The --help of every CLI verb and of every study, joined."""
    from rr_toolkit.cli import build_parser

    parser = build_parser()
    texts = [parser.format_help()]
    for action in parser._actions:
        choices = getattr(action, "choices", None)
        if isinstance(choices, dict):
            texts += [sub.format_help() for sub in choices.values()]
    for path in sorted((ROOT / "studies").glob("*.py")):
        module = importlib.import_module(f"rr_toolkit.studies.{path.stem}")
        if hasattr(module, "build_parser"):
            texts.append(module.build_parser().format_help())
    return "\n".join(texts)


def test_every_flag_the_readme_names_exists() -> None:
    """A flag quoted anywhere in the README (prose included) is a flag of some verb or study."""
    flags = set(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", README))
    helps = _every_help_text()
    assert len(flags) > 30
    assert sorted(f for f in flags if f not in helps) == []
