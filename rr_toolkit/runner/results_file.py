"""A study's results file ``DIR/NAME.csv``: checked before a resume, whole rows appended.

The file (``NAME``: the study, :attr:`rr_toolkit.runner.sweep.Sweep.name`) gets one row per
configuration result; every configuration has a key (``run_key``, the first column) and all
rows of one configuration are written with a single ``write`` (:class:`ResultsFile`: SIGINT
and SIGTERM held back meanwhile).  A write that fails (a full disk) cuts the file back to the
rows before it and ends the study with one line (exit 74).  Before the first configuration
runs, :func:`existing_runs` checks the file (it must be a regular file of one link:
:func:`rr_toolkit.runner.study_files.check_private_file`):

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
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import errno
import io
import math
import os
import stat
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn, Protocol

from rr_toolkit.runner import study_files, study_stop
from rr_toolkit.runner.exit_status import StudyWriteError, UsageError, usage_checks
from rr_toolkit.viz.reporting import format_cell

__all__ = [
    "REQUIRED_FIELDS",
    "Grid",
    "ResultsFile",
    "cell_checks",
    "csv_line",
    "existing_runs",
    "read_rows",
]

#: The fields every row has, and the first columns of every results file.
REQUIRED_FIELDS = ("run_key", "status", "message")


class Grid(Protocol):
    """What the results file knows of its study's grid (a :class:`~rr_toolkit.runner.sweep.Sweep`).

    Attributes:
        name: the study's name (the results file is ``NAME.csv``).
        configs: the grid's configurations.
        row_type: the row dataclass.

    ``key(config)`` is unique per configuration (stored as ``run_key``).
    """

    name: str
    configs: Sequence[Any]
    row_type: type

    def key(self, config: Any) -> str:
        """The run key of ``config``."""
        ...

    @property
    def columns(self) -> list[str]:
        """The CSV header."""
        ...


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


def cell_checks(row_type: type, columns: Sequence[str]) -> list[Callable[[str], object]]:
    """Per column of ``columns``, a function that raises on a bad cell of ``row_type``'s field."""
    kinds = {f.name: f.type for f in dataclasses.fields(row_type)}
    return [_cell_check(kinds[name]) for name in columns]


def _refuse(path: Path, why: str, sweep: Grid) -> NoReturn:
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


def _key_of_row(sweep: Grid, config: Any, record: list[str]) -> str | None:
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
    sweep: Grid,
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


def _check_rows(path: Path, text: str, sweep: Grid) -> set[str]:
    """Every line of ``text`` one row of ``sweep`` (module docstring); returns the keys."""
    columns = sweep.columns
    checks = cell_checks(sweep.row_type, columns)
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


def existing_runs(path: Path, sweep: Grid, resume: bool, overwrite: bool) -> tuple[set[str], int]:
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


def csv_line(cells: Sequence[str]) -> str:
    """``cells`` as one CSV line, ended by a newline, as the results file holds them."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(cells)
    return buffer.getvalue()


def read_rows(path: Path) -> list[dict[str, str]]:
    """The complete rows of a sweep CSV as dicts (a partial last line is not read)."""
    data = Path(path).read_bytes()
    text = data[: data.rfind(b"\n") + 1].decode("utf-8")
    return list(csv.DictReader(io.StringIO(text, newline="")))


class ResultsFile:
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
