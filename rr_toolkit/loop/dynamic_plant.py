"""The dynamic plant: the TRUE arm with mass under a joint servo.

:class:`DynamicPlant` is an arm with mass (SPEC §5, "Plants"):
the TRUE robot's rigid-body dynamics ::

    (M(θ) + diag(armature)) θ̈ + h(θ, θ̇) = τ − f_v ⊙ θ̇            (Pinocchio's ABA)

integrated at an inner rate (default 10 kHz), with τ from a joint servo that runs at that inner
rate and tracks u (:mod:`rr_toolkit.loop.servo`).  The default servo, ``computed-torque``, is what
real arms' joint controllers are: computed torque on the controller's ESTIMATED model
(M̂, ĥ: a Pinocchio model with the estimated joint placements â, updated with
:meth:`DynamicPlant.set_estimate`), K_v = 2ζω, K_i = ω² with ω = 2π·``bandwidth_hz``, so
every mode of the linearised loop sits at the design bandwidth at any pose; discretised
implicitly (backward Euler, stable at any bandwidth), the acceleration demand scaled as a
whole into the URDF effort limits, the integral paused while it is scaled.  The former
per-joint PI design is ``servo="pi-diagonal-legacy"`` (why it fails: :mod:`rr_toolkit.loop.servo`).
``f_v`` is viscous friction, ``armature`` reflected rotor inertia (none in these URDFs: a
setting, known to the servo's model too).  u can reach the joints a whole number of control
periods late (``delay_periods``).  :class:`~rr_toolkit.loop.mujoco_plant.MujocoPlant` is the same
plant simulated by MuJoCo.  The controller above a plant is unchanged: it sees only θ.

Default bandwidth :data:`DEFAULT_BANDWIDTH_HZ` = 30 Hz: inside the 20–50 Hz of joint velocity
loops on arms of this class, ω = 188 s⁻¹ is 24× the task gain k = 8 s⁻¹ (the servo's lag,
2/ω = 11 ms, is small against the 125 ms of the position loop), and the measured regulation
(0.6 s) stays within 0.03 s of the kinematic plant's on jaco2 and panda.

Every plant shares one small interface (:class:`Plant`): ``reset(theta0)``,
``check_run(dt_s, cycles)``, ``step(u, dt_s) -> theta``, ``set_estimate(a_hat)``,
``theta``, ``velocity`` and ``statistics()`` (what a run's summary shows).
"""

from __future__ import annotations

import inspect
import math
from collections import deque
from collections.abc import Sequence

import numpy as np

from rr_toolkit.core._validation import as_vector
from rr_toolkit.core.errors import InvalidInputError, RRToolkitError, UnknownNameError
from rr_toolkit.loop.plant import JointState, PlantStatistics, check_number, check_period
from rr_toolkit.loop.servo import (
    DEFAULT_DAMPING_RATIO,
    SERVO_LAWS,
    ComputedTorqueServo,
    PIDiagonalServo,
    legacy_gains,
)
from rr_toolkit.model.dynamics import DynamicModel
from rr_toolkit.model.robot import Robot

__all__ = [
    "DEFAULT_BANDWIDTH_HZ",
    "DYNAMIC_PLANT_SETTINGS",
    "DEFAULT_INNER_RATE_HZ",
    "GRAVITY_MODELS",
    "INTEGRATORS",
    "MAX_DELAY_PERIODS",
    "MAX_INNER_STEPS_PER_RUN",
    "TORQUE_LIMITS",
    "DynamicPlant",
    "PerJoint",
]

#: A value per joint, or one value for every joint.
PerJoint = float | Sequence[float] | np.ndarray

