"""The command line's own argparse layer: parsers, verb registration, strict JSON, stdout.

Every verb module builds its sub-command with :func:`command` (or :func:`listing` for a verb
that lists rows), prints with :func:`~rr_toolkit.runner.arguments.say` / :func:`print_json`
and :mod:`rr_toolkit.cli` joins them into one parser (:func:`join_negative_values` lets
``--theta -0.5,0,1`` through) and writes the held output with :func:`emit`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

from rr_toolkit.core.text_values import is_set_name

__all__ = [
    "EXIT_CODES",
    "EXIT_OUTPUT_FAILED",
    "EXTRA_VERBS",
    "Handler",
    "Parser",
    "Register",
    "StdoutError",
    "command",
    "emit",
    "is_set_name",
    "join_negative_values",
    "json_text",
    "listing",
    "output_file",
    "print_json",
    "verb",
]

#: Exit code -> meaning (the same table is in ``rr-toolkit --help`` and docs/guide/errors.md).
EXIT_CODES: dict[int, str] = {
    0: "done",
    1: "the run finished but failed: it diverged, or every cycle fell back",
    2: "usage error or bad input (one line on stderr, before any work)",
    74: "an output could not be written: a full disk, a folder removed during the run, stdout "
    "full or closed (one line on stderr; the previous file is intact)",
    130: "interrupted (Ctrl-C)",
    141: "stdout was closed early (a pipe such as '| head')",
}

#: The exit code of an output that could not be written (``EX_IOERR`` of sysexits.h).
EXIT_OUTPUT_FAILED = 74

#: A verb's handler: the parsed arguments in, the exit code out.
Handler = Callable[[argparse.Namespace], int]
#: A function that adds one sub-command to the parser's sub-parsers.
Register = Callable[[argparse._SubParsersAction], None]
#: Verbs added with :func:`verb`, registered after the built-in ones.
EXTRA_VERBS: list[Register] = []


def verb(register: Register) -> Register:
    """Record a function that adds one sub-command to the parser."""
    EXTRA_VERBS.append(register)
    return register


def _finite_or_null(value: object) -> object:
    """``value`` with every non-finite float (NaN, ±inf) replaced by ``None``, recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _finite_or_null(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_null(item) for item in value]
    return value


def json_text(payload: object, indent: int = 2) -> str:
    """Strict JSON of ``payload`` (RFC 8259: no NaN/Infinity tokens; those become ``null``)."""
    return json.dumps(_finite_or_null(payload), indent=indent, allow_nan=False)


def print_json(payload: object, indent: int = 2) -> None:
    """:func:`~rr_toolkit.runner.arguments.say` the strict JSON of ``payload``."""
    from rr_toolkit.runner.arguments import say

    say(json_text(payload, indent))


class Parser(argparse.ArgumentParser):
    """The CLI's parsers: no abbreviated flags, usage errors as one line on stderr (exit 2).

    Abbreviations are off so that a flag added later cannot change an old command line.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        """One line on stderr, exit 2 (argparse's default also prints the usage)."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


_Arguments = Callable[[argparse.ArgumentParser], None]


def command(
    name: str,
    arguments: _Arguments,
    handler: Handler,
    help: str,
    description: str | Callable[[], str],
) -> Register:
    """The registration of verb ``name``: ``arguments(p)`` adds its flags, ``handler`` runs it.

    ``help`` is its line in ``rr-toolkit --help``, ``description`` the text of ``rr-toolkit
    NAME --help``: a function for a text that quotes a module the CLI imports only when the
    parser is built.
    """

    def register(sub: argparse._SubParsersAction) -> None:
        text = description if isinstance(description, str) else description()
        p = sub.add_parser(name, help=help, description=text)
        arguments(p)
        p.set_defaults(handler=handler)

    return register


def _json_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print as JSON")


_Rows = list[dict[str, Any]] | dict[str, dict[str, str]]


def listing(
    name: str, rows: Callable[[], _Rows], table: Callable[[Any], None], help: str, description: str
) -> Register:
    """The registration of verb ``name``, listing ``rows()``: JSON with ``--json``, else a table.

    ``rows()`` is the JSON-ready data; ``table(rows)`` prints it as the table.
    """

    def handler(args: argparse.Namespace) -> int:
        data = rows()
        if args.json:
            print_json(data)
        else:
            table(data)
        return 0

    return command(name, _json_flag, handler, help=help, description=description)


def output_file(text: str) -> Path:
    """An output file option's value: a path not ending in ``/`` (``Path`` would drop it).

    ``--out results/`` names a folder; taking it as the file ``results`` would surprise.
    """
    if text.endswith(("/", os.sep)):
        raise argparse.ArgumentTypeError(f"{text!r} ends with '/', a folder; give a file name")
    return Path(text)


# ------------------------------------------------------------------------ negative values
#: A value that starts like a negative number (``-0.5,0,1``, ``-1e9``, ``-inf``).
_NEGATIVE = re.compile(r"-(\d|\.\d|inf|nan)", re.IGNORECASE)


def _one_value_options(parser: argparse.ArgumentParser) -> set[str]:
    """Option strings (of the parser and its sub-parsers) that take exactly one value."""
    options: set[str] = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                options |= _one_value_options(child)
        elif action.option_strings and action.nargs is None:
            options.update(action.option_strings)
    return options


def join_negative_values(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """``--theta -0.5,0,1.5`` -> ``--theta=-0.5,0,1.5`` (argparse alone rejects the first)."""
    options = _one_value_options(parser)
    out: list[str] = []
    i = 0
    while i < len(argv):
        token = argv[i]
        if token in options and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1]):
            out.append(f"{token}={argv[i + 1]}")
            i += 2
        else:
            out.append(token)
            i += 1
    return out


# ---------------------------------------------------------------------------------- stdout
class StdoutError(Exception):
    """stdout could not take the verb's output (a full device, an I/O error)."""


def emit(text: str) -> None:
    """Write the verb's output to stdout in one go; a failure is :class:`StdoutError`.

    A reader that left (``BrokenPipeError``) is not a failure: :func:`rr_toolkit.cli.main`
    exits 141.
    """
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        raise
    except OSError as exc:
        raise StdoutError(exc.strerror or str(exc)) from None
