"""The runner every study runs on: a grid of configurations, its flags, its output folder.

**Executors.**

* ``workers = 1``: runs in this process (deterministic, easiest to debug).
* ``workers = N > 1``: a :class:`concurrent.futures.ProcessPoolExecutor` on this machine,
  capped at the cores this process may use (a one-line warning) and at the configurations to
  run.  Its workers die with the study (:mod:`rr_toolkit.runner.study_stop`: SIGKILL of the study
  included) and ignore SIGINT; the study ends them when it is stopped.
* ``scheduler = "tcp://HOST:PORT"`` (or a ``distributed.Client``): a Dask distributed cluster,
  through the ``concurrent.futures`` executor Dask's Client provides (``pip install
  'rr-toolkit[dask]'``).  An address that is none, or a scheduler that does not answer within
  :data:`SCHEDULER_TIMEOUT_S`, is a usage error before the results file is touched.

**Flags** (:func:`add_study_arguments`, every study): ``--out DIR``, ``--workers N``,
``--scheduler ADDRESS``, ``--resume``, ``--overwrite``, ``--quick``, ``--seed``,
``--no-progress``.

**The output folder** ``--out DIR`` holds every file a study writes.  For the whole run the
study holds an exclusive lock (``fcntl.flock`` on ``DIR/.lock``, which stays behind, empty but
for the holder's process id): a second run on the same folder stops at once with an error
naming the holder.  The results file ``DIR/NAME.csv`` (``NAME``: the study, :attr:`Sweep.name`)
gets one row per configuration result; every configuration has a key (``run_key``, the first
column) and all rows of one configuration are written with a single ``write`` (SIGINT and
SIGTERM held back meanwhile).  A write that fails (a full disk) cuts the file back to the rows
before it and ends the study with one line (exit 74).

The results file, the lock and every other destination of the study (:func:`run_study`'s
``outputs``: ``NAME.md``, ``NAME.png`` by default) are checked before the first configuration
runs (:mod:`rr_toolkit.runner.study_files`): none may be a symbolic link, a hard link, a folder or a
device, and a file the study did not write is replaced only with ``--overwrite``.

* Without ``--resume`` an existing non-empty results file is refused unless ``--overwrite``.
* With ``--resume`` the whole existing file is checked before anything is written: the header
  must be this study's, every line one row with the right number of fields, a ``run_key`` of
  one of this run's configurations (no key in two places, no line a copy of another), columns
  that describe the configuration of that key (the configuration's fields read back from the
  row give the same key), and every number, flag and count parseable.  Anything else is
  refused with an error naming the line, and the file is left byte for byte as it was.  Then,
  and only then, a partial last line a killed run left behind is cut off and the
  configurations already present are skipped: a killed study loses at most the runs in flight
  and never duplicates a row.

A run that raises becomes a row with ``status = "error"`` and the message, and the sweep goes
on.  The function mapped must be picklable (a module-level function) and return one row or a
list of rows (dataclass instances of ``row_type``, which must have ``run_key``, ``status`` and
``message`` fields).

**Rows carry their configuration.**  A study writes its configuration's fields once, in its
``Config``; its row type derives from that and from :class:`RunRow`
(``class Row(Config, RunRow)``), so the configuration's fields are columns of its rows, after
``run_key``, ``status``, ``message`` and before the measurements the row adds.  A setting of
the run that is no column (an output folder, a setting every run of the study shares) is
declared with ``dataclasses.field(metadata=NOT_A_COLUMN)``.  :func:`columns` is the header,
:func:`config_row` and :func:`empty_row` build the rows; options whose default depends on
``--quick`` are :func:`add_grid_argument` and :func:`add_duration_argument`.

**Exit status** of a study's ``main`` (:data:`EXIT_STATUS_HELP`): 0 it ran, 1 every
configuration failed (or a worker process died), 2 a usage error found before any work, 74 a
file could not be written,
130 / 143 stopped by SIGINT / SIGTERM (one line each; the rows written stay resumable).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import contextlib
import contextvars
import csv
import dataclasses
import errno
import fcntl
import functools
import importlib
import io
import math
import os
import platform
import stat
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, NoReturn

from rr_toolkit.core.errors import InvalidInputError, RRToolkitError
from rr_toolkit.core.outputs import OutputWriteError
from rr_toolkit.core.progress import progress_bar
from rr_toolkit.qp.solver import get_solver
from rr_toolkit.runner import study_files, study_stop
from rr_toolkit.viz.reporting import NOT_A_COLUMN, column_fields, format_cell

__all__ = [
    "EXIT_ALL_FAILED",
    "EXIT_OK",
    "SCHEDULER_TIMEOUT_S",
    "EXIT_STATUS_HELP",
    "EXIT_STOPPED_HELP",
    "EXIT_USAGE",
    "EXIT_WRITE_FAILED",
    "LOCK_NAME",
    "NOT_A_COLUMN",
    "OWN_ROBOTS",
    "QuickDefault",
    "RobotChoice",
    "RunRow",
    "TIMING_NOTE",
    "StudyOutput",
    "StudyParser",
    "StudyWriteError",
    "WorkerDiedError",
    "Sweep",
    "UsageError",
    "add_duration_argument",
    "add_grid_argument",
    "add_robot_arguments",
    "add_study_arguments",
    "check_solvers",
    "columns",
    "config_row",
    "empty_row",
    "spec_text",
    "machine_label",
    "non_negative_float",
    "non_negative_int",
    "open_output",
    "output_lock",
    "positive_float",
    "positive_int",
    "read_rows",
    "report_destinations",
    "robot_choice",
    "run_as_script",
    "run_study",
    "run_sweep",
    "run_sweep_from_args",
    "study_entry",
    "study_main",
    "study_parser",
    "usage_checks",
]

REQUIRED_FIELDS = ("run_key", "status", "message")
#: The program name errors are printed under (set by :func:`study_main`).
_PROG: contextvars.ContextVar[str] = contextvars.ContextVar("study_prog")
#: The lock file every study holds in its output folder.
LOCK_NAME = ".lock"
EXIT_OK = 0
EXIT_ALL_FAILED = 1
EXIT_USAGE = 2
#: A file of the study could not be written (``EX_IOERR``, as ``rr-toolkit`` gives).
EXIT_WRITE_FAILED = 74
EXIT_STATUS_HELP = (
    "exit status: 0 the study ran (a configuration that failed is a row with status 'error', "
    "listed in the report); 1 every configuration failed, or a worker process died (the rows "
    "written stay); 2 usage error (a bad option or name, "
    "an output folder in use or holding files the study must not touch, a scheduler that does "
    "not answer): nothing was run; 74 a file of the study could not be written (a full disk): "
    "the rows written before stay; 130 / 143 stopped by SIGINT (Ctrl-C) / SIGTERM: the rows "
    "written stay, --resume continues"
)
#: What the exit statuses 130 and 143 mean (part of :data:`EXIT_STATUS_HELP`).
EXIT_STOPPED_HELP = "130 / 143 stopped by SIGINT (Ctrl-C) / SIGTERM"
#: How long ``--scheduler ADDRESS`` may take to answer before it is refused [s].
SCHEDULER_TIMEOUT_S = 5.0


class WorkerDiedError(RRToolkitError):
    """A worker process died under a configuration (killed, out of memory): exit status 1."""


class StudyWriteError(RRToolkitError):
    """A file of the study could not be written (a full disk...): one line, exit status 74."""


class UsageError(InvalidInputError):
    """A bad command line or output folder, found before any work (exit status 2)."""


@contextlib.contextmanager
def usage_checks() -> Iterator[None]:
    """Turn every toolkit error raised inside into a :class:`UsageError` (checks before work)."""
    try:
        yield
    except UsageError:
        raise
    except RRToolkitError as exc:
        raise UsageError(str(exc)) from exc


# ------------------------------------------------------------------------------ the flags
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


@dataclasses.dataclass(frozen=True)
class RobotChoice:
    """The robot and task a study's ``--robot/--frame/--lock-joint/--task`` ask for.

    Attributes:
        spec: the scenario's ``robot`` value (a registered name or a URDF table
            ``{urdf, frame, lock_joints}``), ``None`` when ``--robot`` is not given.
        task: ``position`` or ``pose``, ``None`` when ``--task`` is not given.

    Both ``None`` (:attr:`default`): the study runs its own robots and tasks, as without flags.
    """

    spec: str | dict[str, Any] | None = None
    task: str | None = None

    def __hash__(self) -> int:
        return hash((repr(self.spec), self.task))

    @property
    def default(self) -> bool:
        """Whether no flag was given (the study's own robots and tasks)."""
        return self.spec is None and self.task is None

    def label(self, scenario_task: str = "position") -> str:
        """``ur5_robot (tool0), position task``: the robot's short name, frame and task.

        ``scenario_task``: the task named when ``--task`` is not given (the scenarios').
        """
        from rr_toolkit.model.robot import robot_label

        if self.spec is None:
            robot = "the scenario's robot"
        elif isinstance(self.spec, str):
            robot = self.spec
        else:
            robot = f"{robot_label(self.spec)} ({self.spec['frame']})"
        return f"{robot}, {self.task or scenario_task} task"

    @property
    def key(self) -> str:
        """The part of a run key this choice adds: empty when :attr:`default`."""
        if self.default:
            return ""
        spec = self.spec
        robot = spec if isinstance(spec, str) or spec is None else spec_text(spec)
        return f"robot={robot}/task={self.task or 'scenario'}"

    def overrides(self) -> dict[str, Any]:
        """Keyword arguments of ``Scenario.with_overrides`` (``None`` values: left alone)."""
        return {"robot": self.spec, "task": self.task}


#: No ``--robot`` nor ``--task``: every study runs its own robots and tasks.
OWN_ROBOTS = RobotChoice()


def spec_text(spec: dict[str, Any]) -> str:
    """A URDF table as one line: ``urdf#frame`` plus ``-joint`` per locked joint."""
    locked = "".join(f"-{name}" for name in spec.get("lock_joints") or ())
    return f"{spec['urdf']}#{spec['frame']}{locked}"


def add_robot_arguments(parser: Any) -> None:
    """A study's ``--robot/--frame/--lock-joint`` (the CLI's own parser of them) and ``--task``.

    Read back with :func:`robot_choice`.  Without them the study runs its own robots.
    """
    from rr_toolkit.cli import add_robot_arguments as add_cli_robot_arguments
    from rr_toolkit.loop.scenarios import TASKS

    add_cli_robot_arguments(parser)
    parser.add_argument(
        "--task",
        choices=TASKS,
        help="position (m = 3) or pose (m = 6, n >= 6); default: each scenario's",
    )


def robot_choice(args: argparse.Namespace) -> RobotChoice:
    """The :class:`RobotChoice` of :func:`add_robot_arguments`' flags (checked: exit 2)."""
    from rr_toolkit.cli import robot_from_args

    with usage_checks():
        spec = robot_from_args(args)
        if spec is not None:
            from rr_toolkit.model.robot import load_robot_spec

            load_robot_spec(spec)  # a bad URDF or frame fails here, before any run
    return RobotChoice(spec, args.task)


def check_solvers(names: Sequence[str]) -> None:
    """Every name an installed solver, checked before any work (else a :class:`UsageError`).

    The error names the known solvers and how to install a missing one.
    """
    with usage_checks():
        for name in names:
            get_solver(name)


def study_main(
    parser: argparse.ArgumentParser, argv: Sequence[str] | None, body: Callable[[Any], int]
) -> int:
    """Parse ``argv`` and run ``body(args)``; returns the exit status (:data:`EXIT_STATUS_HELP`).

    Every way it ends is one line on stderr at most: a :class:`UsageError` (exit 2), a file
    that could not be written (:class:`StudyWriteError` or an ``OSError``, exit 74), SIGINT or
    SIGTERM (exit 130 / 143: the rows written stay; the workers are stopped).
    """
    token = _PROG.set(parser.prog)
    try:
        with study_stop.stop_signals():
            args = parser.parse_args(argv)
            if getattr(args, "resume", False) and getattr(args, "overwrite", False):
                raise UsageError("--resume and --overwrite exclude each other")
            _fill_quick_defaults(args)
            return body(args)
    except UsageError as exc:
        return _usage_error(exc)
    except (StudyWriteError, OutputWriteError, OSError) as exc:
        return _failure(exc)
    except WorkerDiedError as exc:
        return _failure(exc, EXIT_ALL_FAILED)
    except (KeyboardInterrupt, study_stop.Stopped) as exc:
        return _stopped(exc)
    finally:
        _PROG.reset(token)


def _failure(exc: BaseException, status: int = EXIT_WRITE_FAILED) -> int:
    """A study that could not go on (a file it could not write): one line on stderr."""
    if isinstance(exc, OSError):
        text = f"{exc.strerror or exc}" + (f": {exc.filename}" if exc.filename else "")
    else:
        text = str(exc)
    with contextlib.suppress(OSError, ValueError):
        print(f"{_PROG.get('study')}: error: {' '.join(text.split())}", file=sys.stderr)
    return status


def _stopped(exc: BaseException) -> int:
    """A study stopped by SIGINT or SIGTERM: one line on stderr, 128 + the signal's number."""
    name = "SIGINT" if isinstance(exc, KeyboardInterrupt) else "SIGTERM"
    with contextlib.suppress(OSError, ValueError):
        print(
            f"{_PROG.get('study')}: stopped by {name}; the rows already written are kept "
            "(--resume continues the run)",
            file=sys.stderr,
        )
    return study_stop.exit_status(exc)


def study_entry(
    build_parser: Callable[[], argparse.ArgumentParser], run: Callable[[Any], int]
) -> Callable[..., int]:
    """A study's ``main(argv=None) -> int``: :func:`study_main` of a new parser and ``run``."""

    def main(argv: Sequence[str] | None = None) -> int:
        """Run the study (``--help`` lists its flags and its exit status)."""
        return study_main(build_parser(), argv, run)

    main.__module__ = run.__module__
    return main


def run_as_script(path: str) -> int:
    """``main()`` of ``rr_toolkit.studies.<stem of path>``: a study file run as a script.

    The study runs from its installed module, not from ``__main__``, so that worker processes
    and Dask workers can import the functions it maps.
    """
    try:
        with study_stop.stop_signals():
            module = importlib.import_module(f"rr_toolkit.studies.{Path(path).stem}")
            return int(module.main())
    except (KeyboardInterrupt, study_stop.Stopped) as exc:  # before the study's own main ran
        return _stopped(exc)


def _usage_error(exc: UsageError, prog: str = "study") -> int:
    """Print ``PROG: error: MESSAGE`` on one line to stderr; return :data:`EXIT_USAGE`."""
    print(f"{_PROG.get(prog)}: error: {' '.join(str(exc).split())}", file=sys.stderr)
    return EXIT_USAGE


# ------------------------------------------------------------------------------ the rows
@dataclasses.dataclass(frozen=True, kw_only=True)
class RunRow:
    """The fields every row starts with; a study's row derives from its ``Config`` and this.

    ``class Row(Config, RunRow)``, declared ``@dataclass(frozen=True, kw_only=True)`` (a
    configuration is frozen; ``kw_only`` lets the row's own fields follow configuration fields
    that have defaults), has the configuration's fields as columns, then its own measurements
    (module docstring).

    Attributes:
        run_key: the configuration's key (:attr:`Sweep.key`; the runner sets it).
        status: ``ok``, ``error`` (the run raised) or a study's own word (``diverged``).
        message: why the run failed (empty when it did not).
    """

    run_key: str
    status: str
    message: str


def columns(row_type: type) -> list[str]:
    """The CSV header of ``row_type``: ``run_key``, then its other fields that are columns.

    Every field is a column but those declared with ``metadata=NOT_A_COLUMN`` (settings of a
    run that its configuration carries and its rows do not show).
    """
    names = [f.name for f in column_fields(row_type)]
    return ["run_key", *[n for n in names if n != "run_key"]]


# ------------------------------------------------------------------------------ the grid
@dataclasses.dataclass
class Sweep:
    """A study's grid: ``fn`` mapped over ``configs``, rows of ``row_type``.

    Attributes:
        fn: module-level function ``config -> row | list[row]``.
        configs: the grid.
        key: ``config -> str``, unique per configuration (stored as ``run_key``).
        row_type: the row dataclass (header = its fields; must have ``run_key``, ``status``,
            ``message``).
        error_row: ``(config, key, message) -> row`` for a run that raised.
        name: the study's name, which names its results file ``NAME.csv`` (default: the
            module of ``fn``, e.g. ``robustness``).
    """

    fn: Callable[[Any], Any]
    configs: Sequence[Any]
    key: Callable[[Any], str]
    row_type: type
    error_row: Callable[[Any, str, str], Any]
    name: str = ""

    def __post_init__(self) -> None:
        names = [f.name for f in dataclasses.fields(self.row_type)]
        missing = [n for n in REQUIRED_FIELDS if n not in names]
        if missing:
            raise InvalidInputError(f"row type {self.row_type.__name__} lacks fields {missing}")
        keys = [self.key(c) for c in self.configs]
        if len(set(keys)) != len(keys):
            duplicate = next(k for k in keys if keys.count(k) > 1)
            raise InvalidInputError(f"sweep configurations share the key {duplicate!r}")
        if not self.name:
            self.name = self.fn.__module__.rsplit(".", 1)[-1]

    @property
    def columns(self) -> list[str]:
        """CSV header: :func:`columns` of :attr:`row_type`."""
        return columns(self.row_type)

    def cell_checks(self) -> list[Callable[[str], object]]:
        """Per column (in :attr:`columns` order), a function that raises on a bad cell."""
        kinds = {f.name: f.type for f in dataclasses.fields(self.row_type)}
        return [_cell_check(kinds[name]) for name in self.columns]


def _check_number(text: str) -> object:
    return text == "" or float(text)


def _check_count(text: str) -> object:
    if text != "" and not float(text).is_integer():
        raise ValueError(f"{text!r} is not a whole number")
    return True


def _check_flag(text: str) -> object:
    if text not in ("True", "False", ""):
        raise ValueError(f"{text!r} is not True or False")
    return True


def _cell_check(annotation: Any) -> Callable[[str], object]:
    name = annotation if isinstance(annotation, str) else getattr(annotation, "__name__", "")
    return {"float": _check_number, "int": _check_count, "bool": _check_flag}.get(name, str)


# ---------------------------------------------------------------------- the output folder
_HELD: dict[Path, list[int]] = {}  # folder -> [lock fd, depth] held by this process


def _close_inherited_locks() -> None:
    """In a forked worker: drop the parent's lock descriptors (the lock dies with the parent)."""
    for fd, _ in _HELD.values():
        with contextlib.suppress(OSError):
            os.close(fd)
    _HELD.clear()


@contextlib.contextmanager
def output_lock(folder: Path) -> Iterator[None]:
    """Hold the exclusive lock of an output folder (re-entrant within this process).

    The lock file is opened without following links and refused when it is not the toolkit's
    (:func:`rr_toolkit.runner.study_files.open_lock`): a user's file is never rewritten.
    """
    key = Path(folder).resolve()
    if key in _HELD:
        _HELD[key][1] += 1
        try:
            yield
        finally:
            _HELD[key][1] -= 1
        return
    path = key / LOCK_NAME
    with usage_checks():
        fd = study_files.open_lock(path)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise UsageError(
            f"{folder} is in use by another run (process {holder} holds {path}); wait for it "
            "to finish or choose another --out"
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    _HELD[key] = [fd, 1]
    try:
        yield
    finally:
        del _HELD[key]
        os.close(fd)  # releases the lock


def _check_folder(folder: Path) -> Path:
    folder = Path(folder)
    if folder.suffix.lower() == ".csv" and not folder.is_dir():
        raise UsageError(
            f"--out is a folder (the study writes its CSV, report and figure inside it), "
            f"got {folder}"
        )
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"--out {folder} exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create the output folder {folder}: {exc.strerror}") from exc
    return folder


def _refuse(path: Path, why: str, sweep: Sweep) -> NoReturn:
    raise UsageError(
        f"cannot resume {path}: {why}; it is not a results file of this {sweep.name} run, so "
        "it was left untouched (choose another --out, or --overwrite to replace it)"
    )


_UNREAD = object()  # a cell that cannot be read back as its configuration field's value


def _read_like(value: Any, cell: str) -> Any:
    """``cell`` read back as a value of ``value``'s type (:func:`format_cell`'s inverse)."""
    try:
        if value is None:
            return None if cell == "" else _UNREAD
        if isinstance(value, bool):
            return {"True": True, "False": False}.get(cell, _UNREAD)
        if isinstance(value, int):
            return int(cell)
        if isinstance(value, float):
            return math.nan if cell == "" else float(cell)
        if isinstance(value, str):
            return cell
    except ValueError:
        pass
    return _UNREAD


def _key_of_row(sweep: Sweep, config: Any, record: list[str]) -> str | None:
    """The run key of the configuration ``record``'s columns describe (``None``: none does).

    ``config`` is the configuration of the row's ``run_key``; the columns named as its fields
    replace them (a row may show a setting its run does not use, such as 0 for a step count
    that does not apply, as long as the key stays the same).
    """
    if not dataclasses.is_dataclass(config) or isinstance(config, type):
        return str(record[0])
    index = {name: i for i, name in enumerate(sweep.columns)}
    changes: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        if f.name not in index or f.name in REQUIRED_FIELDS or not f.init:
            continue
        value, cell = getattr(config, f.name), record[index[f.name]]
        if format_cell(value) != cell:
            changes[f.name] = _read_like(value, cell)
    if not changes:
        return str(record[0])
    if _UNREAD in changes.values():
        return None
    try:
        return str(sweep.key(dataclasses.replace(config, **changes)))
    except Exception:  # noqa: BLE001 - a configuration that cannot be built is none of the grid's
        return None


def _check_record(
    path: Path,
    line: int,
    record: list[str],
    sweep: Sweep,
    checks: Sequence[Callable[[str], object]],
    config: Any,
) -> None:
    """The cells of one row parse and describe the configuration of its run key."""
    for name, cell, check in zip(sweep.columns, record, checks, strict=True):
        try:
            check(cell)
        except ValueError:
            _refuse(path, f"line {line}: {name} = {cell[:40]!r} does not parse", sweep)
    described = _key_of_row(sweep, config, record)
    if described != record[0]:
        shown = f"the run {described!r}" if described else "no configuration of this run"
        _refuse(
            path,
            f"line {line}: its columns describe {shown}, which contradicts its run_key "
            f"{record[0]!r}",
            sweep,
        )


def _check_rows(path: Path, text: str, sweep: Sweep) -> set[str]:
    """Every line of ``text`` one row of ``sweep`` (module docstring); returns the keys."""
    columns, checks = sweep.columns, sweep.cell_checks()
    configs = {sweep.key(c): c for c in sweep.configs}
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    done: set[str] = set()
    seen: dict[tuple[str, ...], int] = {}  # row -> the line it was first on
    expected_line = 2  # one row per line: a quoted newline is not this study's
    current = None
    try:
        if next(reader, None) != columns:
            _refuse(path, "its header is not this study's", sweep)
        for record in reader:
            line = reader.line_num
            if line != expected_line:
                _refuse(path, f"a field spans lines {expected_line}-{line}", sweep)
            expected_line += 1
            if len(record) != len(columns):
                _refuse(path, f"line {line} has {len(record)} fields, not {len(columns)}", sweep)
            key = record[0]
            if key not in configs:
                why = "has no run_key" if not key else f"has run_key {key!r}"
                _refuse(path, f"line {line} {why}, not one of this run's configurations", sweep)
            if key != current and key in done:
                _refuse(path, f"line {line} repeats the run {key!r} written before", sweep)
            first = seen.setdefault(tuple(record), line)
            if first != line:
                _refuse(path, f"line {line} is a copy of line {first}", sweep)
            _check_record(path, line, record, sweep, checks, configs[key])
            done.add(key)
            current = key
    except csv.Error as exc:
        _refuse(path, f"line {reader.line_num} is not valid CSV ({exc})", sweep)
    return done


def _existing_runs(path: Path, sweep: Sweep, resume: bool, overwrite: bool) -> tuple[set[str], int]:
    """``(keys done, bytes to keep)`` of the results file; raises :class:`UsageError`.

    ``bytes to keep`` is -1 for "start a new file".
    """
    with usage_checks():
        if study_files.check_private_file(path, "the results file") is None:
            return set(), -1
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise UsageError(f"cannot read {path}: {exc.strerror}") from exc
    header = (",".join(sweep.columns)).encode()
    partial = b"\n" not in data and header.startswith(data)  # killed while writing the header
    if not data or partial or data.rstrip(b"\r\n") == header:
        return set(), -1  # empty, or this sweep's header alone: a run killed before its first row
    if not resume:
        if overwrite:
            return set(), -1
        raise UsageError(
            f"{path} already holds results; --resume continues them, --overwrite replaces them"
        )
    keep = data.rfind(b"\n") + 1  # a partial last line (a killed run) is cut, after the check
    if keep == 0:
        _refuse(path, "it holds no complete line", sweep)
    try:
        text = data[:keep].decode("utf-8")
    except UnicodeDecodeError:
        _refuse(path, "it is not UTF-8 text", sweep)
    return _check_rows(path, text, sweep), keep


@dataclasses.dataclass
class StudyOutput:
    """An open output folder: its lock held, its results file checked (:func:`open_output`).

    Attributes:
        folder: the ``--out`` folder.
        results: the results file ``folder/NAME.csv``.
        done: run keys already in the results file (``--resume``).
        keep: bytes of the results file to keep (-1: start a new file).
    """

    folder: Path
    results: Path
    done: set[str]
    keep: int
    _lock: contextlib.ExitStack

    def __enter__(self) -> StudyOutput:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Release the folder's lock."""
        self._lock.close()


def report_destinations(sweep: Sweep) -> tuple[str, ...]:
    """The files a study writes besides its results file, by default: ``NAME.md``, ``NAME.png``."""
    return (f"{sweep.name}.md", f"{sweep.name}.png")


def open_output(
    folder: Path,
    sweep: Sweep,
    resume: bool = False,
    overwrite: bool = False,
    outputs: Sequence[str] = (),
) -> StudyOutput:
    """Create ``folder``, take its lock, check its results file and its other ``outputs``.

    ``outputs`` are the other files (and folders: names ending in ``/``) the study writes in
    ``folder``; each is checked (:func:`rr_toolkit.runner.study_files.check_destinations`: never a
    link, never a file the study did not write unless ``overwrite``) and the folders are
    created.  Raises :class:`UsageError` (and holds no lock) when anything is refused.
    """
    folder = _check_folder(folder)
    stack = contextlib.ExitStack()
    stack.enter_context(output_lock(folder))
    try:
        results = folder / f"{sweep.name}.csv"
        done, keep = _existing_runs(results, sweep, resume, overwrite)
        with usage_checks():
            study_files.check_destinations(folder, sweep.name, outputs, overwrite=overwrite)
            study_files.create_folders(folder, sweep.name, outputs)
    except BaseException:
        stack.close()
        raise
    return StudyOutput(folder, results, done, keep, stack)


# ------------------------------------------------------------------------------ running
def _safe_call(fn: Callable[[Any], Any], config: Any) -> tuple[list[Any] | None, str | None]:
    """Run ``fn(config)`` in the worker; an exception comes back as its message."""
    try:
        out = fn(config)
    except Exception as exc:  # noqa: BLE001 - a failed run becomes an error row, by design
        frame = traceback.extract_tb(exc.__traceback__)[-1]
        where = f"{Path(frame.filename).name}:{frame.lineno}"
        return None, f"{type(exc).__name__}: {exc} (at {where})".replace("\n", " ")
    rows = list(out) if isinstance(out, (list, tuple)) else [out]
    return rows, None


def _line(cells: Sequence[str]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(cells)
    return buffer.getvalue()


def read_rows(path: Path) -> list[dict[str, str]]:
    """The complete rows of a sweep CSV as dicts (a partial last line is not read)."""
    data = Path(path).read_bytes()
    text = data[: data.rfind(b"\n") + 1].decode("utf-8")
    return list(csv.DictReader(io.StringIO(text, newline="")))


def _cores() -> int:
    """The cores this process may run on (its CPU affinity where the system tells it)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def _worker_count(workers: int, configs: int) -> int:
    """``workers`` capped at the cores (with a one-line warning) and at the configurations."""
    cores = _cores()
    if workers > cores:
        print(
            f"{_PROG.get('study')}: warning: --workers {workers} capped at {cores}, the cores "
            "this process may use (more workers than cores only compete for them)",
            file=sys.stderr,
        )
    return max(1, min(workers, cores, configs))


def _client(scheduler: Any) -> Any:
    """A Dask ``Client`` of ``scheduler`` (an address or a client), checked to answer.

    Raises :class:`UsageError` for an address that is not one, or a scheduler that does not
    answer within :data:`SCHEDULER_TIMEOUT_S`.
    """
    try:
        from distributed import Client
        from distributed.comm import registry
        from distributed.comm.addressing import parse_address
    except ImportError as exc:
        raise UsageError(
            "--scheduler needs Dask distributed; install it with: pip install 'rr-toolkit[dask]'"
        ) from exc
    if isinstance(scheduler, Client):
        return scheduler
    text = str(scheduler)
    try:
        scheme, _ = parse_address(text, strict=True)
    except ValueError:
        scheme = ""
    schemes = sorted(registry.backends)
    if scheme not in schemes:
        raise UsageError(
            f"--scheduler {text!r} is not a scheduler address; give SCHEME://HOST:PORT with "
            f"SCHEME one of: {', '.join(schemes)} (e.g. tcp://10.0.0.5:8786)"
        )
    try:
        return Client(text, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise UsageError(
            f"--scheduler {text}: no Dask scheduler could be reached (the wait is at most "
            f"{SCHEDULER_TIMEOUT_S:g} s): {' '.join(str(exc).split())[:120]}"
        ) from None


def _executor(workers: int, scheduler: Any) -> tuple[cf.Executor | None, Callable[[bool], None]]:
    """The executor of a sweep and ``close(stopped)``, which ends its workers when stopped."""
    if scheduler is not None:
        client = _client(scheduler)
        own = client is not scheduler
        return client.get_executor(), lambda stopped: client.close() if own else None
    if workers > 1:
        pool = cf.ProcessPoolExecutor(
            max_workers=workers,
            initializer=study_stop.start_worker,
            initargs=(os.getpid(), _close_inherited_locks),
        )

        def close(stopped: bool) -> None:
            if stopped:
                study_stop.stop_workers(pool)
            else:
                pool.shutdown(cancel_futures=True)

        return pool, close
    return None, lambda stopped: None


def _progress(total: int, desc: str, enabled: bool) -> Any:
    """A bar of runs on stderr, only on a terminal (``None`` otherwise, or without tqdm)."""
    return progress_bar(total, desc, "run", leave=True) if enabled else None


class _Results:
    """The results file, open for appending rows: whole rows only, the previous rows kept.

    Opened without following links (the file was checked to be a regular file of one link);
    a row that cannot be written (a full disk) is cut off again and becomes a
    :class:`StudyWriteError` naming the file and how many rows it holds.
    """

    def __init__(self, path: Path, keep: int) -> None:
        self.path = path
        flags = os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC
        self.fd = os.open(path, flags, 0o666)
        info = os.fstat(self.fd)
        if not stat.S_ISREG(info.st_mode) or info.st_nlink > 1:
            os.close(self.fd)
            raise UsageError(f"the results file {path} changed into a link or a special file")
        os.ftruncate(self.fd, max(keep, 0))
        self.size = os.lseek(self.fd, 0, os.SEEK_END)

    def write(self, text: str) -> None:
        """Append ``text`` (whole lines) in full, or leave the file as it was."""
        data = text.encode("utf-8")
        try:
            with study_stop.deferred_signals():
                done = 0
                while done < len(data):
                    done += os.write(self.fd, data[done:])
        except BaseException as exc:
            # A stop signal another thread took can still land between two partial writes:
            # cut the file back to its whole rows either way.
            with contextlib.suppress(OSError):
                os.ftruncate(self.fd, self.size)
            if not isinstance(exc, OSError):
                raise
            what = errno.errorcode.get(exc.errno or 0, "error")
            raise StudyWriteError(
                f"cannot write a row to {self.path}: {exc.strerror or what}; the rows written "
                "before stay as they were (--resume continues once there is room)"
            ) from None
        self.size += len(data)

    def close(self) -> None:
        """Close the file."""
        os.close(self.fd)


def run_sweep(
    sweep: Sweep,
    out: Path,
    *,
    workers: int = 1,
    scheduler: Any = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
    max_new_runs: int | None = None,
) -> list[dict[str, str]]:
    """Run the configurations not yet in the results file ``out``; return all its rows.

    ``out`` is the CSV; its folder is locked and the file checked as the module docstring
    says.  ``workers`` is capped at the cores (a warning) and at the configurations to run; a
    ``scheduler`` is checked to answer, all before the file is touched.  ``max_new_runs``
    stops after that many configurations (how tests simulate a kill).
    """
    if workers < 1:
        raise UsageError(f"workers must be >= 1, got {workers}")
    out = Path(out)
    folder = _check_folder(out.parent)
    with output_lock(folder):
        done, keep = _existing_runs(out, sweep, resume, overwrite)
        todo = [c for c in sweep.configs if sweep.key(c) not in done]
        if max_new_runs is not None:
            todo = todo[:max_new_runs]
        workers = _worker_count(workers, len(todo)) if scheduler is None else workers
        executor, close = _executor(workers, scheduler)
        stopped = True
        try:
            results = _Results(out, keep)
            try:
                if keep < 0:
                    results.write(_line(sweep.columns))
                bar = _progress(len(todo), _PROG.get(sweep.name), progress)
                _run_into(results, sweep, todo, executor, bar)
            except BrokenProcessPool:
                raise WorkerDiedError(
                    f"a worker process died under a configuration (killed from outside or out "
                    f"of memory); the rows written stay in {out} (--resume runs the rest)"
                ) from None
            finally:
                results.close()
            stopped = False
        finally:
            close(stopped)
        return read_rows(out)


def _run_into(
    results: _Results, sweep: Sweep, todo: Sequence[Any], executor: cf.Executor | None, bar: Any
) -> None:
    """Map ``sweep.fn`` over ``todo``, each configuration's rows in one write."""
    columns = sweep.columns

    def write(config: Any, rows: list[Any] | None, error: str | None) -> None:
        key = sweep.key(config)
        if error is not None:
            rows = [sweep.error_row(config, key, error)]
        rows = [dataclasses.replace(row, run_key=key) for row in rows or []]
        lines = [_line([format_cell(getattr(row, n)) for n in columns]) for row in rows]
        results.write("".join(lines))  # one write per configuration: whole rows
        if bar is not None:
            bar.update(1)

    try:
        if executor is None:
            for config in todo:
                write(config, *_safe_call(sweep.fn, config))
        else:
            futures = {executor.submit(_safe_call, sweep.fn, c): c for c in todo}
            for future in cf.as_completed(futures):
                write(futures[future], *future.result())
    finally:
        if bar is not None:
            bar.close()


def run_sweep_from_args(sweep: Sweep, args: Any) -> list[dict[str, str]]:
    """:func:`run_sweep` into ``args.out/NAME.csv`` with :func:`add_study_arguments`' flags."""
    return run_sweep(
        sweep,
        Path(args.out) / f"{sweep.name}.csv",
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        overwrite=getattr(args, "overwrite", False),
        progress=not args.no_progress,
    )


def config_row(row_type: type, config: Any, **values: Any) -> Any:
    """A row of ``row_type`` for ``config``'s run, ``values`` set.

    The fields the configuration (a dataclass) has under the same names are copied from it
    (all of them when the row type derives from the configuration's: module docstring);
    ``run_key`` (the sweep sets it) and ``message`` start empty.
    """
    names = {f.name for f in dataclasses.fields(row_type)}
    row: dict[str, Any] = {"run_key": "", "message": ""}
    if dataclasses.is_dataclass(config):
        row.update(
            (f.name, getattr(config, f.name)) for f in dataclasses.fields(config) if f.name in names
        )
    row.update(values)
    return row_type(**row)


def empty_row(row_type: type, key: str, message: str, config: Any = None, **values: Any) -> Any:
    """The row of a configuration that raised: status ``error`` and the message.

    Every field starts as NaN; fields the configuration (a dataclass) has under the same name are
    copied from it, so the row still says which run failed; ``values`` set the rest.
    """
    is_config = dataclasses.is_dataclass(config)
    shared = {f.name for f in dataclasses.fields(config)} if is_config else set()
    blank = {f.name: math.nan for f in dataclasses.fields(row_type) if f.name not in shared}
    values.update(run_key=key, status="error", message=message)
    return config_row(row_type, config, **{**blank, **values})


def run_study(
    sweep: Sweep,
    args: Any,
    write_report: Callable[[Path, list[dict[str, str]]], Path],
    plot: Callable[[Path, list[dict[str, str]]], Any],
    *,
    prepare: Callable[[Path], Any] | None = None,
    timing: bool = False,
    outputs: Sequence[str] | None = None,
) -> int:
    """A study's ``main`` after parsing; returns the exit status (module docstring).

    Opens ``args.out`` (lock, results-file check, every destination in ``outputs`` checked:
    default :func:`report_destinations`), runs ``prepare(folder)`` if given (work the sweep's
    configurations share, under the lock), the sweep into ``NAME.csv``, then
    ``write_report(csv, rows)`` and ``plot(csv, rows)`` (the destinations checked again
    first, and recorded as the study's once written).  ``timing``: a study that times (its
    parser's help ends with :data:`TIMING_NOTE`); the machine is printed first and
    configurations run at once are warned of (:func:`_announce_timing`).
    """
    start = time.perf_counter()
    names = tuple(report_destinations(sweep) if outputs is None else outputs)
    overwrite = bool(getattr(args, "overwrite", False))
    try:
        output = open_output(args.out, sweep, args.resume, overwrite, names)
    except UsageError as exc:
        return _usage_error(exc, sweep.name)
    with output:
        if timing:
            _announce_timing(sweep.name, args)
        if prepare is not None:
            prepare(output.folder)
        rows = run_sweep_from_args(sweep, args)
        write = _recorded(output.folder, sweep.name, names, overwrite)
        report = write(lambda: write_report(output.results, rows))
        write(lambda: plot(output.results, rows))
    failed = sum(r["status"] == "error" for r in rows)
    print(
        f"{len(rows)} rows ({failed} failed) in {time.perf_counter() - start:.1f} s -> "
        f"{output.results}, {report}"
    )
    if rows and failed == len(rows):
        prog = _PROG.get(sweep.name)
        print(f"{prog}: every configuration failed (see {report})", file=sys.stderr)
        return EXIT_ALL_FAILED
    return EXIT_OK


def _recorded(
    folder: Path, study: str, names: Sequence[str], overwrite: bool
) -> Callable[[Callable[[], Any]], Any]:
    """``write(writer)``: check the destinations again, run ``writer()``, record its files.

    A refusal or an ``OSError`` becomes a :class:`StudyWriteError` (the rows are kept).
    """

    def write(writer: Callable[[], Any]) -> Any:
        try:
            study_files.check_destinations(folder, study, names, overwrite=overwrite)
            value = writer()
            study_files.record_written(folder, study, names)
        except (RRToolkitError, OSError) as exc:  # a refusal, OutputWriteError, a full disk
            text = _os_text(exc) if isinstance(exc, OSError) else str(exc)
            raise StudyWriteError(
                f"{text}; the rows are kept in {folder / (study + '.csv')}: fix it and rerun "
                "with --resume to write the report"
            ) from None
        return value

    return write


def _os_text(exc: OSError) -> str:
    where = f" {exc.filename}" if exc.filename else ""
    return f"cannot write{where}: {exc.strerror or exc}"


# ------------------------------------------------------------------------ studies that time
#: The help text of a study that times (its parser's description ends with it).
TIMING_NOTE = (
    " --workers N > 1 (or --scheduler) is accepted with a warning: configurations timed at "
    "once compete for the cores, so absolute figures are perturbed; use --workers 1 for "
    "figures to report."
)


@functools.cache
def machine_label() -> str:
    """Where this process runs: CPU, cores, Python, NumPy and Pinocchio versions."""
    import numpy as np
    import pinocchio as pin

    return (
        f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} "
        f"{platform.python_version()}, numpy {np.__version__}, pinocchio {pin.__version__}"
    )


def _announce_timing(prog: str, args: Any) -> None:
    """What a study that times prints under the lock, before the sweep (:func:`run_study`).

    The machine on stdout, and a one-line warning on stderr when ``args`` runs configurations
    at once (``--workers`` > 1 or ``--scheduler``).
    """
    print(f"machine: {machine_label()}")
    workers, scheduler = getattr(args, "workers", 1), getattr(args, "scheduler", None)
    if workers > 1 or scheduler:
        where = f"--scheduler {scheduler}" if scheduler else f"--workers {workers}"
        print(
            f"{prog}: warning: {where} times configurations at once; they compete for "
            f"cores and caches ({os.cpu_count()} cores here), so absolute figures are "
            "perturbed: use --workers 1 for figures to report",
            file=sys.stderr,
        )
