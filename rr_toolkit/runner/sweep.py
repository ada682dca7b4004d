"""A study's grid and its rows: a function mapped over configurations, one results file.

:class:`Sweep` is the grid; :func:`run_sweep` runs the configurations not yet in the results
file (:mod:`rr_toolkit.runner.results_file`: checked, whole rows appended) inside the locked
output folder (:mod:`rr_toolkit.runner.study_files`), on this process, a process pool or a Dask
cluster (:mod:`rr_toolkit.runner.executors`).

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
:func:`config_row` and :func:`empty_row` build the rows.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.core.progress import progress_bar
from rr_toolkit.runner.executors import open_executor, worker_count
from rr_toolkit.runner.exit_status import UsageError, WorkerDiedError, program_name
from rr_toolkit.runner.results_file import (
    REQUIRED_FIELDS,
    ResultsFile,
    cell_checks,
    csv_line,
    existing_runs,
    read_rows,
)
from rr_toolkit.runner.study_files import check_folder, output_lock
from rr_toolkit.viz.reporting import NOT_A_COLUMN, column_fields, format_cell

__all__ = [
    "NOT_A_COLUMN",
    "RunRow",
    "Sweep",
    "columns",
    "config_row",
    "empty_row",
    "run_sweep",
    "run_sweep_from_args",
]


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
        return cell_checks(self.row_type, self.columns)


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


def _progress(total: int, desc: str, enabled: bool) -> Any:
    """A bar of runs on stderr, only on a terminal (``None`` otherwise, or without tqdm)."""
    return progress_bar(total, desc, "run", leave=True) if enabled else None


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
    folder = check_folder(out.parent)
    with output_lock(folder):
        done, keep = existing_runs(out, sweep, resume, overwrite)
        todo = [c for c in sweep.configs if sweep.key(c) not in done]
        if max_new_runs is not None:
            todo = todo[:max_new_runs]
        workers = worker_count(workers, len(todo)) if scheduler is None else workers
        executor, close = open_executor(workers, scheduler)
        stopped = True
        try:
            results = ResultsFile(out, keep)
            try:
                if keep < 0:
                    results.write(csv_line(sweep.columns))
                bar = _progress(len(todo), program_name(sweep.name), progress)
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
    results: ResultsFile, sweep: Sweep, todo: Sequence[Any], executor: cf.Executor | None, bar: Any
) -> None:
    """Map ``sweep.fn`` over ``todo``, each configuration's rows in one write."""
    columns = sweep.columns

    def write(config: Any, rows: list[Any] | None, error: str | None) -> None:
        key = sweep.key(config)
        if error is not None:
            rows = [sweep.error_row(config, key, error)]
        rows = [dataclasses.replace(row, run_key=key) for row in rows or []]
        lines = [csv_line([format_cell(getattr(row, n)) for n in columns]) for row in rows]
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
