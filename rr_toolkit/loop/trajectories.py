"""Desired end-effector paths x_d(t) with their velocities ẋ_d(t) [m, m/s], and their registry.

Every trajectory is a callable ``traj(t) -> (x_d, xd_dot)``.  A trajectory *kind* — what a
scenario's ``[trajectory]`` table names with ``kind = "..."`` — is one class registered with
:func:`register_trajectory`, which declares its TOML keys and their types in ``KEYS`` (a
:class:`Key` each); :func:`build_trajectory` checks a table against them and builds the object,
:func:`trajectory_kinds` (and ``rr-toolkit trajectories``) lists them.  The key types
(:func:`vector3`, :func:`number`, :func:`positive`, :func:`points3`, :func:`durations`,
:func:`boolean`, :func:`text`) are public for new kinds.

The built-in kinds: ``fixed`` (:class:`FixedPoint`), ``circle`` (:class:`Circle`), ``square``
(:class:`Square`, the chapter's), ``waypoints`` (:class:`Waypoints`), ``csv``
(:class:`WaypointFile`) and ``python`` (:class:`FunctionTrajectory`: ``function =
"package.module:callable"`` or ``"file.py:callable"``).  A new kind, in one file::

    @register_trajectory
    class Line:
        KIND = "line"
        KEYS = {"start": Key(vector3, "start [m]"), "speed_m_s": Key(number, "[m/s]", 0.1)}

        @classmethod
        def from_keys(cls, **values): ...
        def __call__(self, t): ...
"""

from __future__ import annotations

import csv
import importlib
import importlib.util
import itertools
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np
import pinocchio as pin

from rr_toolkit.core._validation import (
    as_vector,
    check_bool,
    check_number,
    check_numbers,
    check_str,
)
from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.core.limits import MAX_WAYPOINTS

__all__ = [
    "CHAPTER_TRAJECTORIES",
    "REQUIRED",
    "SQUARE_CORNERS",
    "TRAJECTORY_KINDS",
    "Circle",
    "FixedPoint",
    "FunctionTrajectory",
    "Key",
    "OrientationPath",
    "PoseTrajectory",
    "RobotScenarioPath",
    "Square",
    "Trajectory",
    "WaypointFile",
    "Waypoints",
    "boolean",
    "build_trajectory",
    "chapter_square",
    "check_trajectory_table",
    "durations",
    "number",
    "points3",
    "positive",
    "register_trajectory",
    "resolve_paths",
    "sample_path",
    "text",
    "trajectory_kinds",
    "vector3",
    "waypoints_from_csv",
]


class Trajectory(Protocol):
    """``traj(t) -> (x_d, xd_dot)``, both shape (3,), at time ``t`` [s]."""

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired position [m] and velocity [m/s] at ``t``."""
        ...


def sample_path(trajectory: Trajectory, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(x_d, ẋ_d)`` at every time of ``t`` [s], shapes (len(t), 3): a run's whole path at once.

    A kind with a ``sample(t)`` method evaluates it on whole arrays (the simulator samples the
    path before its loop, so a cycle does not pay a Python call for it); any other trajectory
    is called once per time.  Both give the values of ``trajectory(t_k)`` (to round-off).
    """
    times = np.asarray(t, dtype=float)
    sampler = getattr(trajectory, "sample", None)
    if callable(sampler):
        x_d, xd_dot = (np.asarray(a, dtype=float) for a in sampler(times))
    else:
        x_d, xd_dot = np.empty((times.size, 3)), np.empty((times.size, 3))
        for k, time_s in enumerate(times.tolist()):
            pair = trajectory(time_s)
            try:
                x_k, v_k = pair
            except (TypeError, ValueError):
                raise InvalidInputError(
                    f"a trajectory returns (x_d, xd_dot); at t = {time_s:g} s it returned {pair!r}"
                ) from None
            for name, out, value in (("x_d", x_d, x_k), ("xd_dot", xd_dot, v_k)):
                value = np.asarray(value, dtype=float)
                if value.shape != (3,):
                    raise InvalidInputError(
                        f"trajectory {name} at t = {time_s:g} s must have 3 entries, got "
                        f"shape {value.shape}"
                    )
                out[k] = value
    for name, values in (("x_d", x_d), ("xd_dot", xd_dot)):
        if values.shape != (times.size, 3):
            raise InvalidInputError(
                f"trajectory sample() must give {name} of shape ({times.size}, 3), got "
                f"{values.shape}"
            )
        bad = np.flatnonzero(~np.isfinite(values).all(axis=1))
        if bad.size:
            raise InvalidInputError(
                f"trajectory {name} is not finite at t = {times[bad[0]]:g} s: {values[bad[0]]}"
            )
    return x_d, xd_dot


