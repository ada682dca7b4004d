"""What a Markdown page shows, checked: one implementation for the README and the docs site.

* :func:`blocks` finds the fenced code blocks of a language (a fence opens at the start of a
  line, so ```` ```python ```` quoted inline is not a block);
* :func:`run_python_blocks` runs a page's ```python blocks in order, in one namespace (they
  build on each other), in the current working directory; a ```text block that follows a
  python block directly (only blank lines or a line ending in "prints" between) is that
  block's expected stdout, compared exactly;
* :func:`command_lines` are the command lines of the ```bash blocks, comments cut;
  :func:`check_command_line` parses the ones that run ``rr-toolkit VERB ...`` (directly,
  through ``.venv/bin/rr-toolkit`` or ``python3 dev.py reproduce|run``) with the CLI's own
  parser and ``studies/NAME.py ...`` / ``-m rr_toolkit.studies.NAME ...`` with that study's;
* :func:`flags` are the ``--flags`` a page names anywhere, prose included, and
  :func:`every_help_text` the ``--help`` of every verb and study they must come from.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import re
import shlex
import subprocess
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]

_FENCE = re.compile(
    r"^(?P<indent>[ \t]*)```(?P<info>[^\n`]*)\n(?P<body>.*?)^(?P=indent)```[ \t]*$", re.M | re.S
)


@dataclass(frozen=True)
class Block:
    """One fenced code block: its language, its text, the line it starts on."""

    language: str
    code: str
    line: int
    end: int  # offset just after the closing fence


def all_blocks(text: str) -> list[Block]:
    """Every fenced block of ``text``, in order."""
    found = []
    for match in _FENCE.finditer(text):
        language = match.group("info").strip().split(" ")[0]
        code = re.sub(rf"^{match.group('indent')}", "", match.group("body"), flags=re.M)
        line = text.count("\n", 0, match.start()) + 1
        found.append(Block(language, code, line, match.end()))
    return found


def blocks(text: str, language: str) -> list[Block]:
    """The fenced blocks of one language."""
    return [block for block in all_blocks(text) if block.language == language]


def expected_output(text: str, block: Block) -> str | None:
    """The ```text block right after ``block`` (its expected stdout), or None."""
    following = [b for b in all_blocks(text) if b.line > block.line]
    if not following or following[0].language != "text":
        return None
    between = text[block.end : text.index("```text", block.end)]
    if any(line.strip() and not line.strip().endswith("prints") for line in between.splitlines()):
        return None
    return following[0].code


def run_python_blocks(text: str, source: str, monkeypatch: pytest.MonkeyPatch) -> int:
    """Run the page's python blocks as one module; return how many ran.

    The namespace is a module registered in ``sys.modules`` (as a real module would be), so
    dataclasses and pickling inside a block work.
    """
    name = "docs_page_" + re.sub(r"\W", "_", source)
    module = ModuleType(name)
    monkeypatch.setitem(sys.modules, name, module)
    python = blocks(text, "python")
    for block in python:
        code = compile("\n" * (block.line) + block.code, source, "exec")
        stdout = io.StringIO()
        with contextlib.redirect_stdout(stdout):
            exec(code, module.__dict__)  # noqa: S102 - the page's own examples
        expected = expected_output(text, block)
        if expected is not None:
            assert stdout.getvalue() == expected, f"{source}:{block.line}: the output it shows"
    return len(python)


def command_lines(text: str) -> list[str]:
    """The command lines of the page's ```bash blocks (comments and blank lines dropped)."""
    lines = []
    for block in blocks(text, "bash"):
        for raw in block.code.splitlines():
            line = raw.split("  #")[0].strip()
            if line and not line.startswith("#"):
                lines.append(line)
    return lines


def cli_args(line: str) -> list[str] | None:
    """The arguments after ``rr-toolkit`` in a command line, or None."""
    words = shlex.split(line)
    for marker in (".venv/bin/rr-toolkit", "rr-toolkit"):
        if marker in words:
            return words[words.index(marker) + 1 :]
    if words[:3] in (["python3", "dev.py", "reproduce"], ["python", "dev.py", "reproduce"]):
        return words[2:]
    return None


def study_args(line: str) -> tuple[str, list[str]] | None:
    """The study a command line runs and its arguments, or None."""
    words = shlex.split(line)
    for i, word in enumerate(words):
        match = re.fullmatch(r"studies/(\w+)\.py", word)
        if match and match.group(1) != "NAME":
            return match.group(1), words[i + 1 :]
        if word == "-m" and i + 1 < len(words):
            module = re.fullmatch(r"rr_toolkit\.studies\.(\w+)", words[i + 1])
            if module:
                return module.group(1), words[i + 2 :]
    return None


def runs_the_toolkit(line: str) -> bool:
    """Whether a command line runs rr-toolkit or a study (and so must parse)."""
    return cli_args(line) is not None or study_args(line) is not None


def check_command_line(line: str) -> None:
    """Parse a command line with the parser of what it runs (argparse exits on a bad one)."""
    from rr_toolkit.cli import parse_command_line

    args = cli_args(line)
    if args is not None:
        if args and args[0] == "reproduce":  # handed unchanged to the study's own parser
            study = importlib.import_module("rr_toolkit.studies.reproduce_chapter")
            study.build_parser().parse_args(args[1:])
        else:
            parse_command_line(args)
        return
    found = study_args(line)
    assert found is not None, line
    name, study_arguments = found
    study = importlib.import_module(f"rr_toolkit.studies.{name}")
    study.build_parser().parse_args([a if a != "--help" else "--quick" for a in study_arguments])


def flags(text: str) -> set[str]:
    """Every ``--flag`` the text names, prose included."""
    return set(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", text))


#: Other programs whose flags the pages quote: their --help is read too.
OTHER_PROGRAMS = ([sys.executable, "-m", "mkdocs", "build", "--help"],)


def every_help_text(extra: Iterable[str] = ()) -> str:
    """The --help of every CLI verb, every study and :data:`OTHER_PROGRAMS`, joined.

    ``extra``: more help texts (a study a page defines, for instance).
    """
    from rr_toolkit.cli import build_parser

    parser = build_parser()
    texts = [parser.format_help(), *extra]
    for command in OTHER_PROGRAMS:
        done = subprocess.run(command, capture_output=True, text=True, check=True)
        texts.append(done.stdout)
    for action in parser._actions:
        choices = getattr(action, "choices", None)
        if isinstance(choices, dict):
            texts += [sub.format_help() for sub in choices.values()]
    for path in sorted((ROOT / "studies").glob("*.py")):
        study = importlib.import_module(f"rr_toolkit.studies.{path.stem}")
        if hasattr(study, "build_parser"):
            texts.append(study.build_parser().format_help())
    return "\n".join(texts)
