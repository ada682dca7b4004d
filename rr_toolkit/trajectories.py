"""Desired end-effector paths x_d(t) with their velocities ẋ_d(t) [m, m/s].

Every trajectory is a callable ``traj(t) -> (x_d, xd_dot)``.  The chapter's three (SPEC §3) are
:func:`regulation`, :func:`chapter_circle` and :func:`chapter_square`; users bring their own as a
Python callable (:class:`FunctionTrajectory`) or as waypoints with durations, from a CSV file
(:func:`waypoints_from_csv`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ._validation import as_vector
from .errors import InvalidInputError

__all__ = [
    "Circle",
    "FixedPoint",
    "FunctionTrajectory",
    "Trajectory",
    "Waypoints",
    "chapter_circle",
    "chapter_square",
    "regulation",
    "waypoints_from_csv",
]


class Trajectory(Protocol):
    """``traj(t) -> (x_d, xd_dot)``, both shape (3,), at time ``t`` [s]."""

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired position [m] and velocity [m/s] at ``t``."""
        ...


@dataclass(frozen=True)
class FixedPoint:
    """Regulation to a fixed point: x_d = point, ẋ_d = 0."""

    point: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", as_vector(self.point, 3, "fixed point [m]"))

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """See :class:`Trajectory`."""
        return self.point, np.zeros(3)


@dataclass(frozen=True)
class Circle:
    """x_d(t) = c + r Rx(tilt) [cos ωt, sin ωt, 0]: a circle in a plane turned about x."""

    center: np.ndarray
    radius_m: float
    omega_rad_s: float
    tilt_rad: float = math.pi / 4
    _rot: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", as_vector(self.center, 3, "circle center [m]"))
        for name in ("radius_m", "omega_rad_s", "tilt_rad"):
            if not math.isfinite(getattr(self, name)):
                raise InvalidInputError(f"circle {name} must be finite")
        c, s = math.cos(self.tilt_rad), math.sin(self.tilt_rad)
        rot = np.array([[1.0, 0.0], [0.0, c], [0.0, s]])  # first two columns of Rx(tilt)
        object.__setattr__(self, "_rot", rot * self.radius_m)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """See :class:`Trajectory`."""
        w = self.omega_rad_s
        c, s = math.cos(w * t), math.sin(w * t)
        rot = self._rot
        return self.center + rot @ (c, s), rot @ (-w * s, w * c)


@dataclass(frozen=True)
class Waypoints:
    """Piecewise-linear path through ``points``, segment i taking ``durations_s[i]`` seconds.

    Constant velocity on each segment (so ẋ_d jumps at the corners).  With ``loop`` the last
    segment returns to the first point and the path repeats; otherwise it holds the last point.
    ``durations_s`` has one entry per segment: ``len(points)`` with ``loop``, else one fewer.
    """

    points: np.ndarray
    durations_s: np.ndarray
    loop: bool = True

    def __post_init__(self) -> None:
        points = np.asarray(self.points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 2:
            raise InvalidInputError(f"waypoints must be a (k >= 2, 3) array, got {points.shape}")
        if not np.isfinite(points).all():
            raise InvalidInputError("waypoints contain non-finite values")
        segments = points.shape[0] if self.loop else points.shape[0] - 1
        durations = as_vector(self.durations_s, segments, "waypoint durations [s]")
        if np.any(durations <= 0):
            raise InvalidInputError(f"waypoint durations must be > 0 s, got {durations}")
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "durations_s", durations)
        ends = np.roll(points, -1, axis=0)[:segments]
        object.__setattr__(self, "_starts", points[:segments])
        object.__setattr__(self, "_velocities", (ends - points[:segments]) / durations[:, None])
        object.__setattr__(self, "_times", np.concatenate(([0.0], np.cumsum(durations))))

    @property
    def period_s(self) -> float:
        """Total duration of one pass [s]."""
        return float(self._times[-1])  # type: ignore[attr-defined]

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """See :class:`Trajectory`."""
        times = self._times  # type: ignore[attr-defined]
        if self.loop:
            t = t % times[-1]
        elif t >= times[-1]:
            return self.points[-1], np.zeros(3)
        i = min(int(np.searchsorted(times, t, side="right")) - 1, len(times) - 2)
        v = self._velocities[i]  # type: ignore[attr-defined]
        return self._starts[i] + v * (t - times[i]), v.copy()  # type: ignore[attr-defined]


class FunctionTrajectory:
    """Wrap a user callable ``fn(t) -> (x_d, xd_dot)``; outputs are checked at every call."""

    def __init__(self, fn: Callable[[float], tuple[Any, Any]]) -> None:
        if not callable(fn):
            raise InvalidInputError(f"trajectory must be callable, got {fn!r}")
        self._fn = fn

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """See :class:`Trajectory`."""
        out = self._fn(t)
        try:
            x_d, xd_dot = out
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"trajectory must return (x_d, xd_dot); at t={t} it returned {out!r}"
            ) from exc
        return (
            as_vector(x_d, 3, f"trajectory x_d at t={t:g} s"),
            as_vector(xd_dot, 3, f"trajectory xd_dot at t={t:g} s"),
        )


def waypoints_from_csv(path: str | Path, loop: bool = False) -> Waypoints:
    """Read waypoints from a CSV with header ``x,y,z,duration_s``.

    Row i's ``duration_s`` is the time to travel from waypoint i to waypoint i+1 (with ``loop``,
    the last row's is the time back to the first; without, the last row's is ignored and may be
    empty).
    """
    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"waypoint file not found: {path}")
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        need = ["x", "y", "z", "duration_s"]
        if reader.fieldnames is None or any(k not in reader.fieldnames for k in need):
            raise InvalidInputError(
                f"{path}: waypoint CSV needs the header {','.join(need)}; got {reader.fieldnames}"
            )
        rows = list(reader)
    try:
        points = [[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows]
        durations = [float(r["duration_s"]) for r in (rows if loop else rows[:-1])]
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{path}: non-numeric waypoint value ({exc})") from exc
    return Waypoints(np.array(points), np.array(durations), loop=loop)


def regulation(point: Sequence[float] = (0.3, 0.4, 0.4)) -> FixedPoint:
    """The chapter's regulation target [0.3, 0.4, 0.4] m (Sect. 2.4.2)."""
    return FixedPoint(np.asarray(point, dtype=float))


def chapter_circle() -> Circle:
    """Sect. 2.4.3: centre [0.3, 0.3, 0.3] m, r = 0.1732 m, plane turned 45° about x, 0.5 rad/s."""
    return Circle(np.array([0.3, 0.3, 0.3]), 0.1732, 0.5, math.pi / 4)


#: Corners of the chapter's square (Sect. 2.4.4) [m].
SQUARE_CORNERS = ((0.3, 0.4, 0.4), (0.4, 0.3, 0.4), (0.3, 0.2, 0.2), (0.2, 0.3, 0.3))


def chapter_square(period_s: float = 12.56) -> Waypoints:
    """Sect. 2.4.4's square, each side in a quarter period at constant velocity.

    The four sides differ in length (0.141, 0.245, 0.173, 0.173 m), so "each side in a quarter
    period" — the reading that puts the corners at t = 3.14, 6.28, 9.42, 12.56 s as the chapter's
    Fig. 2.5 does — means the speed differs from side to side; the chapter's "constant speed"
    holds within each side only.
    """
    return Waypoints(np.array(SQUARE_CORNERS), np.full(4, period_s / 4), loop=True)
