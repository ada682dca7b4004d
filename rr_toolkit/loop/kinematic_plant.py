"""The chapter's plant: ``θ ← θ + u·dt``, u applied exactly and at once, held over the period."""

from __future__ import annotations

import math

import numpy as np

from rr_toolkit.core._validation import FLOAT64, as_shaped
from rr_toolkit.core.compiled import LazyKernel
from rr_toolkit.loop.plant import JointState, PlantStatistics, check_period
from rr_toolkit.model.robot import Robot

__all__ = ["KinematicPlant"]


class KinematicPlant(JointState):
    """The chapter's plant: ``θ ← θ + u·dt``, u held over the period (θ̇ = u exactly)."""

    name = "kinematic"
    dynamics = False
    #: Each :meth:`step` returns a new float64 θ of length n and keeps neither u nor â, so the
    #: simulator neither checks θ nor copies u and â for it (the optional ``fresh_state`` of a
    #: plant; absent means False).
    fresh_state = True

    def __init__(self, robot: Robot) -> None:
        self._robot = robot
        self.reset(robot.default_theta)

    def reset(self, theta0: np.ndarray) -> None:
        """Start at rest at ``theta0`` [rad]."""
        self._theta = self._robot.check_theta(theta0).copy()
        self._v = np.zeros(self._robot.n)
        self._periods = 0
        self._dt_s = math.nan  # the last checked control period [s]

    def check_run(self, dt_s: float, cycles: int) -> None:
        """Any positive period will do: one step per period."""
        check_period(dt_s)

    def set_estimate(self, params: np.ndarray) -> None:
        """Nothing to do: the kinematic plant has no model-based joint controller."""

    def step(self, u: np.ndarray, dt_s: float) -> np.ndarray:
        """``θ ← θ + u·dt_s``; returns θ [rad] (a copy).

        One compiled call (:func:`~rr_toolkit.core.compiled.euler_step_reference`) for a float64
        u of length n, the simulator's; anything else is converted first.
        """
        if dt_s != self._dt_s:  # checked once per period value, not every cycle
            self._dt_s = check_period(dt_s)
        if not (
            type(u) is np.ndarray
            and u.dtype is FLOAT64
            and u.shape == self._v.shape
            and u.flags.carray
        ):
            u = as_shaped(u, self._v.shape, "u", " (one speed per joint)")
        self._euler_step(self._theta, u, self._dt_s, self._v)  # both updated in place
        self._periods += 1
        return self._theta.copy()

    _euler_step = LazyKernel("euler_step")

    def state_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """θ and θ̇ themselves (not copies), for a compiled loop that steps this plant in place.

        (:class:`rr_toolkit.loop.compiled_loop.CompiledLoop`: ``θ ← θ + u·dt``, θ̇ = u, the
        arithmetic of :meth:`step`; it then calls :meth:`count_periods`.)
        """
        return self._theta, self._v

    def count_periods(self, periods: int) -> None:
        """Count ``periods`` steps made on :meth:`state_arrays` outside :meth:`step`."""
        self._periods += periods

    def statistics(self) -> PlantStatistics:
        """One step per period, no tracking error, no torques."""
        zeros = (0.0,) * self._robot.n
        return PlantStatistics(self._periods, self._periods, 0.0, 0.0, zeros, zeros)
