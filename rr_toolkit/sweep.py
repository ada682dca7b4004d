"""The runner every study runs on: a grid of configurations, its flags, its output folder.

**Executors.**

* ``workers = 1``: runs in this process (deterministic, easiest to debug).
* ``workers = N > 1``: a :class:`concurrent.futures.ProcessPoolExecutor` on this machine.
* ``scheduler = "tcp://HOST:PORT"`` (or a ``distributed.Client``): a Dask distributed cluster,
  through the ``concurrent.futures`` executor Dask's Client provides (``pip install
  'rr-toolkit[dask]'``).

**Flags** (:func:`add_study_arguments`, every study): ``--out DIR``, ``--workers N``,
``--scheduler ADDRESS``, ``--resume``, ``--overwrite``, ``--quick``, ``--seed``,
``--no-progress``.

**The output folder** ``--out DIR`` holds every file a study writes.  For the whole run the
study holds an exclusive lock (``fcntl.flock`` on ``DIR/.lock``, which stays behind, empty but
for the holder's process id): a second run on the same folder stops at once with an error
naming the holder.  The results file ``DIR/NAME.csv`` (``NAME``: the study, :attr:`Sweep.name`)
gets one row per configuration result; every configuration has a key (``run_key``, the first
column) and all rows of one configuration are written with a single ``write`` and a flush.

* Without ``--resume`` an existing non-empty results file is refused unless ``--overwrite``.
* With ``--resume`` the whole existing file is checked before anything is written: the header
  must be this study's, every line one row with the right number of fields, a ``run_key`` of
  one of this run's configurations (no key in two places), and every number, flag and count
  parseable.  Anything else is refused with an error and the file is left byte for byte as it
  was.  Then, and only then, a partial last line a killed run left behind is cut off and the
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
configuration failed, 2 a usage error found before any work.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import contextlib
import contextvars
import csv
import dataclasses
import fcntl
import functools
import importlib
import io
import math
import os
import platform
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, NoReturn

from .errors import InvalidInputError, RRToolkitError
from .progress import progress_bar
from .reporting import NOT_A_COLUMN, column_fields, format_cell
from .solver import get_solver

__all__ = [
    "EXIT_ALL_FAILED",
    "EXIT_OK",
    "EXIT_STATUS_HELP",
    "EXIT_USAGE",
    "LOCK_NAME",
    "NOT_A_COLUMN",
    "QuickDefault",
    "RunRow",
    "TIMING_NOTE",
    "StudyOutput",
    "StudyParser",
    "Sweep",
    "UsageError",
    "add_duration_argument",
    "add_grid_argument",
    "add_study_arguments",
    "check_solvers",
    "columns",
    "config_row",
    "empty_row",
    "machine_label",
    "non_negative_float",
    "non_negative_int",
    "open_output",
    "output_lock",
    "positive_float",
    "positive_int",
    "read_rows",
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
EXIT_STATUS_HELP = (
    "exit status: 0 the study ran (a configuration that failed is a row with status 'error', "
    "listed in the report); 1 every configuration failed; 2 usage error (a bad option or name, "
    "an output folder in use or holding files the study must not touch): nothing was run"
)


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
    """Parse ``argv`` and run ``body(args)``; a :class:`UsageError` is one line, exit 2."""
    token = _PROG.set(parser.prog)
    try:
        args = parser.parse_args(argv)
        if getattr(args, "resume", False) and getattr(args, "overwrite", False):
            raise UsageError("--resume and --overwrite exclude each other")
        _fill_quick_defaults(args)
        return body(args)
    except UsageError as exc:
        return _usage_error(exc)
    finally:
        _PROG.reset(token)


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
    module = importlib.import_module(f"rr_toolkit.studies.{Path(path).stem}")
    return int(module.main())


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
    """Hold the exclusive lock of an output folder (re-entrant within this process)."""
    key = Path(folder).resolve()
    if key in _HELD:
        _HELD[key][1] += 1
        try:
            yield
        finally:
            _HELD[key][1] -= 1
        return
    path = key / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise UsageError(f"cannot open the lock file {path}: {exc.strerror}") from exc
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


def _check_rows(path: Path, text: str, sweep: Sweep) -> set[str]:
    """Every line of ``text`` one row of ``sweep`` (module docstring); returns the keys."""
    columns, checks = sweep.columns, sweep.cell_checks()
    wanted = {sweep.key(c) for c in sweep.configs}
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    done: set[str] = set()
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
            if key not in wanted:
                why = "has no run_key" if not key else f"has run_key {key!r}"
                _refuse(path, f"line {line} {why}, not one of this run's configurations", sweep)
            if key != current and key in done:
                _refuse(path, f"line {line} repeats the run {key!r} written before", sweep)
            for name, cell, check in zip(columns, record, checks, strict=True):
                try:
                    check(cell)
                except ValueError:
                    _refuse(path, f"line {line}: {name} = {cell[:40]!r} does not parse", sweep)
            done.add(key)
            current = key
    except csv.Error as exc:
        _refuse(path, f"line {reader.line_num} is not valid CSV ({exc})", sweep)
    return done


def _existing_runs(path: Path, sweep: Sweep, resume: bool, overwrite: bool) -> tuple[set[str], int]:
    """``(keys done, bytes to keep)`` of the results file; raises :class:`UsageError`.

    ``bytes to keep`` is -1 for "start a new file".
    """
    if not path.exists():
        return set(), -1
    if not path.is_file():
        raise UsageError(f"{path} exists and is not a regular file")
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


def open_output(
    folder: Path, sweep: Sweep, resume: bool = False, overwrite: bool = False
) -> StudyOutput:
    """Create ``folder``, take its lock and check its results file (module docstring).

    Raises :class:`UsageError` (and holds no lock) when the folder or the file is refused.
    """
    folder = _check_folder(folder)
    stack = contextlib.ExitStack()
    stack.enter_context(output_lock(folder))
    try:
        results = folder / f"{sweep.name}.csv"
        done, keep = _existing_runs(results, sweep, resume, overwrite)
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


def _executor(workers: int, scheduler: Any) -> tuple[cf.Executor | None, Callable[[], None]]:
    if scheduler is not None:
        try:
            from distributed import Client
        except ImportError as exc:
            raise UsageError(
                "--scheduler needs Dask distributed; install it with: pip install "
                "'rr-toolkit[dask]'"
            ) from exc
        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
        close = (lambda: None) if client is scheduler else client.close
        return client.get_executor(), close
    if workers > 1:
        pool = cf.ProcessPoolExecutor(max_workers=workers, initializer=_close_inherited_locks)
        return pool, lambda: pool.shutdown(cancel_futures=True)
    return None, lambda: None


def _progress(total: int, desc: str, enabled: bool) -> Any:
    """A bar of runs on stderr (``None`` when disabled or without tqdm), terminal or not."""
    return progress_bar(total, desc, "run", terminal_only=False) if enabled else None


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
    says.  ``max_new_runs`` stops after that many configurations (how tests simulate a kill).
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
        if keep >= 0:
            os.truncate(out, keep)
        with out.open("a" if keep >= 0 else "w", encoding="utf-8", newline="") as handle:
            if keep < 0:
                handle.write(_line(sweep.columns))
                handle.flush()
            bar = _progress(len(todo), _PROG.get(sweep.name), progress)
            _run_into(handle, sweep, todo, workers, scheduler, bar)
        return read_rows(out)


def _run_into(
    handle: Any, sweep: Sweep, todo: Sequence[Any], workers: int, scheduler: Any, bar: Any
) -> None:
    """Map ``sweep.fn`` over ``todo``, each configuration's rows in one write and a flush."""
    columns = sweep.columns

    def write(config: Any, rows: list[Any] | None, error: str | None) -> None:
        key = sweep.key(config)
        if error is not None:
            rows = [sweep.error_row(config, key, error)]
        rows = [dataclasses.replace(row, run_key=key) for row in rows or []]
        lines = [_line([format_cell(getattr(row, n)) for n in columns]) for row in rows]
        handle.write("".join(lines))  # one write per configuration: whole rows only
        handle.flush()
        if bar is not None:
            bar.update(1)

    executor, close = _executor(workers, scheduler)
    try:
        if executor is None:
            for config in todo:
                write(config, *_safe_call(sweep.fn, config))
        else:
            futures = {executor.submit(_safe_call, sweep.fn, c): c for c in todo}
            for future in cf.as_completed(futures):
                write(futures[future], *future.result())
    finally:
        close()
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
) -> int:
    """A study's ``main`` after parsing; returns the exit status (module docstring).

    Opens ``args.out`` (lock, results-file check), runs ``prepare(folder)`` if given (work
    the sweep's configurations share, under the lock), the sweep into ``NAME.csv``, then
    ``write_report(csv, rows)`` and ``plot(csv, rows)``.  ``timing``: a study that times
    (its parser's help ends with :data:`TIMING_NOTE`); the machine is printed first and
    configurations run at once are warned of (:func:`_announce_timing`).
    """
    start = time.perf_counter()
    try:
        output = open_output(args.out, sweep, args.resume, getattr(args, "overwrite", False))
    except UsageError as exc:
        return _usage_error(exc, sweep.name)
    with output:
        if timing:
            _announce_timing(sweep.name, args)
        if prepare is not None:
            prepare(output.folder)
        rows = run_sweep_from_args(sweep, args)
        report = write_report(output.results, rows)
        plot(output.results, rows)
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
