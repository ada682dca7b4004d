"""A study's ``main``: parse its flags, open its output folder, run its sweep, write its report.

:func:`study_entry` makes a study's ``main(argv=None) -> int`` (:func:`study_main` around
:func:`run_study` or the study's own body); :func:`run_as_script` runs a study file as a
script.  :func:`open_output` opens the ``--out`` folder: its lock held, its results file and
every other destination of the study (``NAME.md``, ``NAME.png`` by default:
:func:`report_destinations`) checked before the first configuration runs
(:mod:`rr_toolkit.runner.study_files`, :mod:`rr_toolkit.runner.results_file`).  Every way a
study ends is its exit status (:mod:`rr_toolkit.runner.exit_status`) and one line on stderr
at most.  A study that times says so in its help (:data:`TIMING_NOTE`) and prints the machine
first (:func:`machine_label`).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import importlib
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rr_toolkit.core.errors import RRToolkitError
from rr_toolkit.core.outputs import OutputWriteError
from rr_toolkit.runner import study_files, study_stop
from rr_toolkit.runner.exit_status import (
    EXIT_ALL_FAILED,
    EXIT_OK,
    EXIT_USAGE,
    EXIT_WRITE_FAILED,
    StudyWriteError,
    UsageError,
    WorkerDiedError,
    program_name,
    study_program,
    usage_checks,
)
from rr_toolkit.runner.flags import parse_study_args
from rr_toolkit.runner.results_file import existing_runs
from rr_toolkit.runner.study_files import check_folder, output_lock
from rr_toolkit.runner.sweep import Sweep, run_sweep_from_args

__all__ = [
    "TIMING_NOTE",
    "StudyOutput",
    "machine_label",
    "open_output",
    "report_destinations",
    "run_as_script",
    "run_study",
    "study_entry",
    "study_main",
]


def study_main(
    parser: argparse.ArgumentParser, argv: Sequence[str] | None, body: Callable[[Any], int]
) -> int:
    """Parse ``argv`` and run ``body(args)``; returns the exit status (:data:`EXIT_STATUS_HELP`).

    Every way it ends is one line on stderr at most: a :class:`UsageError` (exit 2), a file
    that could not be written (:class:`StudyWriteError` or an ``OSError``, exit 74), SIGINT or
    SIGTERM (exit 130 / 143: the rows written stay; the workers are stopped).
    """
    with study_program(parser.prog):
        try:
            with study_stop.stop_signals():
                return body(parse_study_args(parser, argv))
        except UsageError as exc:
            return _usage_error(exc)
        except (StudyWriteError, OutputWriteError, OSError) as exc:
            return _failure(exc)
        except WorkerDiedError as exc:
            return _failure(exc, EXIT_ALL_FAILED)
        except (KeyboardInterrupt, study_stop.Stopped) as exc:
            return _stopped(exc)


def _failure(exc: BaseException, status: int = EXIT_WRITE_FAILED) -> int:
    """A study that could not go on (a file it could not write): one line on stderr."""
    if isinstance(exc, OSError):
        text = f"{exc.strerror or exc}" + (f": {exc.filename}" if exc.filename else "")
    else:
        text = str(exc)
    with contextlib.suppress(OSError, ValueError):
        print(f"{program_name()}: error: {' '.join(text.split())}", file=sys.stderr)
    return status


def _stopped(exc: BaseException) -> int:
    """A study stopped by SIGINT or SIGTERM: one line on stderr, 128 + the signal's number."""
    name = "SIGINT" if isinstance(exc, KeyboardInterrupt) else "SIGTERM"
    with contextlib.suppress(OSError, ValueError):
        print(
            f"{program_name()}: stopped by {name}; the rows already written are kept "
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
    print(f"{program_name(prog)}: error: {' '.join(str(exc).split())}", file=sys.stderr)
    return EXIT_USAGE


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
    folder = check_folder(folder)
    stack = contextlib.ExitStack()
    stack.enter_context(output_lock(folder))
    try:
        results = folder / f"{sweep.name}.csv"
        done, keep = existing_runs(results, sweep, resume, overwrite)
        with usage_checks():
            study_files.check_destinations(folder, sweep.name, outputs, overwrite=overwrite)
            study_files.create_folders(folder, sweep.name, outputs)
    except BaseException:
        stack.close()
        raise
    return StudyOutput(folder, results, done, keep, stack)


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
        prog = program_name(sweep.name)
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