#: Rate of the dynamics integration and of the joint servo [Hz].
DEFAULT_INNER_RATE_HZ = 10_000.0
#: Default servo bandwidth ω/2π [Hz] (module doc: why 30).
DEFAULT_BANDWIDTH_HZ = 30.0
#: Integrators of the Pinocchio plant's inner step: semi-implicit (symplectic) Euler, or RK4.
INTEGRATORS = ("euler", "rk4")
#: The servo's model: the controller's estimate, the true robot's, or none (``computed-torque``
#: then takes M̂ from the estimate but adds no ĥ; ``pi-diagonal-legacy`` no gravity torque).
GRAVITY_MODELS = ("estimated", "true", "none")
#: Torque limits: the URDF effort limits, or none.
TORQUE_LIMITS = ("urdf", "none")
#: Largest ``delay_periods``: the delay buffer holds this many commands (10 s at 1 kHz).
MAX_DELAY_PERIODS = 10_000
#: Largest number of inner steps in one run (:meth:`DynamicPlant.check_run`): about 25 min of
#: CPU at :data:`_SECONDS_PER_INNER_STEP`; a 20 s run at the default 10 kHz is 2e5.
MAX_INNER_STEPS_PER_RUN = 100_000_000
# Measured CPU time of one inner step of the Pinocchio plant (servo + ABA) [s], for messages.
_SECONDS_PER_INNER_STEP = 15e-6
# Largest h·λ_max(M⁻¹K_p) accepted at the start pose (legacy servo, explicit): Euler on
# θ̈ = −M⁻¹K_p θ̇ diverges beyond 2 (RK4 beyond 2.79); half of that leaves room for M(θ).
_STIFFNESS_MARGIN = 1.0
# A velocity error no arm reaches [rad/s]: beyond it (or at NaN) the plant has diverged.
_RUNAWAY_RAD_S = 1e3
# A joint whose |τ| is within this fraction of τ_max counts as at its limit.
_AT_LIMIT = 1.0 - 1e-9


