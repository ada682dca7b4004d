"""Do the two engines give the same study results? Each study's ``--quick`` on both, compared.

For every named study (default: every registered study but ``bench_cycle``, a timing benchmark
with nothing else in its rows) this runs ``--quick --no-progress`` twice in subprocesses of the
current interpreter: once with ``--engine python`` (the reference path) and once with the
default engine (compiled where it applies), ``RR_TOOLKIT_ENGINE`` removed from both
environments.  Then it compares every CSV the two runs wrote, row by row: rows are matched by
``run_key`` (by position in a file without one); a numeric cell (or a space-separated list of
numbers) agrees when ``|a - b| <= tolerance * (1 + |b|)``, ``b`` the Python path's value (NaN
agrees with NaN, an infinity with the same infinity); any other cell must be equal as text.

Timing columns are skipped (:data:`TIMING_COLUMNS`: wall-clock seconds, microseconds per step
or solve, CPU time): they measure the machine and the engine's speed, not the result, and
differ between any two runs.  Simulated times (``convergence_time_s``, ``fallback_time_s``)
are results and are compared.

It prints one line per study (rows compared, columns compared, the largest scaled difference
and its column, the verdict) and exits 1 when any study has a row beyond the tolerance, a row
or file only one engine wrote, or a run that failed.  ``--compare A B`` compares two existing
results files or folders instead (e.g. a study's output before and after a change), with the
largest difference of every column.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import re
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "TIMING_COLUMNS",
    "Comparison",
    "compare_folders",
    "compare_rows",
    "default_studies",
    "main",
    "read_rows",
    "run_quick",
]

#: Columns that hold timings, not results (matched anywhere in the column name).
TIMING_COLUMNS = re.compile(r"wall|_us$|_us_|cpu|elapsed|solve_time|step_time|speedup")

#: A study left out by default: its rows are timings only.
NOT_BY_DEFAULT = frozenset({"bench_cycle"})

#: How many offending cells a comparison keeps to show.
SHOWN = 10


@dataclass
class Comparison:
    """What a comparison found: counts, the largest scaled difference per column, offenders."""

    rows: int = 0
    columns: set[str] = field(default_factory=set)
    largest: dict[str, float] = field(default_factory=dict)
    beyond: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No cell beyond the tolerance and no missing row, file or run."""
        return not self.beyond and not self.problems

    def worst(self) -> tuple[str, float]:
        """The column with the largest scaled difference and that difference (0 if none)."""
        if not self.largest:
            return "-", 0.0
        column = max(self.largest, key=lambda name: self.largest[name])
        return column, self.largest[column]

    def merge(self, other: Comparison, label: str) -> None:
        """Add ``other`` (one file's comparison) under ``label``."""
        self.rows += other.rows
        self.columns |= {f"{label}:{c}" for c in other.columns}
        for column, value in other.largest.items():
            key = f"{label}:{column}"
            self.largest[key] = max(self.largest.get(key, 0.0), value)
        self.beyond += [f"{label}: {b}" for b in other.beyond]
        self.problems += [f"{label}: {p}" for p in other.problems]


def _numbers(text: str) -> list[float] | None:
    """The numbers of a cell (one, or a space-separated list), or None if it holds text."""
    try:
        return [float(token) for token in text.split()] if text.strip() else None
    except ValueError:
        return None


def _difference(a: float, b: float) -> float:
    """``|a - b| / (1 + |b|)``; 0 for NaN and NaN or equal infinities, inf for a mismatch."""
    if math.isnan(a) or math.isnan(b):
        return 0.0 if math.isnan(a) and math.isnan(b) else math.inf
    if math.isinf(a) or math.isinf(b):
        return 0.0 if a == b else math.inf
    return abs(a - b) / (1.0 + abs(b))


def _cell_difference(a: str, b: str) -> float:
    """The scaled difference of two cells: numeric if both hold numbers, else 0 or inf."""
    if a == b:
        return 0.0
    numbers_a, numbers_b = _numbers(a), _numbers(b)
    if numbers_a is None or numbers_b is None or len(numbers_a) != len(numbers_b):
        return math.inf
    return max(_difference(x, y) for x, y in zip(numbers_a, numbers_b, strict=True))


def _keyed(rows: Sequence[dict[str, str]]) -> dict[str, dict[str, str]]:
    """Rows by ``run_key`` (by position when there is no such column)."""
    if rows and "run_key" in rows[0]:
        return {row["run_key"]: row for row in rows}
    return {f"row {i}": row for i, row in enumerate(rows)}


def compare_rows(
    test: Sequence[dict[str, str]],
    reference: Sequence[dict[str, str]],
    tolerance: float = 1e-9,
    skip: re.Pattern[str] = TIMING_COLUMNS,
) -> Comparison:
    """Compare ``test`` rows with ``reference`` rows (the scale is the reference's value)."""
    found = Comparison()
    a_rows, b_rows = _keyed(test), _keyed(reference)
    for key in sorted(set(a_rows) ^ set(b_rows)):
        side = "test" if key in a_rows else "reference"
        found.problems.append(f"row {key!r} only in the {side}")
    for key in sorted(set(a_rows) & set(b_rows)):
        a_row, b_row = a_rows[key], b_rows[key]
        found.rows += 1
        for column in sorted(set(a_row) | set(b_row)):
            if skip.search(column):
                continue
            found.columns.add(column)
            a, b = a_row.get(column), b_row.get(column)
            if a is None or b is None:
                found.problems.append(f"column {column!r} missing in row {key!r}")
                continue
            difference = _cell_difference(a, b)
            found.largest[column] = max(found.largest.get(column, 0.0), difference)
            if difference > tolerance:
                found.beyond.append(f"{key} {column}: {a!r} vs {b!r}")
    return found


