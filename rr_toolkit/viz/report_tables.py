"""Tables people read: a unit per column, three significant digits, identical rows grouped.

Any study's report builds its Markdown tables here (``studies/chapter_report.py`` does):

* :func:`readable` prints a number with :data:`DIGITS` significant digits (``0.0386``,
  ``64.9``, ``3.1e-15``), never more than four digits in a row, NaN as ``–``;
* :func:`choose_unit` picks, per column, the unit of a family (m, mm, µm, nm; s, ms, µs) in which
  the column's typical value lies between 1 and 1000;
* :func:`group_identical` puts rows whose values agree to :data:`IDENTICAL_TOL` into one group,
  so eighteen solvers with one result are one row ("exact, daqp, quadprog — identical to 1e-9");
* :func:`quantity` prints one value in its own unit (``1.79 µm``);
* :func:`table` writes the Markdown, headers in words with their unit ("RMS error, last half
  [mm]");
* :func:`matrix` writes a verdict matrix (claims × controllers, say): ✓ or ✗ and the measured
  value in each cell, columns of identical members merged (the HTML report titles such cells);
* :func:`study_report` lays out a study's whole report: the answer, one table, the figure, the
  details (``solver_comparison``, ``robustness``, ``adaptation``, ``servo_bandwidth``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "DIGITS",
    "IDENTICAL_TOL",
    "UNITS",
    "Column",
    "choose_unit",
    "group_identical",
    "group_label",
    "matrix",
    "quantity",
    "readable",
    "study_report",
    "table",
]

#: Significant digits of every number a report prints.
DIGITS = 3
#: Two values are the same result when they differ by at most this, relative to the larger
#: magnitude or absolutely (in the column's SI unit: 1e-9 m is a nanometre).
IDENTICAL_TOL = 1e-9
#: Unit families: (unit, size in the family's SI unit), largest first.
UNITS: dict[str, tuple[tuple[str, float], ...]] = {
    "m": (("m", 1.0), ("mm", 1e-3), ("µm", 1e-6), ("nm", 1e-9)),
    "s": (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6)),
    "rad/s": (("rad/s", 1.0),),
    "m/s": (("m/s", 1.0), ("mm/s", 1e-3)),
}


def readable(value: Any, digits: int = DIGITS) -> str:
    """``value`` with ``digits`` significant digits: ``0.0386``, ``64.9``, ``1230``, ``3.1e-15``.

    Integers and booleans print as they are, text as it is, NaN and ``None`` as ``–``.
    Magnitudes outside [1e-3, 1e4) take an exponent (``3.1e-15``, ``2.5e+06``).
    """
    if value is None:
        return "–"
    if isinstance(value, bool) or isinstance(value, str):
        return str(value)
    if isinstance(value, int):
        return str(value)
    number = float(value)
    if math.isnan(number):
        return "–"
    if math.isinf(number):
        return "∞" if number > 0 else "−∞"
    if number == 0:
        return "0"
    magnitude = math.floor(math.log10(abs(number)))
    if not -3 <= magnitude < 4:
        return f"{number:.{digits - 1}e}".replace("e-0", "e-").replace("e+0", "e+")
    rounded = round(number, digits - 1 - magnitude)  # 999.6 -> 1000.0: one digit more
    magnitude = math.floor(math.log10(abs(rounded)))
    return f"{rounded:.{max(0, digits - 1 - magnitude)}f}"


def choose_unit(values: Sequence[float], family: str) -> tuple[str, float]:
    """The unit of ``family`` (a key of :data:`UNITS`) for a column of ``values`` (SI).

    The largest unit in which the median magnitude of the finite non-zero values is at least
    1; the family's smallest unit for smaller values, its first for an empty column.
    """
    units = UNITS[family]
    finite = sorted(abs(v) for v in values if isinstance(v, (int, float)) and math.isfinite(v))
    finite = [v for v in finite if v > 0]
    if not finite:
        return units[0]
    typical = finite[len(finite) // 2]
    for unit in units:
        if typical >= unit[1]:
            return unit
    return units[-1]


def quantity(value: float, family: str) -> str:
    """``value`` (in the SI unit of ``family``) in its own readable unit: ``"1.79 µm"``.

    NaN prints ``–`` (no unit).
    """
    if isinstance(value, float) and math.isnan(value):
        return readable(value)
    unit, scale = choose_unit([value], family)
    return f"{readable(value / scale)} {unit}"


@dataclass(frozen=True)
class Column:
    """One column of a report table.

    Attributes:
        header: the column's name in words, without its unit ("RMS error, last half").
        value: the row's value, in the family's SI unit (a function of the row).
        family: a key of :data:`UNITS` (the unit is chosen per column), ``""`` for no unit.
        unit: a fixed unit label for a column without family ("cycles").
    """

    header: str
    value: Callable[[Any], Any]
    family: str = ""
    unit: str = ""


def _same(a: Any, b: Any, tol: float) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return math.isclose(a, b, rel_tol=tol, abs_tol=tol)
    return bool(a == b)


def group_identical(
    rows: Sequence[Any], values: Callable[[Any], Sequence[Any]], tol: float = IDENTICAL_TOL
) -> list[list[Any]]:
    """``rows`` in groups whose ``values(row)`` agree element-wise to ``tol`` (order kept).

    A row joins the first group whose first row it agrees with; floats agree when
    ``math.isclose(a, b, rel_tol=tol, abs_tol=tol)``, NaN with NaN, anything else when equal.
    """
    groups: list[list[Any]] = []
    for row in rows:
        mine = list(values(row))
        for group in groups:
            theirs = list(values(group[0]))
            if len(mine) == len(theirs) and all(
                _same(a, b, tol) for a, b in zip(mine, theirs, strict=True)
            ):
                group.append(row)
                break
        else:
            groups.append([row])
    return groups


def group_label(names: Sequence[str], tol: float = IDENTICAL_TOL) -> str:
    """``"exact, daqp, quadprog — identical to 1e-9"``, or the one name."""
    if len(names) == 1:
        return names[0]
    return f"{', '.join(names)} — identical to {readable(tol, 1)}"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def table(
    rows: Sequence[Any],
    columns: Sequence[Column],
    first: Column | None = None,
    groups: Sequence[Sequence[Any]] | None = None,
) -> str:
    """A Markdown table: ``first`` (the rows' names, e.g. the controllers), then ``columns``.

    ``groups`` (from :func:`group_identical`) print one row per group, named by every member
    (:func:`group_label`), with the first member's values.  Units are chosen per column
    (:func:`choose_unit`) from all rows' values and printed in its header.
    """
    shown = [[g[0], g] for g in groups] if groups is not None else [[r, [r]] for r in rows]
    heads, scales = [], []
    for column in columns:
        unit, scale = column.unit, 1.0
        if column.family:
            unit, scale = choose_unit([column.value(r) for r in rows], column.family)
        heads.append(f"{column.header} [{unit}]" if unit else column.header)
        scales.append(scale)
    if first is not None:
        heads.insert(0, first.header)
    lines = ["| " + " | ".join(_cell(h) for h in heads) + " |", "|" + "---|" * len(heads)]
    for row, members in shown:
        cells = []
        if first is not None:
            cells.append(group_label([str(first.value(m)) for m in members]))
        for column, scale in zip(columns, scales, strict=True):
            value = column.value(row)
            if column.family and isinstance(value, (int, float)) and not isinstance(value, bool):
                value = value / scale
            cells.append(readable(value))
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines)


def matrix(
    corner: str,
    rows: Sequence[str],
    columns: Sequence[Sequence[str]],
    cells: Mapping[tuple[str, str], tuple[bool, str]],
    missing: str = "–",
) -> str:
    """A Markdown verdict matrix: one row per ``rows`` label, one column per group of ``columns``.

    ``cells[(row, member)]`` is ``(holds, value)``, printed ``✓ value`` or ``✗ value`` from the
    group's first member (a group's members agree: :func:`group_identical`); a cell not given
    prints ``missing``.  ``corner`` heads the row labels.
    """
    heads = [corner, *[group_label(list(g)) for g in columns]]
    lines = ["| " + " | ".join(_cell(h) for h in heads) + " |", "|" + "---|" * len(heads)]
    for label in rows:
        shown = [label]
        for group in columns:
            found = cells.get((label, group[0]))
            shown.append(missing if found is None else f"{'✓' if found[0] else '✗'} {found[1]}")
        lines.append("| " + " | ".join(_cell(c) for c in shown) + " |")
    return "\n".join(lines)


def study_report(
    title: str,
    answer: Sequence[str],
    main_table: str,
    details: Sequence[str],
    figure: str | None = None,
) -> list[str]:
    """The lines of a study's report, one shape for every study that writes one.

    ``# title``, then ``## The answer`` (``answer``: what the study found and the
    recommendation it supports, a few lines), ``main_table`` (one compact :func:`table`), the
    ``figure`` (a relative path, when there is one), then ``## Details`` and ``details``.
    """
    lines = [f"# {title}", "", "## The answer", "", *answer, "", main_table, ""]
    if figure is not None:
        lines += [f"![{title}]({figure})", ""]
    return [*lines, "## Details", "", *details]