def _check_choice(kind: str, value: str, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise UnknownNameError(kind, str(value), choices)
    return value


def _gain(value: PerJoint, n: int, name: str) -> np.ndarray:
    if isinstance(value, bool):
        raise InvalidInputError(f"{name} must be a number or one per joint, got {value!r} (bool)")
    array = as_vector(np.full(n, value) if np.ndim(value) == 0 else value, n, name)
    if np.any(array < 0):
        raise InvalidInputError(f"{name} must be >= 0, got {array}")
    return array


def _check_masses(model: DynamicModel, robot: Robot, plant: str) -> None:
    """Every moving link needs mass and M(θ₀) must be positive definite (else ABA is singular)."""
    pin_model = model.model
    massless = [
        pin_model.names[j] for j in range(1, pin_model.njoints) if pin_model.inertias[j].mass <= 0
    ]
    if massless:
        raise InvalidInputError(
            f"the {plant} plant needs mass on every moving link, but robot {robot.name!r} has "
            f"none on the link(s) moved by joint(s) {', '.join(massless)} (URDF <inertial>): "
            "give them mass and inertia, or use --plant kinematic"
        )
    smallest = float(np.linalg.eigvalsh(model.mass_matrix(robot.default_theta))[0])
    if not smallest > 0:
        raise InvalidInputError(
            f"the {plant} plant needs a positive definite mass matrix, but robot {robot.name!r}'s "
            f"smallest eigenvalue at its default pose is {smallest:.3g} kg·m² (a link without "
            "rotational inertia about its joint axis?): fix the URDF <inertial>, or use "
            "--plant kinematic"
        )


class _ServoPlant(JointState):
    """The TRUE arm under a joint servo (module doc); subclasses integrate the dynamics.

    Its settings are documented on :class:`DynamicPlant`.
    """

    name = "dynamic"
    dynamics = True
    integrators: tuple[str, ...] = INTEGRATORS

    def __init__(
        self,
        robot: Robot,
        *,
        servo: str = SERVO_LAWS[0],
        bandwidth_hz: float = DEFAULT_BANDWIDTH_HZ,
        damping_ratio: float = DEFAULT_DAMPING_RATIO,
        inner_rate_hz: float = DEFAULT_INNER_RATE_HZ,
        integrator: str | None = None,
        kp_Nms_per_rad: PerJoint | None = None,
        ki_Nm_per_rad: PerJoint | None = None,
        gravity: str = "estimated",
        estimate: np.ndarray | None = None,
        friction_Nms_per_rad: PerJoint | None = None,
        armature_kg_m2: PerJoint = 0.0,
        torque_limits: str = "urdf",
        delay_periods: int = 0,
    ) -> None:
        n = robot.n
        self._robot = robot
        self.servo_law = _check_choice("servo law", servo, SERVO_LAWS)
        self.bandwidth_hz = check_number(bandwidth_hz, "bandwidth_hz", "Hz")
        self.damping_ratio = check_number(damping_ratio, "damping_ratio", "1")
        self.inner_rate_hz = check_number(inner_rate_hz, "inner_rate_hz", "Hz")
        chosen = self.integrators[0] if integrator is None else integrator
        self.integrator = _check_choice("integrator", chosen, self.integrators)
        self.gravity_model = _check_choice("gravity model", gravity, GRAVITY_MODELS)
        limits = _check_choice("torque-limit choice", torque_limits, TORQUE_LIMITS)
        if (
            isinstance(delay_periods, bool)
            or not isinstance(delay_periods, int)
            or not 0 <= delay_periods <= MAX_DELAY_PERIODS
        ):
            raise InvalidInputError(
                f"delay_periods must be an integer in [0, {MAX_DELAY_PERIODS}] (the delay "
                f"buffer's cap, MAX_DELAY_PERIODS), got {delay_periods!r}"
            )
        self.delay_periods = delay_periods
        #: Reflected rotor inertia per joint [kg·m²].
        self.armature_kg_m2 = _gain(armature_kg_m2, n, "armature_kg_m2")
        self._true = self._with_armature(robot.dynamics_model(robot.true_parameters))
        _check_masses(self._true, robot, self.name)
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
        params = robot.nominal_parameters if estimate is None else estimate
        self._model = (
            self._true if gravity == "true" else self._with_armature(robot.dynamics_model(params))
        )
        self._set_servo(kp_Nms_per_rad, ki_Nm_per_rad)
        self.reset(robot.default_theta)

    def _with_armature(self, model: DynamicModel) -> DynamicModel:
        model.model.armature[:] = self.armature_kg_m2
        return model

    def _set_servo(self, kp: PerJoint | None, ki: PerJoint | None) -> None:
        n = self._robot.n
        if self.servo_law == "computed-torque":
            if kp is not None or ki is not None:
                raise InvalidInputError(
                    "kp_Nms_per_rad and ki_Nm_per_rad are gains of servo='pi-diagonal-legacy'; "
                    "servo='computed-torque' takes bandwidth_hz and damping_ratio"
                )
            self._ct: ComputedTorqueServo | None = ComputedTorqueServo(
                self._model,
                self.bandwidth_hz,
                self.damping_ratio,
                self.torque_limits_Nm,
                compensate=self.gravity_model != "none",
            )
            self._pi: PIDiagonalServo | None = None
            return
        kp0, ki0 = legacy_gains(self._robot, self.bandwidth_hz)
        self._ct = None
        self._pi = PIDiagonalServo(
            kp0 if kp is None else _gain(kp, n, "kp_Nms_per_rad"),
            ki0 if ki is None else _gain(ki, n, "ki_Nm_per_rad"),
            None if self.gravity_model == "none" else self._model,
            self.torque_limits_Nm,
        )

    @property
    def kp_Nms_per_rad(self) -> np.ndarray:
        """``pi-diagonal-legacy``'s K_p [N·m·s/rad] per joint (M̂(θ)·K_v is not a constant)."""
        if self._pi is None:
            raise InvalidInputError("kp_Nms_per_rad belongs to servo='pi-diagonal-legacy'")
        return self._pi.kp_Nms_per_rad

    @property
    def ki_Nm_per_rad(self) -> np.ndarray:
        """``pi-diagonal-legacy``'s K_i [N·m/rad] per joint."""
        if self._pi is None:
            raise InvalidInputError("ki_Nm_per_rad belongs to servo='pi-diagonal-legacy'")
        return self._pi.ki_Nm_per_rad

    # ----------------------------------------------------------------------------- set-up
    def _check_stiffness(self, theta: np.ndarray) -> None:
        if self._pi is None:  # computed torque is integrated implicitly: no limit
            return
        inertia = self._true.mass_matrix(theta)
        gains = np.diag(self._pi.kp_Nms_per_rad)
        rate = float(np.max(np.linalg.eigvals(np.linalg.solve(inertia, gains)).real))
        if rate / self.inner_rate_hz > _STIFFNESS_MARGIN:
            raise InvalidInputError(
                f"velocity-loop gains too stiff for inner_rate_hz={self.inner_rate_hz:g}: "
                f"λ_max(M⁻¹K_p) = {rate:.4g} 1/s at θ = {np.round(theta, 3)} needs "
                f"inner_rate_hz >= {rate / _STIFFNESS_MARGIN:.4g} (or a lower bandwidth_hz / "
                "kp_Nms_per_rad, or servo='computed-torque')"
            )

    def set_estimate(self, params: np.ndarray) -> None:
        """Give the servo's model the controller's current estimate â [m].

        Only meaningful with ``gravity="estimated"`` or ``"none"`` (ignored with ``"true"``).
        """
        if self.gravity_model != "true":
            self._model.set_parameters(self._robot.check_parameters(params))

    def reset(self, theta0: np.ndarray) -> None:
        """Start at rest at ``theta0`` [rad]: zero velocity, integrators and statistics.

        Raises:
            InvalidInputError: (legacy servo) the gains are too stiff at ``theta0``.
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
        self._scaled_s = 0.0
        self._max_torque = np.zeros(n)
        self._dt_s = -1.0
        self._substeps = 0
        self._restart(self._theta)

    def _restart(self, theta: np.ndarray) -> None:
        """Put the simulator's own state at rest at ``theta`` (nothing for Pinocchio)."""

    def check_run(self, dt_s: float, cycles: int) -> None:
        """Refuse an inner rate below the control rate, and a run over the inner-step cap.

        Raises:
            InvalidInputError: ``inner_rate_hz < 1/dt_s``, or ``cycles · round(dt_s ·
                inner_rate_hz)`` > :data:`MAX_INNER_STEPS_PER_RUN` (the message estimates the
                CPU time).
        """
        dt_s = check_period(dt_s)
        if self.inner_rate_hz * dt_s < 1.0 - 1e-9:
            raise InvalidInputError(
                f"inner_rate_hz={self.inner_rate_hz:g} is below the control rate "
                f"{1.0 / dt_s:g} Hz (1/dt_s): the servo must run at least once per control "
                "period; raise inner_rate_hz (default 10000)"
            )
        steps = cycles * max(1, round(dt_s * self.inner_rate_hz))
        if steps > MAX_INNER_STEPS_PER_RUN:
            hours = steps * _SECONDS_PER_INNER_STEP / 3600.0
            raise InvalidInputError(
                f"inner_rate_hz={self.inner_rate_hz:g} over {cycles} control periods of "
                f"{dt_s:g} s is {steps:.3g} inner steps (about {hours:.3g} h of CPU at "
                f"~{_SECONDS_PER_INNER_STEP * 1e6:g} µs each), over the cap of "
                f"{MAX_INNER_STEPS_PER_RUN:.0e} per run (MAX_INNER_STEPS_PER_RUN): lower "
                "inner_rate_hz or the duration"
            )

    # ----------------------------------------------------------------------------- stepping
    def _substep_count(self, dt_s: float) -> int:
        if dt_s != self._dt_s:  # validated once per distinct period, not every call
            self._dt_s = check_period(dt_s)
            self._substeps = max(1, round(dt_s * self.inner_rate_hz))
        return self._substeps

    def _integrate(self, tau: np.ndarray, h: float) -> None:
        """Advance θ, θ̇ by ``h`` [s] under the held torque τ [N·m] (the subclass's engine)."""
        raise NotImplementedError

    def _torque(self, u: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray | None, bool]:
        """τ for this inner step, the joints at their limit (or None), and whether it was scaled."""
        if self._ct is not None:
            tau, scaled = self._ct.torque(self._theta, self._v, u, self._integral, h)
            at_limit = None
            if scaled:
                at_limit = np.abs(tau) >= _AT_LIMIT * self.torque_limits_Nm
            return tau, at_limit, scaled
        assert self._pi is not None
        tau, clipped = self._pi.torque(self._theta, self._v, u, self._integral)
        return tau, clipped, False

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
            tau, at_limit, scaled = self._torque(applied, h)
            np.maximum(self._max_torque, np.abs(tau), out=self._max_torque)
            before = self._theta
            self._integrate(tau, h)
            # ∫(u − θ̇)dt over the step is h·u − Δθ exactly (whatever the integrator).  No
            # wind-up: the integral pauses while the demand is scaled (computed torque) or on
            # the joints at their limit (legacy).
            moved = step_command - (self._theta - before)
            if at_limit is not None:
                self._at_limit_s[at_limit] += h
                if not scaled:
                    moved[at_limit] = 0.0
            if scaled:
                self._scaled_s += h
            else:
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
            f"the {self.name} plant diverged after {self._periods} periods (‖θ̇ − u‖ = "
            f"{math.sqrt(err_sq):.3g} rad/s) at θ = {np.round(self._theta, 3)} with "
            f"servo={self.servo_law!r}, inner_rate_hz={self.inner_rate_hz:g}: "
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
            time_scaled_s=self._scaled_s,
        )