@dataclass(frozen=True)
class OrientationPath:
    """Desired orientation R_d(t) = exp([ω] t) R₀ turning at a constant world rate ω.

    ``rotation(t) -> (R_d, ω_d)``: the (3, 3) rotation and its world angular velocity ω_d
    [rad/s] (Ṙ_d = [ω_d]× R_d).  ω = 0 (the default for the built-in paths) holds R₀.
    """

    start: np.ndarray
    omega_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        start = np.asarray(self.start, dtype=float)
        if start.shape != (3, 3) or not np.isfinite(start).all():
            raise InvalidInputError(f"orientation must be a finite 3x3 matrix, got {start!r}")
        if not np.allclose(start @ start.T, np.eye(3), atol=1e-9) or np.linalg.det(start) < 0:
            raise InvalidInputError("orientation must be a rotation matrix (orthonormal, det +1)")
        object.__setattr__(self, "start", start)
        object.__setattr__(
            self, "omega_rad_s", as_vector(self.omega_rad_s, 3, "angular velocity [rad/s]")
        )

    def rotation(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(R_d, ω_d)`` at ``t`` [s]."""
        if not self.omega_rad_s.any():
            return self.start, self.omega_rad_s
        return pin.exp3(self.omega_rad_s * t) @ self.start, self.omega_rad_s


@dataclass(frozen=True)
class PoseTrajectory:
    """A position path with an orientation path: the desired pose of a ``pose`` task (m = 6).

    Called as a :class:`Trajectory` it gives the position part; :meth:`rotation` the
    orientation part (:class:`OrientationPath`).
    """

    path: Trajectory
    orientation: OrientationPath

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired position [m] and velocity [m/s] at ``t`` (see :class:`Trajectory`)."""
        return self.path(t)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The position part at every time of ``t`` [s] (see :func:`sample_path`)."""
        return sample_path(self.path, t)

    def rotation(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired rotation (3, 3) and world angular velocity [rad/s] at ``t``."""
        return self.orientation.rotation(t)


# ----------------------------------------------------------------------------- key types
def vector3(value: Any, name: str) -> np.ndarray:
    """A point or direction: exactly 3 finite numbers [m]."""
    return np.array(check_numbers(value, name, 3))


def number(value: Any, name: str) -> float:
    """A finite number (not a bool)."""
    return check_number(value, name)


def positive(value: Any, name: str) -> float:
    """A finite number > 0."""
    return check_number(value, name, minimum=0.0, strict=True)


def points3(value: Any, name: str) -> np.ndarray:
    """At least two rows of exactly 3 finite numbers [m] (a row with more or fewer is an error)."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple, np.ndarray)):
        raise InvalidInputError(f"{name} must be a list of [x, y, z] rows, got {value!r}")
    _at_most_waypoints(len(value), name)
    rows = [vector3(row, f"{name}[{i}]") for i, row in enumerate(list(value))]
    if len(rows) < 2:
        raise InvalidInputError(f"{name} needs at least 2 points, got {len(rows)}")
    return np.array(rows)


def _at_most_waypoints(count: int, name: str, read_to_limit: bool = False) -> None:
    """A path of more than :data:`~rr_toolkit.core.limits.MAX_WAYPOINTS` points is refused.

    ``read_to_limit``: ``count`` was read only up to one past the limit (a file's rows).
    """
    if count > MAX_WAYPOINTS:
        shown = f"more than {MAX_WAYPOINTS}" if read_to_limit else str(count)
        raise InvalidInputError(
            f"{name} has {shown} points, over the limit of {MAX_WAYPOINTS} "
            "(rr_toolkit.core.limits.MAX_WAYPOINTS)"
        )


def durations(value: Any, name: str) -> np.ndarray:
    """A list of finite numbers > 0 [s] (at most one per waypoint)."""
    if isinstance(value, (list, tuple, np.ndarray)):
        _at_most_waypoints(len(value), name)
    items = check_numbers(value, name)
    for i, v in enumerate(items):
        positive(v, f"{name}[{i}]")
    return np.array(items)


def boolean(value: Any, name: str) -> bool:
    """``true`` or ``false`` (a number or a string such as ``"false"`` is an error)."""
    return check_bool(value, name)


def text(value: Any, name: str) -> str:
    """A non-empty string."""
    return check_str(value, name)


def _relative_path(value: Any, base_dir: Path) -> Any:
    if isinstance(value, str) and value and not Path(value).is_absolute():
        return str(base_dir / value)
    return value


def _relative_function(value: Any, base_dir: Path) -> Any:
    if isinstance(value, str) and ":" in value:
        module, _, attr = value.rpartition(":")
        if module.endswith(".py"):
            return f"{_relative_path(module, base_dir)}:{attr}"
    return value


#: Marks a :class:`Key` without a default (the table must give it).
REQUIRED: Any = object()


@dataclass(frozen=True)
class Key:
    """One key of a trajectory kind's table: its type check, meaning, default.

    Attributes:
        check: ``check(value, name) -> value`` raising InvalidInputError with ``name`` in it.
        doc: meaning and unit, for help texts.
        default: value when the key is absent; :data:`REQUIRED` if it must be given.
        relative: ``relative(value, folder)`` rewrites a file path relative to the folder of
            the scenario file that names it (``None``: not a path).
    """

    check: Callable[[Any, str], Any]
    doc: str
    default: Any = REQUIRED
    relative: Callable[[Any, Path], Any] | None = None


def _file_key(doc: str, relative: Callable[[Any, Path], Any] = _relative_path) -> Key:
    """A required :func:`text` key naming a file, read relative to the scenario file's folder.

    ``relative`` finds the path in the value (the whole value by default).
    """
    return Key(text, doc, relative=relative)


#: Trajectory kind -> its class (filled by :func:`register_trajectory`).
TRAJECTORY_KINDS: dict[str, type] = {}


def register_trajectory(cls: type) -> type:
    """Class decorator: register ``cls`` under ``cls.KIND`` with its ``KEYS``.

    The class declares ``KIND: str``, ``KEYS: dict[str, Key]`` and a classmethod
    ``from_keys(**values)`` receiving every key, checked and defaulted.
    """
    kind = getattr(cls, "KIND", None)
    if not isinstance(kind, str) or not isinstance(getattr(cls, "KEYS", None), dict):
        raise TypeError(f"{cls.__name__} needs KIND (a string) and KEYS (a dict of Key)")
    if kind in TRAJECTORY_KINDS and TRAJECTORY_KINDS[kind] is not cls:
        raise ValueError(f"trajectory kind {kind!r} is already registered")
    TRAJECTORY_KINDS[kind] = cls
    return cls


def trajectory_kinds() -> dict[str, dict[str, str]]:
    """Every kind with its keys: ``{kind: {key: "TYPE: meaning [unit] (default ...)"}}``.

    TYPE is the name of the key's check (``vector3``, ``number``, ``positive``, ``points3``,
    ``durations``, ``boolean``, ``text``...).
    """
    out: dict[str, dict[str, str]] = {}
    for kind, cls in sorted(TRAJECTORY_KINDS.items()):
        keys: dict[str, Key] = cls.KEYS  # type: ignore[attr-defined]
        out[kind] = {}
        for name, key in keys.items():
            line = f"{getattr(key.check, '__name__', 'value')}: {key.doc}"
            if key.default is not REQUIRED:
                line += f" (default {json.dumps(key.default)})"
            out[kind][name] = line
    return out


def _kind_class(spec: Mapping[str, Any], where: str) -> type:
    kind = spec.get("kind")
    if not isinstance(kind, str) or kind not in TRAJECTORY_KINDS:
        raise UnknownNameError("trajectory kind", str(kind), TRAJECTORY_KINDS, hint=f"(in {where})")
    return TRAJECTORY_KINDS[kind]


def resolve_paths(spec: Mapping[str, Any], base_dir: Path) -> dict[str, Any]:
    """A copy of the table with its file-path keys made relative to ``base_dir``."""
    out = dict(spec)
    cls = TRAJECTORY_KINDS.get(str(spec.get("kind")))
    if cls is not None:
        for name, key in cls.KEYS.items():  # type: ignore[attr-defined]
            if key.relative is not None and name in out:
                out[name] = key.relative(out[name], base_dir)
    return out


def check_trajectory_table(
    spec: Mapping[str, Any], where: str = "trajectory"
) -> tuple[type, dict[str, Any]]:
    """The kind's class and every key checked and defaulted (no file is read, nothing is run).

    An unknown kind or key, a missing required key or a value of the wrong type is an error
    naming ``where.key``.
    """
    if not isinstance(spec, Mapping):
        raise InvalidInputError(f"{where} must be a table with a 'kind', got {spec!r}")
    cls = _kind_class(spec, where)
    kind: str = cls.KIND  # type: ignore[attr-defined]
    keys: dict[str, Key] = cls.KEYS  # type: ignore[attr-defined]
    values: dict[str, Any] = {}
    for name, value in spec.items():
        if name == "kind":
            continue
        if name not in keys:
            raise UnknownNameError(f"key of trajectory kind {kind!r}", name, keys)
        values[name] = keys[name].check(value, f"{where}.{name}")
    for name, key in keys.items():
        if name not in values:
            if key.default is REQUIRED:
                raise InvalidInputError(f"{where}: trajectory kind {kind!r} needs the key {name!r}")
            values[name] = key.default
    return cls, values


def build_trajectory(spec: Mapping[str, Any], where: str = "trajectory") -> Trajectory:
    """Build the trajectory a ``{"kind": ..., key: value...}`` table describes.

    The table is checked by :func:`check_trajectory_table`, then the kind's ``from_keys``
    builds the object (reading its file, importing its function...).
    """
    cls, values = check_trajectory_table(spec, where)
    return cls.from_keys(**values)  # type: ignore[attr-defined]


# --------------------------------------------------------------------------------- kinds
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
            _at_most_waypoints(len(self.points), "waypoints")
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


#: Corners of the chapter's square (Sect. 2.4.4) [m].
SQUARE_CORNERS = ((0.3, 0.4, 0.4), (0.4, 0.3, 0.4), (0.3, 0.2, 0.2), (0.2, 0.3, 0.3))

#: The chapter's Sect. 2.4 paths on the JACO2, as trajectory tables [m, rad/s, s]: the
#: registered ``jaco2`` carries them as its own ``scenario_trajectories`` (robots/__init__.py),
#: so the built-in ``regulation``, ``circle`` and ``square`` run exactly these on it.
CHAPTER_TRAJECTORIES: dict[str, dict[str, Any]] = {
    "regulation": {"kind": "fixed", "point": [0.3, 0.4, 0.4]},
    "circle": {
        "kind": "circle",
        "center": [0.3, 0.3, 0.3],
        "radius_m": 0.1732,
        "omega_rad_s": 0.5,
        "tilt_rad": math.pi / 4,
    },
    "square": {"kind": "square", "period_s": 12.56},
}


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
class WaypointFile(Waypoints):
    """Waypoints read from a CSV file (:func:`waypoints_from_csv`)."""

    KIND: ClassVar[str] = "csv"
    KEYS: ClassVar[dict[str, Key]] = {
        "path": _file_key("CSV file x,y,z,duration_s (relative to the scenario file)"),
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
    _at_most_waypoints(len(rows), f"waypoint file {path}", read_to_limit=True)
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


def _import_callable(spec: str, name: str) -> Callable[..., Any]:
    """``"package.module:attr"`` or ``"path/file.py:attr"`` -> the object it names."""
    module_name, sep, attr = spec.rpartition(":")
    if not sep or not module_name or not attr:
        raise InvalidInputError(
            f"{name} must look like 'package.module:callable' or 'file.py:callable', got {spec!r}"
        )
    if module_name.endswith(".py"):
        path = Path(module_name)
        if not path.is_file():
            raise InvalidInputError(f"{name}: Python file not found: {path}")
        loader_spec = importlib.util.spec_from_file_location(path.stem, path)
        if loader_spec is None or loader_spec.loader is None:
            raise InvalidInputError(f"{name}: cannot load {path} as a Python module")
        module = importlib.util.module_from_spec(loader_spec)
        try:
            loader_spec.loader.exec_module(module)
        except Exception as exc:  # the user's file: its failure becomes one clear line
            raise InvalidInputError(
                f"{name}: running {path} failed: {type(exc).__name__}: {exc}"
            ) from exc
    else:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            raise InvalidInputError(f"{name}: cannot import {module_name!r} ({exc})") from None
    target: Any = module
    for part in attr.split("."):
        if not hasattr(target, part):
            raise InvalidInputError(f"{name}: {module_name!r} has no attribute {attr!r}")
        target = getattr(target, part)
    return target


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


@register_trajectory
class FunctionTrajectory:
    """Wrap a user callable ``fn(t) -> (x_d, xd_dot)``; outputs are checked at every call.

    From a scenario: ``kind = "python"``, ``function = "package.module:callable"`` (or
    ``"file.py:callable"``, relative to the scenario file); it is called once at t = 0 when
    the scenario is loaded, so a wrong return is an error before the run.
    """

    KIND: ClassVar[str] = "python"
    KEYS: ClassVar[dict[str, Key]] = {
        "function": _file_key(
            "'package.module:callable' or 'file.py:callable' returning (x_d, xd_dot) at t [s]",
            _relative_function,
        )
    }

    def __init__(self, fn: Callable[[float], tuple[Any, Any]]) -> None:
        if not callable(fn):
            raise InvalidInputError(f"trajectory must be callable, got {fn!r}")
        self._fn = fn

    @classmethod
    def from_keys(cls, function: str) -> FunctionTrajectory:
        """From the checked keys of a ``kind = "python"`` table (probed once at t = 0)."""
        fn = _import_callable(function, "trajectory.function")
        if not callable(fn):
            raise InvalidInputError(f"trajectory.function {function!r} is not callable")
        trajectory = cls(fn)
        try:
            trajectory(0.0)
        except InvalidInputError:
            raise
        except Exception as exc:  # the user's callable: its failure becomes one clear line
            raise InvalidInputError(
                f"trajectory.function {function!r} failed at t = 0: {type(exc).__name__}: {exc}"
            ) from exc
        return trajectory

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """See :class:`Trajectory`; the callable's own exception becomes one clear error."""
        try:
            out = self._fn(t)
        except InvalidInputError:
            raise
        except Exception as exc:  # the user's callable: its failure names the time
            name = getattr(self._fn, "__qualname__", repr(self._fn))
            raise InvalidInputError(
                f"trajectory function {name} failed at t = {t:g} s: {type(exc).__name__}: {exc}"
            ) from exc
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
