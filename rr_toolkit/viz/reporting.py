"""Writing study output: CSV cells, whole-file CSVs from dataclasses, Markdown tables.

Every study formats its CSV cells with :func:`format_cell` (one float format, ``repr``: it reads
back to the same float) and reads them back with :func:`to_float`.  Whole files are written with
:func:`write_text_atomic`: never a half-written file.  The chapter's own report lives with its
study (``studies/chapter_report.py``).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from rr_toolkit.core.outputs import atomic_path, atomic_write_text
from rr_toolkit.viz.report_tables import study_report

__all__ = [
    "NOT_A_COLUMN",
    "column_fields",
    "failed_runs",
    "format_cell",
    "markdown_table",
    "nan_median",
    "row_from_csv",
    "save_figure",
    "to_float",
    "write_markdown",
    "write_rows",
    "write_study_report",
    "write_text_atomic",
]


#: ``dataclasses.field(metadata=NOT_A_COLUMN)``: a field of a row type that is no CSV column
#: (a setting a study's configuration carries, such as its output folder, that rows inherit).
NOT_A_COLUMN: Mapping[str, bool] = MappingProxyType({"column": False})


def column_fields(row_type: type) -> list[dataclasses.Field[Any]]:
    """The fields of the dataclass ``row_type`` that are CSV columns, in order.

    Every field is one but those declared with ``metadata=NOT_A_COLUMN``.
    """
    return [f for f in dataclasses.fields(row_type) if f.metadata.get("column", True)]


def format_cell(value: Any) -> str:
    """One CSV cell: floats as ``repr`` (exact round trip), NaN and None empty, one line."""
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        number = float(value)
        return "" if math.isnan(number) else repr(number)
    # A row is one line: the sweep's crash repair and resume check work line by line.
    return str(value).replace("\r", " ").replace("\n", " ")


def to_float(value: Any) -> float:
    """A number from a CSV cell or a JSON summary: ``""``, ``"None"`` and ``None`` are NaN."""
    if value is None or value in ("", "None"):
        return math.nan
    return float(value)


def nan_median(values: Iterable[float]) -> float:
    """The median of the values that are not NaN (NaN when there are none)."""
    finite = [v for v in values if not math.isnan(v)]
    return float(np.median(finite)) if finite else math.nan


def write_text_atomic(path: Path, text: str) -> Path:
    """``path`` gets ``text`` in one step (:func:`~rr_toolkit.core.outputs.atomic_write_text`).

    A symbolic link is followed (its target gets the content; the link stays); a path that
    exists and is not a regular file (a folder, a device, a FIFO) is refused with an
    :class:`~rr_toolkit.core.errors.InvalidInputError`; a new file gets the mode the umask gives.
    Returns ``path`` as given.
    """
    atomic_write_text(path, text)
    return Path(path)


def write_rows(path: Path, rows: Sequence[Any], row_type: type) -> Path:
    """Write dataclass rows as CSV (header = :func:`column_fields`), atomically."""
    names = [f.name for f in column_fields(row_type)]
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(names)
    for row in rows:
        writer.writerow([format_cell(getattr(row, n)) for n in names])
    return write_text_atomic(path, buffer.getvalue())


def failed_runs(rows: Sequence[dict[str, str]], limit: int = 20) -> list[str]:
    """Markdown bullets for the sweep rows with ``status == "error"`` (the first ``limit``)."""
    return [f"- `{r['run_key']}`: {r['message']}" for r in rows if r["status"] == "error"][:limit]


def write_markdown(
    out: Path, lines: Sequence[str], figure_alt: str, rows: Sequence[dict[str, str]] = ()
) -> Path:
    """``<out stem>.md`` next to a study's CSV: ``lines``, the failed ``rows``, the figure.

    ``rows`` (the study's CSV rows) add the list of its failed runs (:func:`failed_runs`).
    """
    failed = failed_runs(rows)
    body = [*lines, *failed, "", f"![{figure_alt}]({out.with_suffix('.png').name})", ""]
    return write_text_atomic(out.with_suffix(".md"), "\n".join(body))


def write_study_report(
    out: Path,
    title: str,
    answer: Sequence[str],
    main_table: str,
    details: Sequence[str],
    rows: Sequence[dict[str, str]] = (),
    figure: bool = True,
) -> Path:
    """``<out stem>.md``: :func:`rr_toolkit.viz.report_tables.study_report`, then the failed runs.

    The answer, the main table and ``<out stem>.png`` (when ``figure``) come first, the
    ``details`` after them; ``rows`` (the study's CSV rows) add the list of its failed runs.
    """
    shown = out.with_suffix(".png").name if figure else None
    lines = study_report(title, answer, main_table, details, shown)
    failed = failed_runs(rows)
    if failed:
        lines += ["", "## Failed runs", "", *failed]
    return write_text_atomic(out.with_suffix(".md"), "\n".join([*lines, ""]))


def _shown(value: Any) -> str:
    """A Markdown table cell (6 significant digits; NaN empty)."""
    if isinstance(value, (float, np.floating)) and not isinstance(value, bool):
        return "" if math.isnan(value) else f"{float(value):.6g}"
    return str(value).replace("|", "\\|")  # a literal bar must not split the cell


def markdown_table(rows: Sequence[Any], columns: Sequence[str]) -> str:
    """A Markdown table of the given attributes of dataclass rows."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        lines.append("| " + " | ".join(_shown(getattr(row, c)) for c in columns) + " |")
    return "\n".join(lines)


def row_from_csv(row_type: type, cells: Mapping[str, str]) -> Any:
    """A dataclass row back from its CSV cells, by field type (the inverse of format_cell).

    ``float`` and ``int`` fields read empty cells as NaN, ``bool`` fields read ``"True"``; a
    field that is no column (:data:`NOT_A_COLUMN`) takes its default.
    """
    values: dict[str, Any] = {}
    for f in column_fields(row_type):
        kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
        text = cells[f.name]
        if kind == "float":
            values[f.name] = to_float(text)
        elif kind == "int":
            values[f.name] = math.nan if text == "" else int(float(text))
        elif kind == "bool":
            values[f.name] = text == "True"
        else:
            values[f.name] = text
    return row_type(**values)


def save_figure(fig: Any, path: Path, dpi: int = 110) -> Path:
    """Lay out a matplotlib figure, save it to ``path`` in one step and close it.

    The figure is drawn into a temporary file next to ``path`` and renamed over it
    (:func:`rr_toolkit.core.outputs.atomic_path`): never a half-written figure, and a destination
    that is a folder or a device is refused, not written into.
    """
    import matplotlib.pyplot as plt

    try:
        fig.tight_layout()
        with atomic_path(path, what="figure") as tmp:
            fig.savefig(tmp, dpi=dpi)
    finally:
        plt.close(fig)
    return path