class DynamicPlant(_ServoPlant):
    """The TRUE arm's dynamics by Pinocchio's ABA under a joint servo (module doc).

    A run that diverges raises :class:`~rr_toolkit.core.errors.RRToolkitError` instead of
    returning NaN.

    Args:
        robot: the robot; its TRUE parameters are the plant's placements.
        servo: ``"computed-torque"`` (default) or ``"pi-diagonal-legacy"``
            (:mod:`~rr_toolkit.loop.servo`).
        bandwidth_hz: servo bandwidth ω/2π [Hz].
        damping_ratio: ζ of ``computed-torque`` (default 1).
        inner_rate_hz: rate of the integration and of the servo [Hz].
        integrator: of the inner step: ``"euler"`` (semi-implicit: θ̇ first, then θ with the new
            θ̇; the default) or ``"rk4"``, τ held over an inner step either way, as a digital
            servo holds it (the MuJoCo plant has its own list).
        kp_Nms_per_rad: explicit K_p of ``pi-diagonal-legacy`` (scalar or per joint) instead of
            :func:`~rr_toolkit.loop.servo.legacy_gains`'s.
        ki_Nm_per_rad: explicit K_i of ``pi-diagonal-legacy``, likewise.
        gravity: the servo's model, ``"estimated"`` (placements ``estimate``, default the
            nominal parameters; see :meth:`set_estimate`), ``"true"`` or ``"none"``.
        estimate: parameters â [m] of the servo's model.
        friction_Nms_per_rad: viscous friction f_v (scalar or per joint); default the URDF's
            ``<dynamics damping>`` (0 on jaco2 and kinova, 0.003 on panda).
        armature_kg_m2: reflected rotor inertia added to M's diagonal (scalar or per joint;
            default 0: these URDFs give none), in the true arm and the servo's model alike.
        torque_limits: ``"urdf"`` (the URDF effort limits) or ``"none"``.
        delay_periods: u reaches the joints this many control periods late (0 before), at
            most :data:`MAX_DELAY_PERIODS`.

    Raises:
        InvalidInputError: a value out of range or of the wrong type, a massless moving link,
            or (legacy servo) gains too stiff for the explicit inner step at the start pose.
        UnknownNameError: an unknown servo, integrator, gravity model or torque-limit choice.
    """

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


#: Keyword settings the dynamic plants accept (what :func:`~rr_toolkit.loop.plant.make_plant`
#: finds in their signature; ``plant_settings`` of a scenario are checked against it).
DYNAMIC_PLANT_SETTINGS = tuple(inspect.signature(DynamicPlant).parameters)[1:]
