"""The checks of a :class:`~rr_toolkit.loop.controller.Controller`'s inputs beyond their types.

The step's: the pose task's orientation tuple, and the error naming a non-finite input (the
step refuses a NaN or infinite θ, x, x_d, ẋ_d or orientation with the controller's state
unchanged).  The controller's attributes when assigned (``attribute_checks``): a law, a
configuration, an estimate, limits of the robot's size, each named when it is something else.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rr_toolkit.core._validation import FLOAT64, as_shaped, as_vector
from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.loop.adaptation import AdaptationLaw, adaptation_names
from rr_toolkit.loop.controller_config import ControllerConfig
from rr_toolkit.model.definition import Limits
from rr_toolkit.model.kinematics import KinematicModel

__all__ = [
    "checked_config",
    "checked_estimate",
    "checked_law",
    "checked_limits",
    "checked_orientation",
    "frozen",
    "ready",
    "refuse_non_finite",
]


def checked_orientation(
    orientation: Any,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(R, R_d, ω_d)`` as real float arrays of shapes (3, 3), (3, 3), (3,); else a clear error."""
    if not isinstance(orientation, (tuple, list)) or len(orientation) != 3:
        raise InvalidInputError(
            "orientation must be a tuple (R, R_d, omega_d): measured and desired 3x3 rotations "
            f"and the desired angular velocity [rad/s], got {type(orientation).__name__}"
        )
    rotation, rotation_d, omega_d = orientation
    return (
        _shaped(rotation, (3, 3), "orientation R"),
        _shaped(rotation_d, (3, 3), "orientation R_d"),
        _shaped(omega_d, (3,), "omega_d"),
    )


def ready(value: Any, shape: tuple[int, ...]) -> bool:
    """Whether ``value`` goes to the compiled arithmetic as it is (else it is converted first).

    That is a float64 array of ``shape``, C-contiguous, aligned and writable (numpy's
    ``carray``): a strided, unaligned or read-only array would make numba compile the kernels
    anew for its type.
    """
    return (
        type(value) is np.ndarray
        and value.dtype is FLOAT64
        and value.shape == shape
        and value.flags.carray
    )


def refuse_non_finite(
    theta: np.ndarray,
    x: np.ndarray,
    x_d: np.ndarray,
    xd_dot: np.ndarray,
    orientation: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
) -> None:
    """Raise InvalidInputError naming the first of the step's inputs with a non-finite entry."""
    named = [("theta", theta), ("x", x), ("x_d", x_d), ("xd_dot", xd_dot)]
    if orientation is not None:
        named += zip(("orientation R", "orientation R_d", "omega_d"), orientation, strict=True)
    for name, value in named:
        bad = ~np.isfinite(value)
        if bad.any():
            where = [list(map(int, i)) if value.ndim > 1 else int(i[0]) for i in np.argwhere(bad)]
            raise InvalidInputError(f"{name} has non-finite entries at indices {where}: {value}")


def _shaped(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    """:func:`as_shaped` with its common case first: a float array of ``shape`` as it is."""
    return value if ready(value, shape) else as_shaped(value, shape, name)


def checked_law(controller: Any, value: Any) -> AdaptationLaw:
    """An assigned ``adaptation``: an :class:`~rr_toolkit.loop.adaptation.AdaptationLaw`."""
    if not isinstance(value, AdaptationLaw):
        raise InvalidInputError(
            f"adaptation must be an AdaptationLaw instance, got {type(value).__name__}; make one "
            f"with rr_toolkit.loop.adaptation.make_adaptation(name, gamma, a0), name one of "
            f"{', '.join(adaptation_names())}"
        )
    if value.l != controller.robot.l:
        raise InvalidInputError(
            f"adaptation must adapt {controller.robot.l} parameters, this law has {value.l}"
        )
    return value


def checked_config(controller: Any, value: Any) -> ControllerConfig:
    """An assigned ``config``: a :class:`ControllerConfig`."""
    if not isinstance(value, ControllerConfig):
        raise InvalidInputError(f"config must be a ControllerConfig, got {type(value).__name__}")
    return value


def checked_estimate(controller: Any, value: Any) -> KinematicModel:
    """An assigned ``estimate``: a model of the controller's robot (``robot.model(a)``)."""
    if not isinstance(value, KinematicModel) or value.n != controller.robot.n:
        raise InvalidInputError(
            f"estimate must be the robot's model with {controller.robot.n} joints "
            f"(controller.robot.model(a_hat)), got {type(value).__name__}"
        )
    return value


def frozen(limits: Limits) -> Limits:
    """Read-only copies of ``limits``: every path reads Ω from them (assign new Limits instead)."""
    lower, upper = limits.lower.copy(), limits.upper.copy()
    lower.flags.writeable = upper.flags.writeable = False
    return Limits(lower, upper)


def checked_limits(name: str, optional: bool) -> Any:
    """The check of an assigned ``name`` (``speed_limits``; ``joint_limits``, None allowed).

    Limits of n numbers each (±inf allowed, not NaN), lower ≤ upper, kept as :func:`frozen`
    copies.
    """

    def check(controller: Any, value: Any) -> Limits | None:
        if value is None and optional:
            return None
        n = controller.robot.n
        if not isinstance(value, Limits):
            none = " or None" if optional else ""
            raise InvalidInputError(
                f"{name} must be a rr_toolkit Limits(lower, upper) of {n} values each{none}, "
                f"got {type(value).__name__}"
            )
        lower = as_vector(value.lower, n, f"{name}.lower", allow_inf=True)
        upper = as_vector(value.upper, n, f"{name}.upper", allow_inf=True)
        if np.any(lower > upper):
            raise InvalidInputError(f"{name} must have lower <= upper, got {lower} > {upper}")
        return frozen(Limits(lower, upper))

    return check
