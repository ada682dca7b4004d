"""The sweep runner shared by every study: a grid of configurations mapped over an executor.

* ``workers = 1``: runs in this process (deterministic, easiest to debug).
* ``workers = N > 1``: a :class:`concurrent.futures.ProcessPoolExecutor` on this machine.
* ``scheduler = "tcp://HOST:PORT"`` (or a ``distributed.Client``): a Dask distributed cluster,
  through the ``concurrent.futures`` executor Dask's Client provides (``pip install
  'rr-toolkit[dask]'``).

Results stream to the CSV as they finish.  Every configuration has a key (``run_key``, the
CSV's first column); all rows of one configuration are written with a single ``write`` and a
flush, and a partial last line left by a crash is cut off when the file is reopened, so a rerun
with ``resume=True`` skips exactly the keys already present: a killed sweep loses at most the
runs in flight and never duplicates a row.  A run that raises becomes a row with
``status = "error"`` and the message, and the sweep goes on.

The function mapped must be picklable (a module-level function) and return one row or a list
of rows (dataclass instances of ``row_type``, which must have ``run_key``, ``status`` and
``message`` fields).
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import dataclasses
import io
import math
import traceback
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from .errors import InvalidInputError, RRToolkitError

__all__ = [
    "Sweep",
    "add_study_arguments",
    "empty_row",
    "read_rows",
    "run_study",
    "run_sweep",
    "run_sweep_from_args",
]

REQUIRED_FIELDS = ("run_key", "status", "message")


def _format(value: Any) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    if isinstance(value, bool):
        return str(value)
    return str(value)


def _row_line(row: Any, names: Sequence[str]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer).writerow([_format(getattr(row, n)) for n in names])
    return buffer.getvalue()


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


def read_rows(path: Path) -> list[dict[str, str]]:
    """The rows of a sweep CSV as dicts (after cutting a partial last line)."""
    _repair(path)
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _repair(path: Path) -> None:
    """Cut off a last line that a crash left without its newline."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        cut = data.rfind(b"\n") + 1
        with path.open("r+b") as handle:
            handle.truncate(cut)


@dataclasses.dataclass
class Sweep:
    """A study's grid: ``fn`` mapped over ``configs``, rows of ``row_type`` into ``out``.

    Attributes:
        fn: module-level function ``config -> row | list[row]``.
        configs: the grid.
        key: ``config -> str``, unique per configuration (stored as ``run_key``).
        row_type: the row dataclass (header = its fields; must have ``run_key``, ``status``,
            ``message``).
        error_row: ``(config, key, message) -> row`` for a run that raised.
    """

    fn: Callable[[Any], Any]
    configs: Sequence[Any]
    key: Callable[[Any], str]
    row_type: type
    error_row: Callable[[Any, str, str], Any]

    def __post_init__(self) -> None:
        names = [f.name for f in dataclasses.fields(self.row_type)]
        missing = [n for n in REQUIRED_FIELDS if n not in names]
        if missing:
            raise InvalidInputError(f"row type {self.row_type.__name__} lacks fields {missing}")
        keys = [self.key(c) for c in self.configs]
        if len(set(keys)) != len(keys):
            duplicate = next(k for k in keys if keys.count(k) > 1)
            raise InvalidInputError(f"sweep configurations share the key {duplicate!r}")

    @property
    def columns(self) -> list[str]:
        """CSV header: ``run_key`` first, then the other fields in order."""
        names = [f.name for f in dataclasses.fields(self.row_type)]
        return ["run_key", *[n for n in names if n != "run_key"]]


def _executor(workers: int, scheduler: Any) -> tuple[cf.Executor | None, Callable[[], None]]:
    if scheduler is not None:
        try:
            from distributed import Client
        except ImportError as exc:
            raise RRToolkitError(
                "--scheduler needs Dask distributed; install it with: pip install "
                "'rr-toolkit[dask]'"
            ) from exc
        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
        close = (lambda: None) if client is scheduler else client.close
        return client.get_executor(), close
    if workers > 1:
        pool = cf.ProcessPoolExecutor(max_workers=workers)
        return pool, lambda: pool.shutdown(cancel_futures=True)
    return None, lambda: None


