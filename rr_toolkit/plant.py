"""Plants: what turns the controller's joint-velocity command u into joint angles θ.

:class:`KinematicPlant` is the chapter's plant: ``θ ← θ + u·dt``, u applied exactly and at once,
held over the control period.  :class:`DynamicPlant` is an arm with mass (SPEC §5, "Plants"):
the TRUE robot's rigid-body dynamics ::

    M(θ) θ̈ + h(θ, θ̇) = τ − f_v ⊙ θ̇                       (Pinocchio's ABA)

integrated at an inner rate (default 10 kHz), with τ from a velocity loop per joint that runs at
that inner rate and tracks u::

    τ = clip( ĝ(θ) + K_p ⊙ (u − θ̇) + K_i ⊙ ∫(u − θ̇) dt,  ±τ_max )

``ĝ`` is the gravity torque of a model (by default the controller's ESTIMATED one: a Pinocchio
model with the estimated joint placements â, updated with :meth:`DynamicPlant.set_estimate`),
``τ_max`` the URDF effort limits (a joint's integral pauses while its torque is clipped),
``f_v`` viscous friction.  u can reach the joints a whole
number of control periods late (``delay_periods``).  The controller above a plant is unchanged:
it sees only θ (and x computed from θ).

Both plants share one small interface (:class:`Plant`): ``reset(theta0)``,
``step(u, dt_s) -> theta``, ``set_estimate(a_hat)``, ``theta``, ``velocity`` and
``statistics()`` (what a run's summary shows).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ._validation import FLOAT64, as_shaped, as_vector
from .compiled import LazyKernel
from .errors import InvalidInputError, RRToolkitError, UnknownNameError
from .robot import DynamicModel, Robot

__all__ = [
    "DYNAMIC_PLANT_SETTINGS",
    "DEFAULT_BANDWIDTH_HZ",
    "DEFAULT_INNER_RATE_HZ",
    "GRAVITY_MODELS",
    "INTEGRATORS",
    "PLANTS",
    "PerJoint",
    "TORQUE_LIMITS",
    "DynamicPlant",
    "KinematicPlant",
    "Plant",
    "PlantStatistics",
    "make_plant",
    "velocity_loop_gains",
]

#: A value per joint, or one value for every joint.
PerJoint = float | Sequence[float] | np.ndarray

#: Rate of the dynamics integration and of the joint velocity loops [Hz].
DEFAULT_INNER_RATE_HZ = 10_000.0
#: Default velocity-loop bandwidth ω/2π [Hz] of :func:`velocity_loop_gains`: about the
#: stiffest whose explicit integration at 10 kHz stays stable over random poses of every
#: built-in robot (see :class:`DynamicPlant`).
DEFAULT_BANDWIDTH_HZ = 20.0
#: Integrators of the inner step: semi-implicit (symplectic) Euler, or classic RK4.
INTEGRATORS = ("euler", "rk4")
#: Whose gravity the velocity loop compensates: the controller's estimate, the true robot's,
#: or none (the integral term then has to hold the arm up).
GRAVITY_MODELS = ("estimated", "true", "none")
#: Torque limits: the URDF effort limits, or none.
TORQUE_LIMITS = ("urdf", "none")
#: Names accepted by :func:`make_plant`.
PLANTS = ("kinematic", "dynamic")
# Largest h·λ_max(M⁻¹K_p) accepted at the start pose: explicit Euler on θ̈ = −M⁻¹K_p θ̇
# diverges beyond 2 (RK4 beyond 2.79); half of that leaves room for the pose-dependence of M.
_STIFFNESS_MARGIN = 1.0
# A velocity error no arm reaches [rad/s]: beyond it (or at NaN) the plant has diverged.
_RUNAWAY_RAD_S = 1e3


@dataclass(frozen=True)
class PlantStatistics:
    """What a plant measured over a run (since the last ``reset``).

    ``velocity_error_*``: ‖θ̇ − u‖₂ [rad/s] sampled after every inner step, u being the command
    the controller sent in that period (so an actuation delay shows here too).
    ``time_at_torque_limit_s``: per joint, how long its torque was clipped [s].
    """

    periods: int
    inner_steps: int
    velocity_error_max_rad_s: float
    velocity_error_rms_rad_s: float
    time_at_torque_limit_s: tuple[float, ...]
    max_abs_torque_Nm: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict of the fields (tuples as lists)."""
        fields = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in fields.items()}


