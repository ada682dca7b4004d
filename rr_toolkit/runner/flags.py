"""A study's command line: the flags every study takes, grid options that follow --quick.

**Flags** (:func:`add_study_arguments`, every study): ``--out DIR``, ``--workers N``,
``--scheduler ADDRESS``, ``--resume``, ``--overwrite``, ``--quick``, ``--seed``,
``--no-progress``, ``--engine`` (``compiled`` or ``python``: it sets ``RR_TOOLKIT_ENGINE``,
:func:`rr_toolkit.loop.setting_kinds.engine_override`, which the local worker processes inherit;
a Dask cluster's workers read their own environment).  Options whose default depends on
``--quick`` are :func:`add_grid_argument` and :func:`add_duration_argument` (a
:class:`QuickDefault`, replaced by its value once parsed: :func:`parse_study_args`).  A bad
flag is a :class:`~rr_toolkit.runner.exit_status.UsageError` (exit status 2):
:class:`StudyParser` prints the exit statuses in ``--help``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from rr_toolkit.loop.setting_kinds import ENGINE_ENVIRONMENT, ENGINES
from rr_toolkit.qp.registry import get_solver
from rr_toolkit.runner.exit_status import EXIT_STATUS_HELP, UsageError, usage_checks

__all__ = [
    "QuickDefault",
    "StudyParser",
    "add_duration_argument",
    "add_grid_argument",
    "add_study_arguments",
    "check_solvers",
    "non_negative_float",
    "non_negative_int",
    "parse_study_args",
    "positive_float",
    "positive_int",
    "study_parser",
]


class StudyParser(argparse.ArgumentParser):
    """A study's parser: no abbreviated flags, the exit status in --help, one-line errors."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        kwargs.setdefault("epilog", EXIT_STATUS_HELP)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        """Raise :class:`UsageError` (:func:`study_main` prints it on one line, exit 2)."""
        raise UsageError(f"{message} (see --help)")


@dataclasses.dataclass(frozen=True)
class QuickDefault:
    """The default of an option that depends on --quick: ``full``, or ``quick`` with it.

    :func:`study_main` puts the value in ``args`` after parsing, so a study reads ``args.DEST``
    (:func:`add_grid_argument` declares such options).
    """

    full: Any
    quick: Any


def _listed(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return " ".join(_listed(v) for v in value)
    return f"{value:g}" if isinstance(value, float) else str(value)


def add_grid_argument(
    parser: Any,
    flag: str,
    full: Any,
    quick: Any,
    kind: Callable[[str], Any] = str,
    what: str = "",
    **options: Any,
) -> None:
    """An option of a study's grid: ``args.DEST`` is ``full`` without it, ``quick`` with --quick.

    A tuple or list ``full`` makes it take one or more values of ``kind``; --help shows both
    defaults after ``what``; ``options`` go to ``add_argument`` (e.g. ``choices``).
    """
    many = isinstance(full, (list, tuple))
    parser.add_argument(
        flag,
        nargs="+" if many else None,
        type=kind,
        default=QuickDefault(full, quick),
        help=f"{what}{' ' if what else ''}(default {_listed(full)}; with --quick {_listed(quick)})",
        **options,
    )


def _fill_quick_defaults(args: argparse.Namespace) -> None:
    """Replace every :class:`QuickDefault` left in ``args`` by its value for ``args.quick``."""
    quick = bool(getattr(args, "quick", False))
    for name, value in vars(args).items():
        if isinstance(value, QuickDefault):
            setattr(args, name, value.quick if quick else value.full)


def parse_study_args(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> Any:
    """``parser.parse_args(argv)``, checked and with every :class:`QuickDefault` filled in.

    ``--resume`` with ``--overwrite`` is a :class:`UsageError`.
    """
    args = parser.parse_args(argv)
    if getattr(args, "resume", False) and getattr(args, "overwrite", False):
        raise UsageError("--resume and --overwrite exclude each other")
    if getattr(args, "engine", None):
        os.environ[ENGINE_ENVIRONMENT] = args.engine  # the workers started later inherit it
    _fill_quick_defaults(args)
    return args


def _number(kind: Callable[[str], Any], text: str, ok: Callable[[Any], bool], rule: str) -> Any:
    try:
        value = kind(text)
    except ValueError:
        value = None
    if value is None or not ok(value):
        raise argparse.ArgumentTypeError(f"must be {rule}, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An argparse type: an integer ≥ 1."""
    return int(_number(int, text, lambda v: v >= 1, "an integer >= 1"))


def non_negative_int(text: str) -> int:
    """An argparse type: an integer ≥ 0."""
    return int(_number(int, text, lambda v: v >= 0, "an integer >= 0"))


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    return float(_number(float, text, lambda v: math.isfinite(v) and v > 0, "a number > 0"))


def non_negative_float(text: str) -> float:
    """An argparse type: a finite number ≥ 0."""
    return float(_number(float, text, lambda v: math.isfinite(v) and v >= 0, "a number >= 0"))


def study_parser(prog: str, doc: str | None, default_out: str) -> StudyParser:
    """A study's :class:`StudyParser` with the shared flags, described by ``doc``'s summary."""
    parser = StudyParser(prog=prog, description=(doc or "").split("\n\n")[0])
    add_study_arguments(parser, default_out)
    return parser


def add_study_arguments(parser: Any, default_out: str) -> None:
    """The flags every study takes (module docstring); ``default_out`` is a folder."""
    default = Path(default_out)
    if default.suffix == ".csv":  # callers that still name a CSV get its folder form
        default = default.with_suffix("")
    parser.add_argument(
        "--seed", type=non_negative_int, default=0, help="base seed of the study (default 0)"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=default,
        metavar="DIR",
        help=f"output folder: every file the study writes goes inside it (default {default})",
    )
    parser.add_argument(
        "--workers",
        type=positive_int,
        default=1,
        help="worker processes on this machine (default 1)",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on a Dask distributed cluster at ADDRESS (e.g. tcp://10.0.0.5:8786)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="keep the runs already in the results file (checked first), run the rest",
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing results file (without it, and without --resume, the study "
        "refuses to touch one)",
    )
    parser.add_argument("--quick", action="store_true", help="a small grid for a smoke run")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--engine",
        choices=ENGINES,
        help="run every controller on this engine: compiled (one compiled call per period, many "
        "cycles per call on the kinematic plant, where it applies) or python (the reference "
        f"path, to check results against); sets {ENGINE_ENVIRONMENT} for this process and its "
        "local workers (default: each scenario's, compiled)",
    )


def add_duration_argument(parser: Any, full_s: float | None, quick_s: float) -> None:
    """``--duration`` [s], the length of every run: ``args.duration`` is ``full_s`` without it.

    With ``--quick`` it is ``quick_s``; ``full_s = None`` leaves each run its scenario's length.
    """
    full = "each scenario's" if full_s is None else f"{full_s:g}"
    parser.add_argument(
        "--duration",
        type=positive_float,
        default=QuickDefault(full_s, quick_s),
        help=f"run length [s] (default {full}; with --quick {quick_s:g})",
    )


def check_solvers(names: Sequence[str]) -> None:
    """Every name an installed solver, checked before any work (else a :class:`UsageError`).

    The error names the known solvers and how to install a missing one.
    """
    with usage_checks():
        for name in names:
            get_solver(name)
