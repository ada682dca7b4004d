"""Waypoints from a CSV file: the ``csv`` trajectory kind (:class:`WaypointFile`)."""

from __future__ import annotations

import csv
import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from rr_toolkit.core._validation import check_bool
from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.core.limits import MAX_WAYPOINTS
from rr_toolkit.loop.path_kinds import Waypoints
from rr_toolkit.loop.trajectory_keys import Key, at_most_waypoints, boolean, file_key
from rr_toolkit.loop.trajectory_registry import register_trajectory

__all__ = [
    "WaypointFile",
    "waypoints_from_csv",
]


@register_trajectory
@dataclass(frozen=True)
class WaypointFile(Waypoints):
    """Waypoints read from a CSV file (:func:`waypoints_from_csv`)."""

    KIND: ClassVar[str] = "csv"
    KEYS: ClassVar[dict[str, Key]] = {
        "path": file_key("CSV file x,y,z,duration_s (relative to the scenario file)"),
        "loop": Key(boolean, "return to the first point and repeat", False),
    }

    @classmethod
    def from_keys(cls, path: str, loop: bool) -> WaypointFile:  # type: ignore[override]
        """From the checked keys of a ``kind = "csv"`` table."""
        points, durations_s = _read_waypoint_csv(Path(path), loop)
        return cls(points, durations_s, loop)


_CSV_COLUMNS = ("x", "y", "z", "duration_s")


def _read_waypoint_csv(path: Path, loop: bool) -> tuple[np.ndarray, np.ndarray]:
    if not path.is_file():
        raise InvalidInputError(f"waypoint file not found: {path}")
    try:
        with path.open(newline="", encoding="utf-8-sig") as handle:
            reader = csv.DictReader(handle)
            header = reader.fieldnames
            rows = list(itertools.islice(reader, MAX_WAYPOINTS + 1))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise InvalidInputError(f"{path}: not a readable CSV text file ({exc})") from None
    if header is None or sorted(header) != sorted(_CSV_COLUMNS):
        raise InvalidInputError(
            f"{path}: waypoint CSV needs exactly the header {','.join(_CSV_COLUMNS)}; got {header}"
        )
    at_most_waypoints(len(rows), f"waypoint file {path}", read_to_limit=True)
    for line, row in enumerate(rows, start=2):
        if None in row:
            raise InvalidInputError(f"{path}, line {line}: more than 4 values in the row")
        if row["z"] is None:
            raise InvalidInputError(f"{path}, line {line}: fewer than 3 values in the row")
    try:
        points = [[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows]
        durations_s = [float(r["duration_s"]) for r in (rows if loop else rows[:-1])]
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{path}: non-numeric waypoint value ({exc})") from exc
    return np.array(points).reshape(-1, 3), np.array(durations_s)


def waypoints_from_csv(path: str | Path, loop: bool = False) -> WaypointFile:
    """Read waypoints from a CSV with header ``x,y,z,duration_s``.

    Row i's ``duration_s`` is the time to travel from waypoint i to waypoint i+1 (with ``loop``,
    the last row's is the time back to the first; without, the last row's is ignored and may be
    empty).  A row with more or fewer values than the header is an error.
    """
    return WaypointFile.from_keys(str(path), check_bool(loop, "loop"))