class Plant(Protocol):
    """The interface the simulator drives, once per control period."""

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

    def step(self, u: np.ndarray, dt_s: float) -> np.ndarray:
        """Apply command ``u`` [rad/s] for one control period ``dt_s`` [s]; return θ [rad]."""
        ...

    def set_estimate(self, params: np.ndarray) -> None:
        """Hand the plant the controller's current estimate â [m] (used by gravity compensation)."""
        ...

    def statistics(self) -> PlantStatistics:
        """What the plant measured since the last reset."""
        ...


def _check_period(dt_s: float) -> float:
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise InvalidInputError(f"dt_s (control period) must be a finite value > 0 [s], got {dt_s}")
    return float(dt_s)


class _JointState:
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


class KinematicPlant(_JointState):
    """The chapter's plant: ``θ ← θ + u·dt``, u held over the period (θ̇ = u exactly)."""

    def __init__(self, robot: Robot) -> None:
        self._robot = robot
        self.reset(robot.default_theta)

    def reset(self, theta0: np.ndarray) -> None:
        """Start at rest at ``theta0`` [rad]."""
        self._theta = self._robot.check_theta(theta0).copy()
        self._v = np.zeros(self._robot.n)
        self._periods = 0
        self._dt_s = math.nan  # the last checked control period [s]

    def set_estimate(self, params: np.ndarray) -> None:
        """Nothing to do: the kinematic plant has no model-based joint controller."""

    def step(self, u: np.ndarray, dt_s: float) -> np.ndarray:
        """``θ ← θ + u·dt_s``; returns θ [rad] (a copy).

        One compiled call (:func:`~rr_toolkit.compiled.euler_step_reference`) for a float64
        u of length n, the simulator's; anything else is converted first.
        """
        if dt_s != self._dt_s:  # checked once per period value, not every cycle
            self._dt_s = _check_period(dt_s)
        if not (type(u) is np.ndarray and u.dtype is FLOAT64 and u.shape == self._v.shape):
            u = as_shaped(u, self._v.shape, "u", " (one speed per joint)")
        self._euler_step(self._theta, u, self._dt_s, self._v)  # both updated in place
        self._periods += 1
        return self._theta.copy()

    _euler_step = LazyKernel("euler_step")

    def statistics(self) -> PlantStatistics:
        """One step per period, no tracking error, no torques."""
        zeros = (0.0,) * self._robot.n
        return PlantStatistics(self._periods, self._periods, 0.0, 0.0, zeros, zeros)


