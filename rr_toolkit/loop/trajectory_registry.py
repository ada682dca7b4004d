"""Desired paths x_d(t), ẋ_d(t) [m, m/s]: the :class:`Trajectory` protocol and the kinds' registry.

Every trajectory is a callable ``traj(t) -> (x_d, xd_dot)``; a pose task adds an
:class:`OrientationPath` (:class:`PoseTrajectory`).  A trajectory *kind* — what a scenario's
``[trajectory]`` table names with ``kind = "..."`` — is one class registered with
:func:`register_trajectory`; :func:`build_trajectory` checks a table against its ``KEYS`` and
builds it.  The built-in kinds register when :mod:`rr_toolkit.loop.trajectories` is imported
(import that module, not this one, to build a table).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pinocchio as pin

from rr_toolkit.core._validation import as_vector
from rr_toolkit.core.errors import InvalidInputError, RRToolkitError, UnknownNameError
from rr_toolkit.core.registry import Registry
from rr_toolkit.loop.trajectory_keys import REQUIRED, Key

__all__ = [
    "TRAJECTORIES",
    "TRAJECTORY_ENTRY_POINT_GROUP",
    "TRAJECTORY_KINDS",
    "OrientationPath",
    "PoseTrajectory",
    "Trajectory",
    "build_trajectory",
    "check_trajectory_table",
    "register_trajectory",
    "resolve_paths",
    "sample_path",
    "trajectory_kinds",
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


#: The entry-point group of trajectory kinds a third-party package adds (each a class with
#: ``KIND``, ``KEYS`` and ``from_keys``; the built-ins register with :func:`register_trajectory`).
TRAJECTORY_ENTRY_POINT_GROUP = "rr_toolkit.trajectories"


def _kind_checked(name: str, value: str, cls: object) -> type:
    """What a trajectory entry point must hold: a class whose ``KIND`` is the entry point's."""
    if not isinstance(cls, type) or getattr(cls, "KIND", None) != name:
        raise RRToolkitError(
            f"trajectory entry point {name!r} ({value}) holds {cls!r}, not a class with "
            f"KIND = {name!r}, KEYS and from_keys"
        )
    return cls


#: Trajectory kinds by name: :func:`register_trajectory`'s plus the entry points'.
TRAJECTORIES: Registry[type] = Registry(
    TRAJECTORY_ENTRY_POINT_GROUP, "trajectory kind", check=_kind_checked
)
#: Trajectory kind -> its class, as registered in code (:func:`register_trajectory`).
TRAJECTORY_KINDS: dict[str, type] = TRAJECTORIES.registered


def register_trajectory(cls: type) -> type:
    """Class decorator: register ``cls`` under ``cls.KIND`` with its ``KEYS``.

    The class declares ``KIND: str``, ``KEYS: dict[str, Key]`` and a classmethod
    ``from_keys(**values)`` receiving every key, checked and defaulted.
    """
    kind = getattr(cls, "KIND", None)
    if not isinstance(kind, str) or not isinstance(getattr(cls, "KEYS", None), dict):
        raise TypeError(f"{cls.__name__} needs KIND (a string) and KEYS (a dict of Key)")
    return TRAJECTORIES.register(kind, cls)


def trajectory_kinds() -> dict[str, dict[str, str]]:
    """Every kind with its keys: ``{kind: {key: "TYPE: meaning [unit] (default ...)"}}``.

    TYPE is the name of the key's check (``vector3``, ``number``, ``positive``, ``points3``,
    ``durations``, ``boolean``, ``text``...).
    """
    out: dict[str, dict[str, str]] = {}
    for kind in TRAJECTORIES.names():
        keys: dict[str, Key] = TRAJECTORIES.get(kind).KEYS  # type: ignore[attr-defined]
        out[kind] = {}
        for name, key in keys.items():
            line = f"{getattr(key.check, '__name__', 'value')}: {key.doc}"
            if key.default is not REQUIRED:
                line += f" (default {json.dumps(key.default)})"
            out[kind][name] = line
    return out


def _kind_class(spec: Mapping[str, Any], where: str) -> type:
    return TRAJECTORIES.get(spec.get("kind"), hint=f"(in {where})")  # type: ignore[arg-type]


def resolve_paths(spec: Mapping[str, Any], base_dir: Path) -> dict[str, Any]:
    """A copy of the table with its file-path keys made relative to ``base_dir``."""
    out = dict(spec)
    kind = str(spec.get("kind"))
    cls = TRAJECTORIES.get(kind) if kind in TRAJECTORIES else None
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
