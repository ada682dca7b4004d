"""Plants: what turns the controller's joint-velocity command u into joint angles θ, by name.

:class:`~rr_toolkit.loop.kinematic_plant.KinematicPlant` is the chapter's plant: ``θ ← θ + u·dt``,
u applied exactly and at once, held over the control period.
:class:`~rr_toolkit.loop.dynamic_plant.DynamicPlant` is an arm with mass (SPEC §5, "Plants"): the
TRUE robot's rigid-body dynamics under a joint servo that tracks u
(:mod:`rr_toolkit.loop.servo`), and :class:`~rr_toolkit.loop.mujoco_plant.MujocoPlant` is the
same plant simulated by MuJoCo.  The controller above a plant is unchanged: it sees only θ.

Every plant offers one small interface, :class:`Plant`, which is all the simulator calls:
``reset(theta0)``, ``check_run(dt_s, cycles)``, ``step(u, dt_s) -> theta``,
``set_estimate(a_hat)``, ``theta``, ``velocity``, ``statistics()`` (a :class:`PlantStatistics`),
its ``name`` and whether it has ``dynamics`` of its own (then the simulator hands it â every
period and logs ‖θ̇ − u‖).

Plants are found by name in :data:`PLANTS`, a :class:`~rr_toolkit.core.registry.Registry` of the
entry-point group :data:`PLANT_ENTRY_POINT_GROUP` (the built-ins are declared in
``pyproject.toml``; a third-party package declares its own the same way): each entry is a class
or factory called as ``factory(robot, **settings)``, whose keyword parameters are the plant's
settings (:func:`plant_settings`).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from rr_toolkit.core.errors import InvalidInputError, RRToolkitError, UnknownNameError
from rr_toolkit.core.registry import Registry
from rr_toolkit.model.robot import Robot

__all__ = [
    "PLANTS",
    "PLANT_ENTRY_POINT_GROUP",
    "JointState",
    "Plant",
    "PlantStatistics",
    "check_number",
    "check_period",
    "make_plant",
    "plant_settings",
]


@dataclass(frozen=True)
class PlantStatistics:
    """What a plant measured over a run (since the last ``reset``).

    ``velocity_error_*``: ‖θ̇ − u‖₂ [rad/s] sampled after every inner step, u being the command
    the controller sent in that period (so an actuation delay shows here too).
    ``time_at_torque_limit_s``: per joint, how long its torque was at its limit [s].
    ``time_scaled_s``: how long ``computed-torque`` scaled the whole demand (s < 1) [s].
    """

    periods: int
    inner_steps: int
    velocity_error_max_rad_s: float
    velocity_error_rms_rad_s: float
    time_at_torque_limit_s: tuple[float, ...]
    max_abs_torque_Nm: tuple[float, ...]
    time_scaled_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict of the fields (tuples as lists)."""
        fields = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in fields.items()}


class Plant(Protocol):
    """The interface the simulator drives, once per control period."""

    #: The plant's registry name (``log.meta["plant"]``).
    name: str
    #: Whether the plant has dynamics of its own: the simulator then calls :meth:`set_estimate`
    #: with â every period and logs ‖θ̇ − u‖ (``log.velocity_error``).  ``False``: θ̇ = u exactly.
    dynamics: bool
    # Optional: ``fresh_state = True`` when each :meth:`step` returns a new float64 θ of length n
    # and the plant keeps neither u nor â (the simulator then skips checking θ and copying u, â).

    @property
    def theta(self) -> np.ndarray:
        """Current joint angles θ [rad] (a copy)."""
        ...

    @property
    def velocity(self) -> np.ndarray:
        """Current joint velocities θ̇ [rad/s] (a copy)."""
        ...

    def reset(self, theta0: np.ndarray) -> None:
        """Start at rest at ``theta0`` [rad] and clear the statistics."""
        ...

    def check_run(self, dt_s: float, cycles: int) -> None:
        """Refuse (InvalidInputError) a run of ``cycles`` periods of ``dt_s`` [s] it cannot do."""
        ...

    def step(self, u: np.ndarray, dt_s: float) -> np.ndarray:
        """Apply command ``u`` [rad/s] for one control period ``dt_s`` [s]; return θ [rad]."""
        ...

    def set_estimate(self, params: np.ndarray) -> None:
        """Hand the plant the controller's current estimate â [m] (used by the servo's model)."""
        ...

    def statistics(self) -> PlantStatistics:
        """What the plant measured since the last reset."""
        ...


def check_period(dt_s: float) -> float:
    """``dt_s`` as a float if it is a finite control period > 0 [s], else InvalidInputError."""
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise InvalidInputError(f"dt_s (control period) must be a finite value > 0 [s], got {dt_s}")
    return float(dt_s)


def check_number(value: Any, name: str, unit: str, *, positive: bool = True) -> float:
    """A finite real setting (> 0, or >= 0); a bool or a string is refused, naming the type."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise InvalidInputError(
            f"{name} must be a number [{unit}], got {value!r} ({type(value).__name__})"
        )
    number = float(value)
    if not (math.isfinite(number) and (number > 0 if positive else number >= 0)):
        bound = "> 0" if positive else ">= 0"
        raise InvalidInputError(f"{name} must be a finite value {bound} [{unit}], got {value!r}")
    return number


class JointState:
    """θ and θ̇ of a plant, read as copies."""

    _theta: np.ndarray
    _v: np.ndarray

    @property
    def theta(self) -> np.ndarray:
        """Current joint angles θ [rad] (a copy)."""
        return self._theta.copy()

    @property
    def velocity(self) -> np.ndarray:
        """Current joint velocities θ̇ [rad/s] (a copy; the kinematic plant's is the last u)."""
        return self._v.copy()


#: The entry-point group of plants.
PLANT_ENTRY_POINT_GROUP = "rr_toolkit.plants"


def _factory(name: str, value: str, obj: object) -> Callable[..., Plant]:
    if not callable(obj):
        raise RRToolkitError(
            f"plant entry point {name!r} ({value}) holds a {type(obj).__name__}, not a class or "
            "factory called as factory(robot, **settings)"
        )
    return obj


#: Plants by name (``mujoco`` needs ``pip install 'rr-toolkit[mujoco]'``): what
#: :func:`make_plant` and ``--plant`` accept.
PLANTS: Registry[Callable[..., Plant]] = Registry(PLANT_ENTRY_POINT_GROUP, "plant", check=_factory)


def plant_settings(kind: str) -> tuple[str, ...]:
    """The keyword settings plant ``kind`` takes: its factory's parameters after ``robot``."""
    return tuple(inspect.signature(PLANTS.get(kind)).parameters)[1:]


def make_plant(kind: str, robot: Robot, **settings: Any) -> Plant:
    """A plant by name (:data:`PLANTS`) for ``robot``, with its ``settings``.

    Raises:
        UnknownNameError: unknown ``kind``, or a setting ``kind`` does not take.
        SolverUnavailableError: ``mujoco`` without the MuJoCo package (names the pip command).
        RRToolkitError: the plant's entry point is broken.
    """
    factory = PLANTS.get(kind)
    valid = plant_settings(kind)
    unknown = sorted(set(settings) - set(valid))
    if unknown:
        raise UnknownNameError(f"setting of the {kind} plant", unknown[0], valid)
    return factory(robot, **settings)
