"""The closed loop: the TRUE robot as the plant, a controller, a trajectory, and the log.

The per-cycle log is :class:`~rr_toolkit.loop.log.SimulationLog` (re-exported here with
:data:`STATUSES`, :data:`STATUS_CODES` and :func:`log_bytes`).  The simulator drives any plant
through the :class:`~rr_toolkit.loop.plant.Plant` protocol and the controller through its
public :meth:`~rr_toolkit.loop.controller.Controller.step` (when that is ``Controller.step``
itself, the same step without the copies and checks the loop's own arrays do not need:
:func:`_stepper`).

Plant: ``θ̇ = u`` with u held over each control period (so ``θ ← θ + u dt`` is exact), x from the
TRUE model f(θ, a), optionally plus seeded Gaussian measurement noise.  The controller only sees
θ, the measured x, x_d and ẋ_d; for the pose task (m = 6) also the plant's orientation R(θ) and
the trajectory's R_d, ω_d (:class:`~rr_toolkit.loop.trajectories.PoseTrajectory`), and the log gains
the orientation error ``e_o`` and six-row ``b0``/``J_hat_u``.  A robot with angle limits adds
the time spent at a limit and the largest excursion past one to the summary.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from rr_toolkit.core._validation import as_vector, check_int, check_number
from rr_toolkit.core.compiled import kernel
from rr_toolkit.core.errors import InvalidInputError, RRToolkitError
from rr_toolkit.core.limits import MAX_CONTROL_CYCLES
from rr_toolkit.loop._step_layout import DIVERGED, DONE
from rr_toolkit.loop.compiled_loop import CompiledLoop
from rr_toolkit.loop.controller import (
    Controller,
    StepOutput,
    orientation_error,
)
from rr_toolkit.loop.kinematic_plant import KinematicPlant
from rr_toolkit.loop.log import STATUS_CODES, STATUSES, SimulationLog, log_bytes
from rr_toolkit.loop.plant import Plant
from rr_toolkit.loop.trajectories import Trajectory, sample_path
from rr_toolkit.model.definition import Limits

__all__ = [
    "A_HAT_DRIFT_FACTOR",
    "JOINT_LIMIT_BAND_RAD",
    "MAX_LOG_BYTES",
    "STATUSES",
    "STATUS_CODES",
    "THETA_LIMIT_RAD",
    "U_LIMIT_FACTOR",
    "SimulationConfig",
    "SimulationLog",
    "cycle_count",
    "engine_summary",
    "joint_limit_summary",
    "log_bytes",
    "run_bytes",
    "parameter_limit_m",
    "simulate",
]


#: The sane range of a run (beyond it the run stops, ``diverged``): ``|â − a⁰|∞`` (a⁰ the
#: robot's nominal parameters) at most this factor times ``max(|a⁰|∞, 0.1 m)`` (a parameter
#: ten times the arm's size is no estimate of it); :func:`parameter_limit_m`.
A_HAT_DRIFT_FACTOR = 10.0
#: ``|θ|∞`` at most this [rad] (about 1600 turns: no joint winds up that far in a run).
THETA_LIMIT_RAD = 1e4
#: ``|u|∞`` at most this factor times ``max(speed limit, 1 rad/s)`` (the largest |Ω| can be).
U_LIMIT_FACTOR = 10.0
#: Default cap on the memory of a run's log [bytes] (2 GiB, about 5 million cycles of a
#: 6-joint arm: 5000 s at 1 kHz); :class:`SimulationConfig` ``max_log_bytes`` changes it.
MAX_LOG_BYTES = 2 * 1024**3


@dataclass
class SimulationConfig:
    """Run length and measurement model.

    Attributes:
        duration_s: simulated time [s]; at least one control period.
        noise_std_m: standard deviation of the Gaussian noise on the measured x [m].
        seed: seed of the noise (an integer >= 0).
        record_accuracy: also solve every cycle's QP with the ``exact`` solver and log
            ‖u − u*‖∞ (outside the timed step; off in timing runs).
        max_log_bytes: refuse a run whose log would need more memory than this [bytes]
            (default :data:`MAX_LOG_BYTES`); the estimate is :func:`run_bytes`.
    """

    duration_s: float = 20.0
    noise_std_m: float = 0.0
    seed: int = 0
    record_accuracy: bool = False
    max_log_bytes: int = MAX_LOG_BYTES

    def __post_init__(self) -> None:
        check_number(self.duration_s, "duration_s", minimum=0.0, strict=True)
        check_number(self.noise_std_m, "noise_std_m", minimum=0.0)
        check_int(self.seed, "seed", minimum=0)
        check_int(self.max_log_bytes, "max_log_bytes", minimum=1)
        if not isinstance(self.record_accuracy, (bool, np.bool_)):
            raise InvalidInputError(
                f"record_accuracy must be true or false, got {self.record_accuracy!r}"
            )


def cycle_count(duration_s: float, dt_s: float) -> int:
    """Control cycles in ``duration_s`` at period ``dt_s``.

    A duration shorter than one period, or a ratio that is not finite or exceeds
    :data:`~rr_toolkit.core.limits.MAX_CONTROL_CYCLES`, is an error naming the estimate (the same
    rule :class:`~rr_toolkit.loop.scenarios.Scenario` applies to its values).
    """
    ratio = duration_s / dt_s if dt_s > 0 else math.inf
    if not ratio <= MAX_CONTROL_CYCLES:
        raise InvalidInputError(
            f"duration_s / dt_s = {duration_s:g} s / {dt_s:g} s = {ratio:g} control cycles, "
            f"over the limit of {MAX_CONTROL_CYCLES:g} (rr_toolkit.core.limits.MAX_CONTROL_CYCLES)"
        )
    if duration_s < dt_s:
        raise InvalidInputError(
            f"duration_s = {duration_s:g} s is shorter than one control period "
            f"dt_s = {dt_s:g} s: the run would have no cycle"
        )
    return int(round(ratio))


def run_bytes(cycles: int, n: int, l: int, m: int = 3) -> int:  # noqa: E741 - the chapter's l
    """Memory [bytes] a run of ``cycles`` needs (estimated before it; ``max_log_bytes`` caps it).

    Its log (:func:`log_bytes`) and what :func:`simulate` samples beside it for the whole run:
    the path's velocity and the noise rows (3 floats each), the compiled loop's per-cycle
    ticks and, for the pose task (m = 6), the desired R_d and ω_d (12 floats).
    """
    return log_bytes(cycles, n, l, m) + cycles * 8 * (3 + 3 + 1 + (12 if m == 6 else 0))


def parameter_limit_m(nominal: np.ndarray) -> float:
    """Largest ``|â − a⁰|∞`` [m] of the sane range around the nominal parameters a⁰."""
    return A_HAT_DRIFT_FACTOR * max(float(np.max(np.abs(nominal), initial=0.0)), 0.1)


class _SaneRange:
    """The sane range of one run (module constants) and a cheap per-cycle test of it."""

    def __init__(self, controller: Controller) -> None:
        self.a0 = controller.robot.nominal_parameters
        self.a_limit_m = parameter_limit_m(self.a0)
        limits = controller.speed_limits
        box = max(float(np.max(np.abs(limits.lower))), float(np.max(np.abs(limits.upper))), 1.0)
        self.u_limit_rad_s = U_LIMIT_FACTOR * box
        self._inside = kernel("in_range")  # compiled; reference: compiled.in_range_reference
        #: ``[a limit, θ limit, u limit]`` as the compiled test reads them.
        self.limits = np.array([self.a_limit_m, THETA_LIMIT_RAD, self.u_limit_rad_s])

    def violation(self, theta: np.ndarray, u: np.ndarray, a_hat: np.ndarray) -> str:
        """Why the state is outside the range, or ``""`` (NaN fails every comparison)."""
        if self._inside(theta, u, a_hat, self.a0, self.limits):
            return ""
        drift = np.abs(a_hat - self.a0).max()
        big_theta = np.abs(theta).max()
        big_u = np.abs(u).max()
        if not (np.isfinite(drift) and np.isfinite(big_theta) and np.isfinite(big_u)):
            return "non-finite u, theta or a_hat"
        if drift > self.a_limit_m:
            return f"|a_hat - a_nominal| = {drift:.3g} m > {self.a_limit_m:.3g} m"
        if big_theta > THETA_LIMIT_RAD:
            return f"|theta| = {big_theta:.3g} rad > {THETA_LIMIT_RAD:g} rad"
        return f"|u| = {big_u:.3g} rad/s > {self.u_limit_rad_s:.3g} rad/s"


def simulate(
    controller: Controller,
    trajectory: Trajectory,
    theta0: np.ndarray,
    config: SimulationConfig | None = None,
    progress: Callable[[int], None] | None = None,
    plant: Plant | None = None,
) -> SimulationLog:
    """Run the closed loop for ``config.duration_s`` and return the log.

    The plant (default :class:`~rr_toolkit.loop.kinematic_plant.KinematicPlant`: θ ← θ + u·dt,
    u held, the chapter's) is the TRUE robot; each period it receives u and, if it has dynamics,
    the controller's â (for a dynamic plant's gravity compensation), and returns θ at the next
    period.

    A run whose state leaves the sane range stops there with ``log.diverged = True`` and the
    reason in ``log.meta["diverged_reason"]``; the log holds the cycles before it.  The range:
    u, θ and â finite, ``|â − a⁰|∞ ≤`` :func:`parameter_limit_m` (a⁰: nominal parameters),
    ``|θ|∞ ≤`` :data:`THETA_LIMIT_RAD`, ``|u|∞ ≤`` :data:`U_LIMIT_FACTOR` ``· max(speed limit
    [rad/s], 1)``.

    Args:
        controller: the controller (its robot's TRUE model is the plant).
        trajectory: the desired path x_d(t), ẋ_d(t).
        theta0: θ(0) [rad].
        config: run length and measurement model (default :class:`SimulationConfig`).
        progress: called now and then with the number of cycles done (a progress bar).
        plant: the plant (:mod:`rr_toolkit.loop.plant`); its statistics go into
            ``log.meta["plant_statistics"]``.

    Raises:
        InvalidInputError: fewer than one cycle, or a log over ``config.max_log_bytes``
            (checked before anything is allocated).
    """
    cfg = config or SimulationConfig()
    robot = controller.robot
    dt = controller.config.dt_s
    theta = robot.check_theta(theta0).copy()
    cycles = cycle_count(cfg.duration_s, dt)
    need = run_bytes(cycles, robot.n, robot.l, controller.m)
    if need > cfg.max_log_bytes:
        raise InvalidInputError(
            f"a run of {cycles:.3g} cycles ({cfg.duration_s:g} s at dt = {dt:g} s) needs about "
            f"{need / 1024**3:.3g} GiB for its log, over the limit of "
            f"{cfg.max_log_bytes / 1024**3:.3g} GiB: shorten duration_s or raise max_log_bytes"
        )
    if controller.m == 6 and not callable(getattr(trajectory, "rotation", None)):
        raise InvalidInputError(
            "the pose task needs a trajectory with a rotation(t) -> (R_d, omega_d) method "
            "(rr_toolkit.loop.trajectories.PoseTrajectory)"
        )
    log = SimulationLog(cycles, robot.n, robot.l, controller.m)
    plant = KinematicPlant(robot) if plant is None else plant
    plant.check_run(dt, cycles)  # an inner rate or run length the plant refuses: before the run
    plant.reset(theta)
    with np.errstate(over="ignore", invalid="ignore"):
        _run(controller, trajectory, plant, cfg, log, progress)
    log.meta["dt_s"] = dt
    log.meta["plant"] = plant.name
    log.meta["plant_statistics"] = plant.statistics().to_dict()
    log.meta["solver_error_count"] = controller.solver_error_count
    log.meta["first_solver_error"] = controller.first_solver_error
    log.meta["fallback_policy"] = controller.config.fallback
    log.meta["baselines_behind_fallback"] = controller.config.fallback_for_baselines
    log.meta["outside_omega_policy"] = controller.config.outside_omega
    log.meta.update(engine_summary(controller))
    log.trimmed()
    # Residuals vectorised over the run (kept out of the cycle).  The box violation is the
    # solver's answer's: what it left outside Ω, even where the controller's Ω policy clipped
    # it before the plant (then the applied u itself is inside).
    log.box_violation = np.maximum(
        log.clip, np.maximum(log.lb - log.u, log.u - log.ub).max(axis=1, initial=0.0)
    )
    log.equality_residual = np.abs(log.J_hat_u - log.b0).max(axis=1, initial=0.0)
    log.meta.update(joint_limit_summary(log.theta, robot.joint_limits, dt))
    return log


def engine_summary(controller: Controller) -> dict[str, Any]:
    """How a run's periods ran (issue 29): ``kinematics``, ``engine``, ``compiled_periods``.

    ``kinematics``: ``compiled`` or ``pinocchio: <why>`` (:attr:`Robot.kinematics_path`);
    ``engine``: ``compiled`` or ``python (<why>)`` (:attr:`Controller.engine_note`);
    ``compiled_periods``: the periods the compiled step ran (the others: the Python path).
    """
    fast = controller.compiled_step
    note = controller.engine_note
    return {
        "kinematics": controller.robot.kinematics_path,
        "engine": "compiled" if fast is not None else f"python ({note})" if note else "python",
        "compiled_periods": 0 if fast is None else fast.periods,
    }


#: A joint within this distance of an angle limit counts as "at the limit" [rad] (0.57°).
JOINT_LIMIT_BAND_RAD = 0.01


def joint_limit_summary(theta: np.ndarray, limits: Limits, dt_s: float) -> dict[str, Any]:
    """Angle-limit metrics of a run: time at a limit [s], joints there, largest excursion [rad].

    "At the limit" is within :data:`JOINT_LIMIT_BAND_RAD`; the excursion past a limit is 0
    inside the limits.  Empty when the robot has no angle limits.
    """
    lower, upper = limits.lower, limits.upper
    if not (np.isfinite(lower).any() or np.isfinite(upper).any()):
        return {}
    with np.errstate(invalid="ignore"):
        distance = np.minimum(theta - lower, upper - theta)  # >= 0 inside, < 0 past a limit
    near = distance <= JOINT_LIMIT_BAND_RAD
    return {
        "time_at_joint_limit_s": float(np.sum(near.any(axis=1)) * dt_s),
        "joints_at_limit": [int(j) + 1 for j in np.flatnonzero(near.any(axis=0))],
        "max_joint_limit_violation_rad": max(0.0, -float(np.min(distance, initial=0.0))),
    }


#: A controller period as the loop calls it: ``(θ, x, x_d, ẋ_d, orientation, e_o)`` to a
#: StepOutput (``e_o``: the orientation error the loop logged, or None).
Stepper = Callable[..., StepOutput]


def _stepper(controller: Controller, plant: Plant) -> Stepper:
    """``controller.step``, or :meth:`Controller.step_trusted` where the loop's arrays are right.

    When ``step`` is :meth:`Controller.step` itself (a subclass's own ``step`` is always
    called), the loop calls ``step_trusted``: x, x_d and ẋ_d are float vectors of length 3 here
    (the true model's position, :func:`sample_path`'s rows); θ is checked every period unless
    the plant says its state is fresh (``fresh_state``: a new float64 θ of length n from each
    ``step``, and u and â not kept), and u and â are copied for a plant that is not.  The
    orientation error the loop has logged is not computed twice.
    """
    if type(controller).step is not Controller.step:
        return lambda theta, x, x_d, xd_dot, orientation, e_o: controller.step(
            theta, x, x_d, xd_dot, orientation
        )
    trusted, n = controller.step_trusted, controller.robot.n
    fresh = getattr(plant, "fresh_state", False) is True

    def step(theta: Any, x: Any, x_d: Any, xd_dot: Any, orientation: Any, e_o: Any) -> StepOutput:
        if not fresh:  # a NaN θ is refused here (the run then stops as diverged, in run)
            theta = as_vector(theta, n, "theta")
        out = trusted(theta, x, x_d, xd_dot, orientation, e_o)
        if not fresh:
            out.u, out.a_hat = out.u.copy(), out.a_hat.copy()
        return out

    return step


def _record(
    log: SimulationLog,
    k: int,
    x_true: np.ndarray,
    theta: np.ndarray,
    step: StepOutput,
    fixed_lb: np.ndarray | None,
) -> None:
    """Write cycle k's row of ``log`` from the controller's :class:`StepOutput`.

    t, x_d and e are filled for the whole run outside the loop (:func:`_run`), and so is Ω when
    it is the same every period.
    """
    qp, result = step.qp, step.result
    log.x[k] = x_true
    log.theta[k] = theta
    log.u[k] = step.u
    if qp.lb is not fixed_lb:
        log.lb[k] = qp.lb
        log.ub[k] = qp.ub
    log.b0[k] = step.b0
    log.J_hat_u[k] = step.J_hat_u
    log.a_hat[k] = step.a_hat
    log.status[k] = STATUS_CODES[result.status]
    log.iterations[k] = result.iterations
    log.solve_time_s[k] = result.solve_time_s
    log.step_time_s[k] = step.step_time_s
    log.fallback[k] = step.fallback_used
    log.clip[k] = step.clip_rad_s


def _run(
    controller: Controller,
    trajectory: Trajectory,
    plant: Plant,
    cfg: SimulationConfig,
    log: SimulationLog,
    progress: Callable[[int], None] | None,
) -> None:
    """The cycles of :func:`simulate`, filling ``log`` in place.

    The desired path is sampled for the whole run first (:func:`sample_path`), the measurement
    noise drawn for it (the rows the cycles read in turn: the draws a per-cycle
    ``rng.normal(0, σ, 3)`` gives), and Ω too when the controller's is fixed.  The compiled
    loop (:class:`~rr_toolkit.loop.compiled_loop.CompiledLoop`) runs the cycles it covers,
    many per call; :func:`_python_cycle` runs the others (all of them when it does not apply,
    its reason in ``log.meta["loop"]``).
    """
    dt = controller.config.dt_s
    cycles = log.t.shape[0]
    rng = np.random.default_rng(cfg.seed)
    times = np.arange(cycles) * dt  # t_k = k dt, as the loop's k * dt
    log.x_d[:], path_velocity = sample_path(trajectory, times)
    log.t[:] = times
    noise = rng.normal(0.0, cfg.noise_std_m, (cycles, 3)) if cfg.noise_std_m else np.empty((0, 3))
    fixed = controller.fixed_box
    cycle = _PythonCycle(controller, trajectory, plant, cfg, log, path_velocity, noise)
    path = (log.x_d, path_velocity, noise)
    sane = (cycle.sane.a0, cycle.sane.limits)
    fast = CompiledLoop.for_run(controller, plant, log, path, trajectory, sane, cfg.record_accuracy)
    log.meta["loop"] = "compiled" if not fast.reason else f"python ({fast.reason})"
    wall = time.perf_counter()
    k = 0
    while k < cycles:
        if not fast.reason:
            k, outcome = fast.run(k, cycles)
            log.cycles = k
            if outcome == DIVERGED:
                theta, answer = fast.answer()
                reason = cycle.sane.violation(theta, answer, controller.a_hat)
                log.diverged = True
                log.meta["diverged_reason"] = f"cycle {k} (t = {k * dt:g} s): {reason}"
                break
            if progress is not None:
                progress(k)
            if k >= cycles or outcome == DONE:
                continue
            cycle.theta = plant.theta
        if not cycle.run(k):
            break
        k += 1
        if progress is not None and k % 256 == 0:
            progress(k)
    log.meta["wall_time_s"] = time.perf_counter() - wall
    log.meta["compiled_loop_cycles"] = fast.cycles
    log.meta["step_time_measured"] = _STEP_TIMES[bool(fast.cycles)]
    if fixed is not None:
        log.lb[:], log.ub[:] = fixed
    log.e[:] = log.x_d - log.x
    if progress is not None:
        progress(log.cycles)


#: How ``step_time_s`` was measured (``log.meta["step_time_measured"]``): on the Python path
#: around the controller's step; in the compiled loop, inside it
#: (:mod:`rr_toolkit.loop.compiled_loop`).
_STEP_TIMES = {
    False: "time.perf_counter around each controller step",
    True: "compiled-loop cycles: the CPU time-stamp counter around the controller's part of "
    "each cycle, scaled to seconds by the call's perf_counter time (the call's mean per cycle "
    "where the counter is not read); the other cycles: perf_counter around the step",
}


class _PythonCycle:
    """One cycle of the Python loop (the reference; the cycles the compiled loop leaves)."""

    def __init__(
        self,
        controller: Controller,
        trajectory: Trajectory,
        plant: Plant,
        cfg: SimulationConfig,
        log: SimulationLog,
        path_velocity: np.ndarray,
        noise: np.ndarray,
    ) -> None:
        self.controller, self.trajectory, self.plant, self.log = controller, trajectory, plant, log
        self.path_velocity, self.noise = path_velocity, noise
        self.dt = controller.config.dt_s
        self.true_model = controller.robot.true_model
        self.dynamics = bool(plant.dynamics)  # the plant's own: it takes â, θ̇ may lag u
        self.exact: Any = None
        if cfg.record_accuracy:
            from rr_toolkit.qp.registry import get_solver

            self.exact = get_solver("exact")
        self.sane = _SaneRange(controller)
        self.pose = controller.m == 6
        fixed = controller.fixed_box
        self.fixed_lb = None if fixed is None else fixed[0]
        self.stepper = _stepper(controller, plant)
        #: θ of the next cycle (the plant's state; each step returns the next).
        self.theta = plant.theta

    def run(self, k: int) -> bool:
        """Cycle k: measure, step, record, move the plant; False when the run stops here."""
        log, dt, theta = self.log, self.dt, self.theta
        x_d, xd_dot = log.x_d[k], self.path_velocity[k]
        x_true = self.true_model.position(theta)
        x = x_true + self.noise[k] if self.noise.shape[0] else x_true
        orientation = e_o = None
        if self.pose:
            rotation_d, omega_d = self.trajectory.rotation(k * dt)  # type: ignore[attr-defined]
            orientation = (self.true_model.rotation(theta), rotation_d, omega_d)
            log.e_o[k] = e_o = orientation_error(orientation[0], rotation_d)
        try:
            step = self.stepper(theta, x, x_d, xd_dot, orientation, e_o)
        except OverflowError:  # a gain so large that a Python float overflows (Gamma = 1e300)
            log.diverged = True
            log.meta["diverged_reason"] = "overflow in the controller step"
            return False
        except InvalidInputError:
            # the step refused a non-finite state (a plant's NaN θ; the plants whose state is
            # not fresh are checked before the step, a controller subclass's public step
            # checks itself): the run diverged there, as the sane range says of the others
            if np.isfinite(theta).all() and np.isfinite(x).all():
                raise
            log.diverged = True
            log.meta["diverged_reason"] = (
                f"cycle {k} (t = {k * dt:g} s): non-finite theta or x before the controller step"
            )
            return False
        u = step.u
        # The range applies to the solver's own answer (before the controller's Ω policy
        # clipped it): a network that answers 1e6 rad/s has diverged, clipped or not.
        reason = self.sane.violation(theta, u if step.fallback_used else step.result.u, step.a_hat)
        if reason:
            log.diverged = True
            log.meta["diverged_reason"] = f"cycle {k} (t = {k * dt:g} s): {reason}"
            return False
        _record(log, k, x_true, theta, step, self.fixed_lb)
        if self.exact is not None:
            star = self.exact.solve(step.qp)
            if star.ok:
                log.dist_to_exact[k] = float(np.max(np.abs(u - star.u)))
        log.cycles = k + 1
        plant = self.plant
        if self.dynamics:
            plant.set_estimate(step.a_hat)
        try:
            self.theta = plant.step(u, dt)
        except RRToolkitError as exc:  # the dynamic plant's own divergence check
            log.diverged = True
            log.meta["diverged_reason"] = f"cycle {k} (t = {k * dt:g} s): the plant diverged: {exc}"
            return False
        if self.dynamics:
            log.velocity_error[k] = float(np.linalg.norm(plant.velocity - u))
        return True
