"""The built-in trajectory kinds: ``fixed``, ``circle``, ``waypoints``, ``square``, ``robot``.

The chapter's numbers (:data:`SQUARE_CORNERS`, :data:`CHAPTER_TRAJECTORIES`) are the JACO2's
(:mod:`rr_toolkit.robots.jaco2`).  The file-based
kinds are :mod:`rr_toolkit.loop.waypoint_files` (``csv``) and
:mod:`rr_toolkit.loop.function_trajectory` (``python``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from rr_toolkit.core._validation import as_vector, check_bool, check_number
from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.loop.trajectory_keys import (
    Key,
    at_most_waypoints,
    boolean,
    durations,
    number,
    points3,
    positive,
    text,
    vector3,
)
from rr_toolkit.loop.trajectory_registry import register_trajectory
from rr_toolkit.robots.jaco2 import SQUARE_CORNERS

__all__ = [
    "Circle",
    "FixedPoint",
    "RobotScenarioPath",
    "Square",
    "Waypoints",
    "chapter_square",
]


@register_trajectory
@dataclass(frozen=True)
class FixedPoint:
    """Regulation to a fixed point: x_d = point, ẋ_d = 0."""

    KIND: ClassVar[str] = "fixed"
    KEYS: ClassVar[dict[str, Key]] = {"point": Key(vector3, "target [x, y, z] [m]")}

    point: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", as_vector(self.point, 3, "fixed point [m]"))

    @classmethod
    def from_keys(cls, point: np.ndarray) -> FixedPoint:
        """From the checked keys of a ``kind = "fixed"`` table."""
        return cls(point)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """See :class:`Trajectory`."""
        return self.point, np.zeros(3)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """See :func:`sample_path`."""
        return np.tile(self.point, (len(t), 1)), np.zeros((len(t), 3))


@register_trajectory
@dataclass(frozen=True)
class Circle:
    """x_d(t) = c + r Rx(tilt) [cos ωt, sin ωt, 0]: a circle in a plane turned about x."""

    KIND: ClassVar[str] = "circle"
    KEYS: ClassVar[dict[str, Key]] = {
        "center": Key(vector3, "centre [x, y, z] [m]"),
        "radius_m": Key(positive, "radius [m]"),
        "omega_rad_s": Key(number, "angular speed [rad/s]"),
        "tilt_rad": Key(number, "turn of the circle's plane about x [rad]", math.pi / 4),
    }

    center: np.ndarray
    radius_m: float
    omega_rad_s: float
    tilt_rad: float = math.pi / 4
    _rot: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", as_vector(self.center, 3, "circle center [m]"))
        for name in ("radius_m", "omega_rad_s", "tilt_rad"):
            object.__setattr__(self, name, check_number(getattr(self, name), f"circle {name}"))
        c, s = math.cos(self.tilt_rad), math.sin(self.tilt_rad)
        rot = np.array([[1.0, 0.0], [0.0, c], [0.0, s]])  # first two columns of Rx(tilt)
        object.__setattr__(self, "_rot", rot * self.radius_m)

    @classmethod
    def from_keys(
        cls, center: np.ndarray, radius_m: float, omega_rad_s: float, tilt_rad: float
    ) -> Circle:
        """From the checked keys of a ``kind = "circle"`` table."""
        return cls(center, radius_m, omega_rad_s, tilt_rad)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """See :class:`Trajectory`."""
        w = self.omega_rad_s
        c, s = math.cos(w * t), math.sin(w * t)
        rot = self._rot
        return self.center + rot @ (c, s), rot @ (-w * s, w * c)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """See :func:`sample_path` (the formulas of ``__call__`` on whole arrays)."""
        w = self.omega_rad_s
        c, s = np.cos(w * t), np.sin(w * t)
        rot = self._rot
        x_d = self.center + (np.outer(c, rot[:, 0]) + np.outer(s, rot[:, 1]))
        return x_d, np.outer(-w * s, rot[:, 0]) + np.outer(w * c, rot[:, 1])


@register_trajectory
@dataclass(frozen=True)
class Waypoints:
    """Piecewise-linear path through ``points``, segment i taking ``durations_s[i]`` seconds.

    Constant velocity on each segment (so ẋ_d jumps at the corners).  With ``loop`` the last
    segment returns to the first point and the path repeats; otherwise it holds the last point.
    ``durations_s`` has one entry per segment: ``len(points)`` with ``loop``, else one fewer.
    """

    KIND: ClassVar[str] = "waypoints"
    KEYS: ClassVar[dict[str, Key]] = {
        "points": Key(points3, "[[x, y, z], ...] [m], at least 2"),
        "durations_s": Key(durations, "time of each segment [s]"),
        "loop": Key(boolean, "return to the first point and repeat", True),
    }

    points: np.ndarray
    durations_s: np.ndarray
    loop: bool = True

    def __post_init__(self) -> None:
        if hasattr(self.points, "__len__"):
            at_most_waypoints(len(self.points), "waypoints")
        points = np.asarray(self.points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 2:
            raise InvalidInputError(f"waypoints must be a (k >= 2, 3) array, got {points.shape}")
        if not np.isfinite(points).all():
            raise InvalidInputError("waypoints contain non-finite values")
        loop = check_bool(self.loop, "waypoints loop")
        segments = points.shape[0] if loop else points.shape[0] - 1
        durations = as_vector(self.durations_s, segments, "waypoint durations [s]")
        if np.any(durations <= 0):
            raise InvalidInputError(f"waypoint durations must be > 0 s, got {durations}")
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "durations_s", durations)
        object.__setattr__(self, "loop", loop)
        ends = np.roll(points, -1, axis=0)[:segments]
        object.__setattr__(self, "_starts", points[:segments])
        object.__setattr__(self, "_velocities", (ends - points[:segments]) / durations[:, None])
        with np.errstate(over="ignore"):  # an overflow is refused just below
            times = np.concatenate(([0.0], np.cumsum(durations)))
        if not np.isfinite(times[-1]):
            raise InvalidInputError(
                f"waypoint durations add up to {times[-1]} s: the path needs a finite duration"
            )
        object.__setattr__(self, "_times", times)

    @classmethod
    def from_keys(cls, points: np.ndarray, durations_s: np.ndarray, loop: bool) -> Waypoints:
        """From the checked keys of a ``kind = "waypoints"`` table."""
        return cls(points, durations_s, loop)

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


@register_trajectory
@dataclass(frozen=True)
class Square(Waypoints):
    """Sect. 2.4.4's square (:data:`SQUARE_CORNERS`), each side in a quarter period.

    The four sides differ in length (0.141, 0.245, 0.173, 0.173 m), so "each side in a quarter
    period" — the reading that puts the corners at t = 3.14, 6.28, 9.42, 12.56 s as the chapter's
    Fig. 2.5 does — means the speed differs from side to side; the chapter's "constant speed"
    holds within each side only.
    """

    KIND: ClassVar[str] = "square"
    KEYS: ClassVar[dict[str, Key]] = {"period_s": Key(positive, "time of one lap [s]", 12.56)}

    @classmethod
    def from_keys(cls, period_s: float) -> Square:  # type: ignore[override]
        """From the checked keys of a ``kind = "square"`` table."""
        return cls(np.array(SQUARE_CORNERS), np.full(4, period_s / 4), True)


def chapter_square(period_s: float = 12.56) -> Square:
    """The chapter's square with lap time ``period_s`` [s] (:class:`Square`)."""
    return Square.from_keys(positive(period_s, "square period_s"))


@register_trajectory
@dataclass(frozen=True)
class RobotScenarioPath:
    """``kind = "robot"``: a built-in scenario's path for the robot that runs it.

    Placeholder resolved by :meth:`rr_toolkit.loop.scenarios.Scenario.resolved_trajectory` into an
    absolute table (the robot's own, e.g. the JACO2's chapter numbers, or one derived from
    x(θ(0)) and the arm's reach: :func:`rr_toolkit.loop.scenarios.robot_trajectory`); built without
    a robot it is an error.
    """

    KIND: ClassVar[str] = "robot"
    KEYS: ClassVar[dict[str, Key]] = {
        "scenario": Key(text, "built-in scenario whose path it is: regulation, circle, square"),
    }

    scenario: str

    @classmethod
    def from_keys(cls, scenario: str) -> RobotScenarioPath:
        """From the checked keys of a ``kind = "robot"`` table (checked, not buildable)."""
        raise InvalidInputError(
            f"trajectory kind 'robot' (scenario {scenario!r}) is relative to the robot: build "
            "it with Scenario.build_trajectory(robot, theta0)"
        )

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
        """Never built (see :meth:`from_keys`)."""
        raise InvalidInputError("trajectory kind 'robot' needs the robot")