def run_sweep(
    sweep: Sweep,
    out: Path,
    *,
    workers: int = 1,
    scheduler: Any = None,
    resume: bool = False,
    progress: bool = True,
    max_new_runs: int | None = None,
) -> list[dict[str, str]]:
    """Run the configurations not yet in ``out`` and stream their rows; return all rows.

    Without ``resume`` an existing ``out`` is replaced.  ``max_new_runs`` stops after that many
    configurations have been written (how the tests simulate a killed sweep).
    """
    if workers < 1:
        raise InvalidInputError(f"workers must be >= 1, got {workers}")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    columns = sweep.columns
    done: set[str] = set()
    if resume and out.exists():
        _repair(out)
        with out.open(newline="") as existing:
            reader = csv.reader(existing)
            header = next(reader, None)
            if header is not None and header != columns:
                raise InvalidInputError(
                    f"cannot resume {out}: its columns differ from this study's ({header[:4]}...)"
                )
            done = {row[0] for row in reader if row}
        mode = "a" if header is not None else "w"
    else:
        mode = "w"
    todo = [c for c in sweep.configs if sweep.key(c) not in done]
    if max_new_runs is not None:
        todo = todo[:max_new_runs]
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), desc=out.stem, unit="run", dynamic_ncols=True)
        except ImportError:
            bar = None
    with out.open(mode, newline="") as handle:
        if mode == "w":
            handle.write(_row_line_header(columns))
            handle.flush()

        def write(config: Any, rows: list[Any] | None, error: str | None) -> None:
            key = sweep.key(config)
            if error is not None:
                rows = [sweep.error_row(config, key, error)]
            lines = []
            for row in rows or []:
                row = dataclasses.replace(row, run_key=key)
                lines.append(_row_line(row, columns))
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
    return read_rows(out)


def _row_line_header(columns: Iterable[str]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer).writerow(list(columns))
    return buffer.getvalue()


def add_study_arguments(parser: Any, default_out: str) -> None:
    """The options every study takes: --seed, --out, --workers, --scheduler, --resume, --quick."""
    parser.add_argument("--seed", type=int, default=0, help="base seed of the study (default 0)")
    parser.add_argument(
        "--out", type=Path, default=Path(default_out), help=f"output CSV (default {default_out})"
    )
    parser.add_argument(
        "--workers", type=int, default=1, help="worker processes on this machine (default 1)"
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on a Dask distributed cluster at ADDRESS (e.g. tcp://10.0.0.5:8786)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="keep the rows already in --out, run the rest"
    )
    parser.add_argument("--quick", action="store_true", help="a small grid for a smoke run")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run_sweep_from_args(sweep: Sweep, args: Any) -> list[dict[str, str]]:
    """:func:`run_sweep` with the options :func:`add_study_arguments` parsed into ``args``."""
    return run_sweep(
        sweep,
        args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        progress=not args.no_progress,
    )


def empty_row(row_type: type, key: str, message: str, config: Any = None, **values: Any) -> Any:
    """The row of a configuration that raised: status ``error`` and the message.

    Every field starts as NaN; fields the configuration (a dataclass) has under the same name are
    copied from it, so the row still says which run failed; ``values`` set the rest.
    """
    row: dict[str, Any] = {f.name: math.nan for f in dataclasses.fields(row_type)}
    if config is not None and dataclasses.is_dataclass(config):
        for f in dataclasses.fields(config):
            if f.name in row:
                row[f.name] = getattr(config, f.name)
    row.update(run_key=key, status="error", message=message, **values)
    return row_type(**row)


def run_study(
    sweep: Sweep,
    args: Any,
    write_report: Callable[[Path, list[dict[str, str]]], Path],
    plot: Callable[[Path, list[dict[str, str]]], Any],
) -> int:
    """A study's ``main`` after parsing: run the sweep, write its summary and figure, report."""
    import time

    start = time.perf_counter()
    rows = run_sweep_from_args(sweep, args)
    report = write_report(args.out, rows)
    plot(args.out, rows)
    print(f"{len(rows)} rows in {time.perf_counter() - start:.1f} s -> {args.out}, {report}")
    return 0