def read_rows(path: Path) -> list[dict[str, str]]:
    """The rows of a CSV file as dictionaries of text."""
    with path.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def compare_folders(
    test: Path, reference: Path, tolerance: float = 1e-9, skip: re.Pattern[str] = TIMING_COLUMNS
) -> Comparison:
    """Compare every CSV of two folders (or two CSV files) by name."""
    if test.is_file() and reference.is_file():
        return compare_rows(read_rows(test), read_rows(reference), tolerance, skip)
    found = Comparison()
    names_a = {p.relative_to(test).as_posix() for p in test.rglob("*.csv")}
    names_b = {p.relative_to(reference).as_posix() for p in reference.rglob("*.csv")}
    for name in sorted(names_a ^ names_b):
        found.problems.append(f"{name} only in {test if name in names_a else reference}")
    if not names_a | names_b:
        found.problems.append("no CSV file written")
    for name in sorted(names_a & names_b):
        rows = compare_rows(read_rows(test / name), read_rows(reference / name), tolerance, skip)
        found.merge(rows, name)
    return found


def default_studies() -> list[str]:
    """Every registered study but those in :data:`NOT_BY_DEFAULT`."""
    from rr_toolkit.studies import STUDIES

    return sorted(set(STUDIES.names()) - NOT_BY_DEFAULT)


def run_quick(study: str, engine: str | None, out: Path, workers: int | None) -> int:
    """Run ``study --quick`` into ``out`` (``engine`` None: the default); its exit status."""
    command = [sys.executable, "-m", f"rr_toolkit.studies.{study}", "--quick", "--no-progress"]
    command += ["--overwrite", "--out", str(out)]
    command += ["--engine", engine] if engine else []
    command += ["--workers", str(workers)] if workers else []
    environment = {k: v for k, v in os.environ.items() if k != "RR_TOOLKIT_ENGINE"}
    with (out.parent / f"{out.name}.log").open("w", encoding="utf-8") as log:
        return subprocess.run(command, env=environment, stdout=log, stderr=log).returncode


def _line(name: str, found: Comparison, tolerance: float) -> str:
    """One study's line: rows, columns, largest difference (and where), verdict."""
    column, largest = found.worst()
    verdict = "same" if found.ok else "DIFFERENT"
    return (
        f"{name}: {found.rows} rows, {len(found.columns)} columns, largest {largest:.3g} "
        f"({column}), {verdict} at {tolerance:g}"
    )


def _details(found: Comparison, every_column: bool) -> None:
    """Print the problems, the first offending cells, and (``every_column``) each column."""
    for kind, texts in (("problems", found.problems), ("cells beyond the tolerance", found.beyond)):
        for text in texts[:SHOWN]:
            print(f"    {text}")
        if len(texts) > SHOWN:
            print(f"    ... {len(texts)} {kind} in all")
    if every_column:
        for column, value in sorted(found.largest.items()):
            print(f"    {column}: {value:.3g}")


def build_parser() -> argparse.ArgumentParser:
    """The command line (``--help``)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0])
    parser.add_argument(
        "--out", type=Path, default=Path("results/engine_equality"),
        help="folder of the runs: STUDY_python/, STUDY_default/ and their logs "
        "(default results/engine_equality)",
    )  # fmt: skip
    parser.add_argument("--studies", nargs="+", help="default: every study but bench_cycle")
    parser.add_argument(
        "--tolerance", type=float, default=1e-9,
        help="a cell agrees when |a - b| <= tolerance * (1 + |b|) (default 1e-9)",
    )  # fmt: skip
    parser.add_argument("--workers", type=int, help="passed to each study (default: its own)")
    parser.add_argument(
        "--compare", nargs=2, type=Path, metavar=("TEST", "REFERENCE"),
        help="compare two existing results files or folders instead of running studies",
    )  # fmt: skip
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run and compare (or ``--compare``); 0 when everything agrees, 1 otherwise."""
    args = build_parser().parse_args(argv)
    if args.compare:
        found = compare_folders(args.compare[0], args.compare[1], args.tolerance)
        print(_line(f"{args.compare[0]} vs {args.compare[1]}", found, args.tolerance))
        _details(found, every_column=True)
        return 0 if found.ok else 1
    failed = False
    for study in args.studies or default_studies():
        outs = {engine: args.out / f"{study}_{engine}" for engine in ("python", "default")}
        args.out.mkdir(parents=True, exist_ok=True)
        codes = {e: run_quick(study, e if e == "python" else None, o, args.workers)
                 for e, o in outs.items()}  # fmt: skip
        found = compare_folders(outs["default"], outs["python"], args.tolerance)
        found.problems += [f"--engine {e} exited {c}" for e, c in codes.items() if c != 0]
        print(_line(study, found, args.tolerance), flush=True)
        _details(found, every_column=False)
        failed |= not found.ok
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