def velocity_loop_gains(
    robot: Robot, bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ, theta: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Default PI gains ``(K_p [N·m·s/rad], K_i [N·m/rad])`` of the joint velocity loops.

    Each joint is tuned as a critically damped PI on a pure inertia: with ω = 2π·bandwidth and
    the joint's effective inertia m_i = 1 / (M(θ)⁻¹)_ii of the TRUE robot (what joint i feels
    with the others free, at ``theta``, default the robot's default pose), ``K_p = 2 ω m_i``
    and ``K_i = ω² m_i`` place both poles of ``m s² + K_p s + K_i`` at −ω.  Coupled joints
    make some modes slower and less damped than that (jaco2's 60° wrist most of all).
    """
    if not (math.isfinite(bandwidth_hz) and bandwidth_hz > 0):
        raise InvalidInputError(f"bandwidth_hz must be a finite value > 0 [Hz], got {bandwidth_hz}")
    pose = robot.default_theta if theta is None else robot.check_theta(theta)
    inertia = robot.dynamics_model(robot.true_parameters).mass_matrix(pose)
    effective = 1.0 / np.diag(np.linalg.inv(inertia))
    omega = 2.0 * math.pi * bandwidth_hz
    return 2.0 * omega * effective, omega**2 * effective


def _check_choice(kind: str, value: str, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise UnknownNameError(kind, value, choices)
    return value


def _gain(value: PerJoint, n: int, name: str) -> np.ndarray:
    array = as_vector(np.full(n, value) if np.ndim(value) == 0 else value, n, name)
    if np.any(array < 0):
        raise InvalidInputError(f"{name} must be >= 0, got {array}")
    return array


class DynamicPlant(_JointState):
    """An arm with mass: the TRUE robot's ABA under per-joint PI velocity loops (module doc).

    Args:
        robot: the robot; its TRUE parameters are the plant's placements.
        inner_rate_hz: rate of the integration and of the velocity loops [Hz].
        integrator: ``"euler"`` (semi-implicit: θ̇ first, then θ with the new θ̇) or ``"rk4"``;
            either way τ is held over an inner step, as a discrete joint controller holds it.
        bandwidth_hz: velocity-loop bandwidth of :func:`velocity_loop_gains` [Hz].
        kp_Nms_per_rad, ki_Nm_per_rad: explicit gains (scalar or per joint) instead.
        gravity: ``"estimated"`` (the model with placements ``estimate``, default the nominal
            parameters; see :meth:`set_estimate`), ``"true"`` or ``"none"``.
        estimate: parameters â [m] of the gravity-compensation model.
        friction_Nms_per_rad: viscous friction f_v (scalar or per joint); default the URDF's
            ``<dynamics damping>`` (0 on jaco2 and kinova, 0.003 on panda).
        torque_limits: ``"urdf"`` (clip at the URDF effort limits) or ``"none"``.
        delay_periods: u reaches the joints this many control periods late (0 before).

    Raises:
        InvalidInputError: a value out of range, or gains too stiff for the inner rate
            (h·λ_max(M⁻¹K_p) > 1 at the default pose: explicit integration would diverge).

    Fixed gains meet a pose-dependent M(θ): with the default design at 20 Hz and 10 kHz, the
    largest h·λ_max(M⁻¹K_p) over 200 random poses is 1.5 (jaco2), 1.7 (kinova) and 0.9
    (panda), inside Euler's limit of 2.  :meth:`reset` checks the start pose, and a run that
    diverges anyway raises :class:`~rr_toolkit.errors.RRToolkitError` instead of returning NaN.
        UnknownNameError: an unknown integrator, gravity model or torque-limit choice.
    """

    def __init__(
        self,
        robot: Robot,
        *,
        inner_rate_hz: float = DEFAULT_INNER_RATE_HZ,
        integrator: str = "euler",
        bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ,
        kp_Nms_per_rad: PerJoint | None = None,
        ki_Nm_per_rad: PerJoint | None = None,
        gravity: str = "estimated",
        estimate: np.ndarray | None = None,
        friction_Nms_per_rad: PerJoint | None = None,
        torque_limits: str = "urdf",
        delay_periods: int = 0,
    ) -> None:
        n = robot.n
        if not (math.isfinite(inner_rate_hz) and inner_rate_hz > 0):
            raise InvalidInputError(
                f"inner_rate_hz must be a finite value > 0 [Hz], got {inner_rate_hz}"
            )
        if (
            isinstance(delay_periods, bool)
            or not isinstance(delay_periods, int)
            or delay_periods < 0
        ):
            raise InvalidInputError(f"delay_periods must be an integer >= 0, got {delay_periods!r}")
        self._robot = robot
        self.inner_rate_hz = float(inner_rate_hz)
        self.integrator = _check_choice("integrator", integrator, INTEGRATORS)
        self.gravity_model = _check_choice("gravity model", gravity, GRAVITY_MODELS)
        limits = _check_choice("torque-limit choice", torque_limits, TORQUE_LIMITS)
        self.delay_periods = delay_periods
        self._true = robot.dynamics_model(robot.true_parameters)
        self._compensation: DynamicModel | None = None
        if gravity == "true":
            self._compensation = self._true
        elif gravity == "estimated":
            params = robot.nominal_parameters if estimate is None else estimate
            self._compensation = robot.dynamics_model(params)
        kp, ki = velocity_loop_gains(robot, bandwidth_hz)
        #: Velocity-loop gains K_p [N·m·s/rad] and K_i [N·m/rad], per joint.
        self.kp_Nms_per_rad = (
            kp if kp_Nms_per_rad is None else _gain(kp_Nms_per_rad, n, "kp_Nms_per_rad")
        )
        self.ki_Nm_per_rad = (
            ki if ki_Nm_per_rad is None else _gain(ki_Nm_per_rad, n, "ki_Nm_per_rad")
        )
        #: Viscous friction f_v [N·m·s/rad], per joint.
        self.friction_Nms_per_rad = (
            self._true.damping_Nms_per_rad
            if friction_Nms_per_rad is None
            else _gain(friction_Nms_per_rad, n, "friction_Nms_per_rad")
        )
        self._frictionless = not np.any(self.friction_Nms_per_rad)
        #: Torque limits τ_max [N·m] per joint (``inf`` with ``torque_limits="none"``).
        self.torque_limits_Nm = (
            self._true.effort_limits_Nm if limits == "urdf" else np.full(n, np.inf)
        )
        self.reset(robot.default_theta)

    # ----------------------------------------------------------------------------- set-up
    def _check_stiffness(self, theta: np.ndarray) -> None:
        inertia = self._true.mass_matrix(theta)
        rate = float(
            np.max(np.linalg.eigvals(np.linalg.solve(inertia, np.diag(self.kp_Nms_per_rad))).real)
        )
        if rate / self.inner_rate_hz > _STIFFNESS_MARGIN:
            raise InvalidInputError(
                f"velocity-loop gains too stiff for inner_rate_hz={self.inner_rate_hz:g}: "
                f"λ_max(M⁻¹K_p) = {rate:.4g} 1/s at θ = {np.round(theta, 3)} needs "
                f"inner_rate_hz >= {rate / _STIFFNESS_MARGIN:.4g} (or a lower bandwidth_hz / "
                "kp_Nms_per_rad)"
            )

    def set_estimate(self, params: np.ndarray) -> None:
        """Give the gravity compensation the controller's current estimate â [m].

        Only meaningful with ``gravity="estimated"`` (ignored otherwise).
        """
        if self.gravity_model == "estimated" and self._compensation is not None:
            self._compensation.set_parameters(self._robot.check_parameters(params))

    def reset(self, theta0: np.ndarray) -> None:
        """Start at rest at ``theta0`` [rad]: zero velocity, integrators and statistics.

        Raises:
            InvalidInputError: the gains are too stiff for the inner rate at ``theta0``.
        """
        n = self._robot.n
        self._theta = self._robot.check_theta(theta0).copy()
        self._check_stiffness(self._theta)
        self._v = np.zeros(n)
        self._integral = np.zeros(n)
        self._pending: deque[np.ndarray] = deque(np.zeros(n) for _ in range(self.delay_periods))
        self._periods = 0
        self._inner = 0
        self._error_max = 0.0  # of ‖θ̇ − u‖², as is the sum
        self._error_sq_sum = 0.0
        self._at_limit_s = np.zeros(n)
        self._max_torque = np.zeros(n)
        self._dt_s = -1.0
        self._substeps = 0

    # ----------------------------------------------------------------------------- stepping
    def _substep_count(self, dt_s: float) -> int:
        if dt_s != self._dt_s:  # validated once per distinct period, not every call
            self._dt_s = _check_period(dt_s)
            self._substeps = max(1, round(dt_s * self.inner_rate_hz))
        return self._substeps

    def _torque(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The velocity loops' τ for this inner step, and which joints it clipped (or None)."""
        tau = self.kp_Nms_per_rad * (u - self._v) + self.ki_Nm_per_rad * self._integral
        if self._compensation is not None:
            tau += self._compensation.gravity(self._theta)
        limit = self.torque_limits_Nm
        magnitude = np.abs(tau)
        clipped: np.ndarray | None = magnitude > limit
        if clipped is not None and clipped.any():
            tau = np.clip(tau, -limit, limit)
            np.minimum(magnitude, limit, out=magnitude)
        else:
            clipped = None
        np.maximum(self._max_torque, magnitude, out=self._max_torque)
        return tau, clipped

    def _acceleration(self, theta: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        if self._frictionless:
            return self._true.forward_dynamics(theta, v, tau)
        return self._true.forward_dynamics(theta, v, tau - self.friction_Nms_per_rad * v)

    def _integrate(self, tau: np.ndarray, h: float) -> None:
        theta, v = self._theta, self._v
        if self.integrator == "euler":
            self._v = v + h * self._acceleration(theta, v, tau)
            self._theta = theta + h * self._v
            return
        a1 = self._acceleration(theta, v, tau)
        v2 = v + 0.5 * h * a1
        a2 = self._acceleration(theta + 0.5 * h * v, v2, tau)
        v3 = v + 0.5 * h * a2
        a3 = self._acceleration(theta + 0.5 * h * v2, v3, tau)
        v4 = v + h * a3
        a4 = self._acceleration(theta + h * v3, v4, tau)
        self._theta = theta + (h / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4)
        self._v = v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)

    def step(self, u: np.ndarray, dt_s: float) -> np.ndarray:
        """Run the inner loop over one control period with command ``u`` [rad/s]; return θ.

        The period is cut into ``round(dt_s · inner_rate_hz)`` equal inner steps (at least 1).
        With a delay, the u applied is the one sent ``delay_periods`` calls earlier.
        """
        count = self._substep_count(dt_s)
        h = dt_s / count
        command = np.array(u, dtype=float)
        applied = command
        if self.delay_periods:
            self._pending.append(command)
            applied = self._pending.popleft()
        step_command = h * applied
        for _ in range(count):
            tau, clipped = self._torque(applied)
            before = self._theta
            self._integrate(tau, h)
            # ∫(u − θ̇)dt over the step is h·u − Δθ exactly (whatever the integrator); joints
            # at their torque limit do not integrate (conditional integration: no wind-up).
            moved = step_command - (self._theta - before)
            if clipped is not None:
                moved[clipped] = 0.0
                self._at_limit_s[clipped] += h
            self._integral += moved
            miss = self._v - command
            err_sq = float(miss @ miss)
            if not err_sq <= _RUNAWAY_RAD_S**2:  # also catches NaN
                self._diverged(err_sq)
            self._error_max = max(self._error_max, err_sq)
            self._error_sq_sum += err_sq
        self._inner += count
        self._periods += 1
        return self._theta.copy()

    def _diverged(self, err_sq: float) -> None:
        raise RRToolkitError(
            f"the dynamic plant diverged after {self._periods} periods (‖θ̇ − u‖ = "
            f"{math.sqrt(err_sq):.3g} rad/s): the velocity loop is too stiff for "
            f"inner_rate_hz={self.inner_rate_hz:g} at θ = {np.round(self._theta, 3)}; "
            "raise inner_rate_hz or lower the gains"
        )

    def statistics(self) -> PlantStatistics:
        """Velocity tracking error, time at the torque limits, inner steps (since reset)."""
        rms = math.sqrt(self._error_sq_sum / self._inner) if self._inner else 0.0
        return PlantStatistics(
            periods=self._periods,
            inner_steps=self._inner,
            velocity_error_max_rad_s=math.sqrt(self._error_max),
            velocity_error_rms_rad_s=rms,
            time_at_torque_limit_s=tuple(self._at_limit_s.tolist()),
            max_abs_torque_Nm=tuple(self._max_torque.tolist()),
        )


def make_plant(kind: str, robot: Robot, **settings: Any) -> KinematicPlant | DynamicPlant:
    """A plant by name (:data:`PLANTS`); ``settings`` go to :class:`DynamicPlant`.

    Raises:
        UnknownNameError: unknown ``kind``, or a setting ``kind`` does not take.
    """
    _check_choice("plant", kind, PLANTS)
    valid = () if kind == "kinematic" else DYNAMIC_PLANT_SETTINGS
    unknown = sorted(set(settings) - set(valid))
    if unknown:
        raise UnknownNameError(f"setting of the {kind} plant", unknown[0], valid)
    return KinematicPlant(robot) if kind == "kinematic" else DynamicPlant(robot, **settings)


#: Keyword settings :class:`DynamicPlant` accepts (what :func:`make_plant` checks against).
DYNAMIC_PLANT_SETTINGS = tuple(inspect.signature(DynamicPlant).parameters)[1:]
