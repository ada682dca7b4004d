"""The chapter's controller, one control period at a time, with any solver of the interface.

One :meth:`Controller.step` maps ``(θ, measured x, x_d, ẋ_d)`` to the joint-velocity command u:

1. position loop (2.6), or its finite-time variant: ``b₀ = ẋ_d + k |e|^ρ sgn(e)``, e = x_d − x;
   for the ``pose`` task (m = 6, SPEC §5) also the orientation rows ``ω_d + k_o e_o`` with
   ``e_o = log₃(R_d Rᵀ)`` and Ĵ the 6×n world-aligned frame Jacobian [J_v; J_ω];
2. Ω of (2.10c) from the speed limits and, optionally, the angle limits with gain α;
3. the QP (2.10) with ``Ĵ = J(θ, â)`` from the controller's own estimated Pinocchio model, solved
   by the solver (the RNN in *track* use integrates (2.12a,b) over the period from its carried
   state; discrete solvers solve once per period);
4. if a discrete solver does not return a usable solution (infeasible, iteration cap, error, or
   non-finite u), the **fallback policy** replaces u — one policy for every discrete solver,
   configurable, counted (SPEC §1);
5. adaptation: the configured law of :mod:`rr_toolkit.loop.adaptation`, by default (2.9)
   ``â ← â − dt Γ Y(θ, u)ᵀ e`` (explicit Euler over the period, u held), on the position error
   alone for both tasks: the angular rows of Y are zero (the uncertain translations do not
   enter J_ω), so ``Y_vᵀ e_p`` is the whole of ``[Y_v; 0]ᵀ [e_p; e_o]``.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Literal

import numpy as np
import pinocchio as pin

from rr_toolkit.core._validation import as_vector, real_array
from rr_toolkit.core.compiled import LazyKernel
from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.loop.adaptation import make_adaptation
from rr_toolkit.loop.compiled_step import CompiledStep
from rr_toolkit.loop.controller_config import (
    ENGINES,
    TASK_DIMENSIONS,
    ControllerConfig,
    engine_override,
)
from rr_toolkit.loop.fallbacks import (
    FALLBACK_POINT,
    FALLBACK_POLICIES,
    damped_box_least_squares,
    fallback_damping,
)
from rr_toolkit.loop.hot_step import HotStep, disarming
from rr_toolkit.loop.step_inputs import (
    checked_config,
    checked_estimate,
    checked_law,
    checked_limits,
    checked_orientation,
    ready,
    refuse_non_finite,
)
from rr_toolkit.loop.step_output import StepOutput, _CompiledStepOutput
from rr_toolkit.model.definition import Limits
from rr_toolkit.model.robot import Robot
from rr_toolkit.qp.contract import SOLVER_ERROR, BaseSolver, _SigintWatch
from rr_toolkit.qp.problem import VelocityQP, velocity_box
from rr_toolkit.qp.result import SolveResult, Status, malformed

__all__ = [
    "ENGINES",
    "USABLE",
    "Controller",
    "StepOutput",
    "check_solver",
    "orientation_error",
]

#: Statuses whose u the controller applies (after the Ω policy).
USABLE = (Status.OPTIMAL, Status.INACCURATE)


def orientation_error(rotation: np.ndarray, rotation_d: np.ndarray) -> np.ndarray:
    """``e_o = log₃(R_d Rᵀ)`` [rad]: the world rotation vector taking R to R_d (SPEC §5)."""
    return np.asarray(pin.log3(rotation_d @ rotation.T))


#: The members the controller calls on its solver (any other member is optional for it).
SOLVER_MEMBERS = ("solve", "reset")


def check_solver(solver: Any) -> Any:
    """``solver`` if it is a solver instance: a BaseSolver, or an object with ``solve``/``reset``.

    ``None``, a name (use :func:`~rr_toolkit.get_solver` first), a class (not an instance) or
    an object without callable ``solve`` and ``reset`` is an InvalidInputError saying so.
    """
    hint = "pass a solver instance, e.g. rr_toolkit.get_solver('exact')"
    if isinstance(solver, BaseSolver):
        return solver
    if solver is None or isinstance(solver, (str, bytes)):
        raise InvalidInputError(f"solver must be a solver instance, got {solver!r}; {hint}")
    if isinstance(solver, type):
        raise InvalidInputError(
            f"solver must be a solver instance, got the class {solver.__name__}; {hint} "
            f"or {solver.__name__}()"
        )
    missing = [name for name in SOLVER_MEMBERS if not callable(getattr(solver, name, None))]
    if missing:
        raise InvalidInputError(
            f"solver must be a solver instance (a BaseSolver, or an object with solve(qp) and "
            f"reset()); {type(solver).__name__} lacks {', '.join(missing)}; {hint}"
        )
    return solver


def _assigned_a_hat(controller: Controller, value: object) -> np.ndarray:
    """An assigned â checked, and carried by the estimate (once it exists) as by every period."""
    a_hat = controller.robot.check_parameters(value)
    estimate = controller.__dict__.get("estimate")
    if estimate is not None:
        estimate.set_parameters(a_hat)
    return a_hat


_THREE = (3,)


class Controller:
    """Position loop + redundancy resolution by ``solver`` + online adaptation, for ``robot``.

    The controller owns a separate estimated Pinocchio model carrying â (the plant's model is
    never touched).  ``a_hat0`` defaults to the robot's nominal parameters.  ``engine``
    (``compiled`` or ``python``, :data:`ENGINES`) overrides the config's ``engine`` and the
    environment's (``RR_TOOLKIT_ENGINE``, :func:`~rr_toolkit.loop.setting_kinds.engine_override`),
    which overrides the config's.
    """

    def __init__(
        self,
        robot: Robot,
        solver: BaseSolver,
        config: ControllerConfig | None = None,
        a_hat0: np.ndarray | None = None,
        *,
        engine: str | None = None,
    ) -> None:
        self.robot = robot
        self._theta_shape = (robot.n,)  # what step() checks θ against
        self.solver = check_solver(solver)
        #: Whether the solver's own ``solve`` is BaseSolver's (it checks its results itself).
        self._checked = isinstance(solver, BaseSolver) and type(solver).solve is BaseSolver.solve
        if config is not None and not isinstance(config, ControllerConfig):
            raise InvalidInputError(
                f"config must be a ControllerConfig or None, got {type(config).__name__}"
            )
        self.config = config or ControllerConfig()
        cfg = self.config
        if engine is None:
            engine = engine_override() or cfg.engine
        if engine not in ENGINES:
            raise UnknownNameError("controller engine", str(engine), ENGINES)
        a0 = robot.nominal_parameters if a_hat0 is None else robot.check_parameters(a_hat0)
        self.a_hat = a0.copy()
        self.estimate = robot.model(a0)
        gamma = real_array(cfg.gamma, "gamma (diagonal of Γ)")
        if gamma.ndim > 1 or gamma.size not in (1, robot.l):
            raise InvalidInputError(
                f"gamma (diagonal of Γ) must be a number or {robot.l} numbers, got shape "
                f"{gamma.shape}"
            )
        gamma = np.broadcast_to(gamma, (robot.l,)).copy()
        self.gamma = as_vector(gamma, robot.l, "gamma (diagonal of Γ)")
        if np.any(self.gamma <= 0):
            raise InvalidInputError(f"gamma must be > 0, got {self.gamma}")
        if cfg.speed_limit_rad_s is None:
            self.speed_limits = robot.speed_limits
        else:
            v = np.full(robot.n, float(cfg.speed_limit_rad_s))
            self.speed_limits = Limits(-v, v)
        self.joint_limits = robot.joint_limits if cfg.alpha is not None else None
        # Without angle limits Ω is the same every period: build it once, read-only.
        self._fixed_box: tuple[np.ndarray, np.ndarray] | None = None
        if self.joint_limits is None:
            lb, ub = velocity_box(robot.default_theta, self.speed_limits)
            lb.flags.writeable = False
            ub.flags.writeable = False
            self._fixed_box = (lb, ub)
        self._fallback = FALLBACK_POLICIES[cfg.fallback]
        self.adaptation = make_adaptation(
            cfg.adaptation_law, self.gamma, a0, cfg.adaptation_settings
        )
        self._is_rnn = bool(getattr(solver, "continuous", False))
        self._own_answer = self._is_rnn or (
            bool(getattr(solver, "always_answers", False)) and not cfg.fallback_for_baselines
        )
        self._clip = cfg.outside_omega == "clip"
        #: ``compiled``: periods the compiled step covers run as one call
        #: (:mod:`rr_toolkit.loop.compiled_step`); ``python``: every period on the Python path.
        self.engine = engine
        self._fast: CompiledStep | None | bool = engine == "compiled"  # True: not built yet
        self._hot: HotStep | Literal[False] | None = None  # False: it never serves this one
        self._reset_counts()

    # Assigning one of these drops the hot path, which holds the objects it was armed with;
    # an assigned value is checked (step_inputs), the limits kept as read-only copies.
    solver = disarming(
        "solver",
        "The solver of (2.10) (a solver instance; see check_solver).",
        lambda controller, value: check_solver(value),
    )
    adaptation = disarming(
        "adaptation", "The adaptation law (:class:`AdaptationLaw`).", checked_law
    )
    estimate = disarming("estimate", "The estimated Pinocchio model carrying â.", checked_estimate)
    config = disarming(
        "config", "The :class:`ControllerConfig` the controller was built with.", checked_config
    )
    speed_limits = disarming(
        "speed_limits",
        "Ω's speed limits [rad/s] (:class:`Limits`, read-only copies).",
        checked_limits("speed_limits", optional=False),
    )
    joint_limits = disarming(
        "joint_limits",
        "The angle limits of (2.10c) [rad] (:class:`Limits`, read-only copies), or None.",
        checked_limits("joint_limits", optional=True),
    )
    a_hat = disarming(
        "a_hat",
        "The estimate â [m] (l,), updated in place every period.  An assigned one is checked "
        "(l finite numbers, stored as a float64 array) and written into :attr:`estimate`; "
        "after writing into it in place, call ``estimate.set_parameters(a_hat)`` yourself.",
        lambda controller, value: _assigned_a_hat(controller, value),
    )

    def _reset_counts(self) -> None:
        #: Cycles whose u the fallback policy replaced.
        self.fallback_count = 0
        #: Of those, the cycles the ``least_squares`` fallback damped (σ_min(Ĵ) < ε).
        self.damped_fallback_count = 0
        #: Cycles whose usable answer was outside Ω and clipped onto it.
        self.clipped_count = 0
        #: Solver calls that raised or returned a malformed result (then: status error).
        self.solver_error_count = 0
        #: The first such error's message ("" if none).
        self.first_solver_error = ""
        self.cycles = 0

    def reset(self, a_hat0: np.ndarray | None = None) -> None:
        """Back to â(0) and a fresh solver state."""
        a0 = (
            self.robot.nominal_parameters if a_hat0 is None else self.robot.check_parameters(a_hat0)
        )
        self.a_hat = a0.copy()
        self.estimate.set_parameters(a0)
        self.adaptation.reset(a0)
        self.solver.reset()
        self._reset_counts()

    @property
    def compiled_step(self) -> CompiledStep | None:
        """The compiled period this controller runs (built on first use), or ``None``.

        ``None`` for ``engine = "python"`` or when it does not apply (its
        :attr:`~rr_toolkit.loop.compiled_step.CompiledStep.reason` is in :attr:`engine_note`).
        """
        fast = self._fast
        if fast is True:
            built = CompiledStep.for_controller(self)
            self._engine_note = built.reason
            fast = self._fast = None if built.reason else built
        return fast if isinstance(fast, CompiledStep) else None

    @property
    def engine_note(self) -> str:
        """Why the compiled period is not used (``""`` when it is, or not yet decided)."""
        self.compiled_step  # noqa: B018 - decides it
        return getattr(self, "_engine_note", "engine = python" if self.engine == "python" else "")

    @property
    def fixed_box(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Ω as ``(lb, ub)`` [rad/s] when it is the same every period (no angle limits), or None.

        Read-only arrays, held by every QP of this controller.
        """
        return self._fixed_box

    @property
    def m(self) -> int:
        """Task dimension: 3 for ``position``, 6 for ``pose``."""
        return TASK_DIMENSIONS[self.config.task]

    def build_qp(
        self,
        theta: np.ndarray,
        e: np.ndarray,
        xd_dot: np.ndarray,
        e_o: np.ndarray | None = None,
        omega_d: np.ndarray | None = None,
    ) -> VelocityQP:
        """The QP (2.10) of this period: b₀ from (2.6), Ĵ from the estimate, Ω from (2.10c).

        For the pose task ``e_o`` [rad] and ``omega_d`` [rad/s] give the orientation rows
        ``ω_d + k_o e_o`` of b₀ and Ĵ is the (6, n) frame Jacobian.

        Raises:
            InvalidInputError: an input of the wrong length or kind, or with a NaN or
                infinite entry (the QP it returns is not checked again before a solve).
        """
        cfg = self.config
        theta = as_vector(theta, self.robot.n, "theta")
        e = as_vector(e, 3, "e")
        xd_dot = as_vector(xd_dot, 3, "xd_dot")
        if e_o is not None:
            e_o = as_vector(e_o, 3, "e_o")
        if omega_d is not None:
            omega_d = as_vector(omega_d, 3, "omega_d")
        if cfg.rho == 1.0:
            b0 = xd_dot + cfg.k * e
        else:
            b0 = xd_dot + cfg.k * np.abs(e) ** cfg.rho * np.sign(e)
        return self._assemble(theta, b0, e_o, omega_d)

    def _assemble(
        self,
        theta: np.ndarray,
        b0: np.ndarray,
        e_o: np.ndarray | None = None,
        omega_d: np.ndarray | None = None,
    ) -> VelocityQP:
        """The QP of this period from the position rows of b₀ (see :meth:`build_qp`)."""
        cfg = self.config
        if cfg.task == "pose":
            if e_o is None or omega_d is None:
                raise InvalidInputError("the pose task needs the orientation error and ω_d")
            b0 = np.concatenate([b0, omega_d + cfg.k_o * e_o])
            J_hat = self.estimate.pose_and_jacobian(theta)[2]  # fresh from Pinocchio each call
        else:
            J_hat = self.estimate.jacobian(theta)  # a fresh array from Pinocchio each call
        if self._fixed_box is not None:
            lb, ub = self._fixed_box
        else:
            assert self.joint_limits is not None and cfg.alpha is not None
            lo, hi = self.speed_limits, self.joint_limits
            rows = np.empty((2, theta.size))
            self._velocity_box(
                theta, lo.lower, lo.upper, hi.lower, hi.upper, float(cfg.alpha), rows
            )
            lb, ub = rows
        return VelocityQP.trusted(J_hat, b0, lb, ub)

    def step(
        self,
        theta: np.ndarray,
        x: np.ndarray,
        x_d: np.ndarray,
        xd_dot: np.ndarray,
        orientation: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> StepOutput:
        """One control period; returns the command and what went into it.

        ``orientation = (R, R_d, ω_d)`` (measured and desired rotation, desired world angular
        velocity [rad/s]) is needed by the pose task and ignored by the position task.
        The arithmetic around the Pinocchio calls and the solver is compiled
        (:mod:`rr_toolkit.core.compiled`: b₀ and e, Ω with angle limits, Yᵀe); its NumPy
        references are :meth:`build_qp` and
        :func:`~rr_toolkit.core.compiled.columns_times_reference`.

        When the period runs as one compiled call (:attr:`compiled_step`; for the position
        task with ``exact``, ``jmpi`` or ``dls`` the whole call, :mod:`~rr_toolkit.loop.hot_step`),
        the result's ``a_hat``, ``result``, ``qp``, ``b0``, ``J_hat_u`` and ``extras`` are built
        from that call's own output when first read (the same values; a loop that reads only
        ``u`` does not pay for them); ``u`` and ``a_hat`` are the result's own arrays either way.

        Raises:
            InvalidInputError: an input of the wrong length or kind, or a measurement or
                target with a NaN or infinite entry (named, with its indices); the
                controller's state (â, the estimate, the solver's) is then unchanged.
        """
        hot = self._hot
        if hot:  # one compiled call whose dispatcher and kernel check the inputs (hot_step)
            done = hot.step(theta, x, x_d, xd_dot)
            if done is not None:
                return done
        # The compiled arithmetic indexes them by their lengths: checked (float64 vectors of
        # the right lengths, the common case, by `ready`; anything else by as_vector).
        shape = self._theta_shape
        if not (
            ready(theta, shape)
            and ready(x, _THREE)
            and ready(x_d, _THREE)
            and ready(xd_dot, _THREE)
        ):
            theta = as_vector(theta, self.robot.n, "theta")
            x = as_vector(x, 3, "x")
            x_d = as_vector(x_d, 3, "x_d")
            xd_dot = as_vector(xd_dot, 3, "xd_dot")
        start = time.perf_counter()  # as the Python path's: from after the checks
        e_o = omega_d = None
        if orientation is not None and self.config.task == "pose":
            orientation = checked_orientation(orientation)
            rotation, rotation_d, omega_d = orientation
            e_o = orientation_error(rotation, rotation_d)
        fast: Any = self._fast if self._fast is not True else self.compiled_step
        done = fast.step_output(theta, x, x_d, xd_dot, e_o, omega_d) if fast else None
        if done is None:  # the Python path (not the compiled call again)
            # the compiled call hands back a non-finite input untouched; here it would turn
            # â and the estimate into NaN for every later period: refused, naming it
            pose = orientation if e_o is not None else None  # checked_orientation's arrays
            if not self._finite(theta, x, x_d, xd_dot) or (
                pose is not None and not all(np.isfinite(part).all() for part in pose)
            ):
                refuse_non_finite(theta, x, x_d, xd_dot, pose)
            out = self._output(theta, x, x_d, xd_dot, orientation, e_o, compiled=False)
            out.u, out.a_hat = out.u.copy(), out.a_hat.copy()
            return out
        # One compiled call: the result and QP objects are built when read.
        lazy = _CompiledStepOutput.__new__(_CompiledStepOutput)
        lazy._period, lazy._done, lazy.u, lazy.clip_rad_s = fast, done, done[4], done[5]
        lazy.a_hat, lazy.fallback_used = self.a_hat.copy(), False
        lazy.step_time_s = time.perf_counter() - start
        if hot is None or (hot and hot.stale):  # the next periods' hot path, from this state
            self._hot = HotStep.arm(fast)
        return lazy

    def step_trusted(
        self,
        theta: np.ndarray,
        x: np.ndarray,
        x_d: np.ndarray,
        xd_dot: np.ndarray,
        orientation: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
        e_o: np.ndarray | None = None,
    ) -> StepOutput:
        """:meth:`step` for a loop whose arrays are already right, without the checks and copies.

        The fast path of a loop that builds its own inputs (the simulator's): θ, x, x_d and
        ẋ_d must be float64 vectors of length n, 3, 3, 3 (they are not checked: the compiled
        arithmetic indexes them by those lengths); the pose task's ``orientation`` is checked as
        in :meth:`step`.  ``u`` and ``a_hat`` of the result are the controller's own arrays,
        valid until the next call (copy them to keep them).  ``e_o``: the pose task's
        :func:`orientation_error` of ``orientation`` when the caller has it already.
        """
        if orientation is not None and self.config.task == "pose":
            orientation = checked_orientation(orientation)
        return self._output(theta, x, x_d, xd_dot, orientation, e_o)

    def _output(
        self,
        theta: np.ndarray,
        x: np.ndarray,
        x_d: np.ndarray,
        xd_dot: np.ndarray,
        orientation: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        e_o: np.ndarray | None,
        compiled: bool = True,
    ) -> StepOutput:
        """:meth:`step_trusted` after its check (``compiled=False``: the Python path only)."""
        u, qp, result, fallback, clip, elapsed = self._advance(
            theta, x, x_d, xd_dot, orientation, e_o, compiled
        )
        return StepOutput(u, self.a_hat, qp.b, qp.J @ u, result, qp, fallback, elapsed, clip)

    def _advance(
        self,
        theta: np.ndarray,
        x: np.ndarray,
        x_d: np.ndarray,
        xd_dot: np.ndarray,
        orientation: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        e_o: np.ndarray | None = None,
        compiled: bool = True,
    ) -> tuple[np.ndarray, VelocityQP, SolveResult, bool, float, float]:
        """:meth:`step` without its copies: ``(u, qp, result, fallback used, clip, time [s])``.

        ``u`` may be the solver's own array and â is :attr:`a_hat` itself (the simulator
        copies both into its log at once).  ``e_o``: the pose task's
        :func:`orientation_error` of ``orientation`` when the caller has it already (the
        simulator logs it), else computed here.  ``compiled=False``: the Python path, the
        compiled period not tried (its caller tried it already).
        """
        start = time.perf_counter()
        cfg = self.config
        given, e_o, omega_d = e_o, None, None
        if orientation is not None and cfg.task == "pose":
            rotation, rotation_d, omega_d = orientation
            e_o = orientation_error(rotation, rotation_d) if given is None else given
        fast = (self._fast if self._fast is not True else self.compiled_step) if compiled else None
        if fast:  # one compiled call, or None: this period on the Python path
            done = fast.advance(theta, x, x_d, xd_dot, e_o, omega_d, start)
            if done is not None:
                return done
        e, b0 = np.empty(3), np.empty(3)
        self._task_velocity(x_d, x, xd_dot, float(cfg.k), float(cfg.rho), e, b0)
        qp = self._assemble(theta, b0, e_o, omega_d)
        result = self._solve(qp)
        u, fallback, clip = self._command(qp, result)
        a_hat = self.a_hat
        law = self.adaptation
        if law.adapts:
            gain = law.euler_gain(cfg.dt_s)
            if gain is not None:  # (2.9) in one compiled pass over Pinocchio's dJ
                dJ, columns = self.robot.regressor_time_variation(theta, u)
                self._adaptation_step(a_hat, gain, dJ, columns, e)
                self.estimate.set_parameters(a_hat)
            else:
                solved = not fallback and result.status is Status.OPTIMAL  # Ĵu = b₀ held
                yte = self.robot.regressor_transpose_times(theta, u, e)  # Y(θ, u)ᵀ e
                if law.update(a_hat, yte, e, cfg.dt_s, solved):
                    self.estimate.set_parameters(a_hat)
        self.cycles += 1
        return u, qp, result, fallback, clip, time.perf_counter() - start

    #: The compiled ``(e, b₀)`` of (2.6), (2.9) over ``dJ`` and Ω with angle limits
    #: (:mod:`rr_toolkit.core.compiled`).
    _task_velocity = LazyKernel("task_velocity")
    _adaptation_step = LazyKernel("adaptation_step")
    _velocity_box = LazyKernel("velocity_box")
    _finite = LazyKernel("finite")

    def _solve(self, qp: VelocityQP) -> SolveResult:
        """The solver's result; an exception or a malformed result becomes status ERROR.

        Counted in :attr:`solver_error_count` (first message kept): an exception out of
        ``solve`` (``SystemExit`` included; a ``KeyboardInterrupt`` only when it is not the
        user's Ctrl-C, see :class:`~rr_toolkit.qp.contract.BaseSolver`), a result that is not a
        well-formed :class:`SolveResult` (:func:`~rr_toolkit.qp.result.malformed`), and a result
        :meth:`BaseSolver.solve` itself marked so (``extras["solver_error"]``).
        """
        sigints = _SigintWatch.count
        try:
            result: Any = self.solver.solve(qp) if self._checked else self._call_solver(qp)
        except KeyboardInterrupt:
            if _SigintWatch.count != sigints or not _SigintWatch.watching():
                raise  # the user's Ctrl-C: the run stops
            return self._solver_error(qp, "KeyboardInterrupt raised inside solve() without Ctrl-C")
        except (Exception, SystemExit) as exc:  # noqa: BLE001 - a misbehaving solver is counted
            return self._solver_error(qp, f"{type(exc).__name__}: {exc}")
        if self._checked:  # BaseSolver.solve checked it (and said why in extras if it failed)
            if result.status is Status.ERROR and SOLVER_ERROR in result.extras:
                self._solver_error(qp, result.extras[SOLVER_ERROR])
            return result
        defect = malformed(result, qp.n, qp.m)
        return result if defect is None else self._solver_error(qp, defect)

    def _call_solver(self, qp: VelocityQP) -> Any:
        """A duck-typed solver's ``solve(qp)``, its print() sent to stderr, not stdout.

        (:meth:`BaseSolver.solve` redirects print() itself.)
        """
        stdout = sys.stdout
        sys.stdout = sys.stderr
        try:
            return self.solver.solve(qp)
        finally:
            sys.stdout = stdout

    def _damped_fallback(self, qp: VelocityQP) -> np.ndarray | None:
        """The ``least_squares`` fallback damped near a singularity, or ``None`` (undamped)."""
        cfg = self.config
        if cfg.fallback != "least_squares":
            return None
        damping = fallback_damping(qp.J, cfg.fallback_damping_sigma, cfg.fallback_damping_max)
        if damping <= 0.0:
            return None
        self.damped_fallback_count += 1
        return damped_box_least_squares(qp, damping)

    def _solver_error(self, qp: VelocityQP, reason: str) -> SolveResult:
        """Count a misbehaving solve (first reason kept); a status-ERROR result carrying it."""
        self.solver_error_count += 1
        if not self.first_solver_error:
            name = getattr(self.solver, "name", type(self.solver).__name__)
            self.first_solver_error = f"solver {name!r}: {reason}"
        return SolveResult.failed(qp.n, Status.ERROR, exception=reason)

    def _command(self, qp: VelocityQP, result: SolveResult) -> tuple[np.ndarray, bool, float]:
        """``(u, fallback used, amount clipped [rad/s])``: the command the plant receives."""
        u = result.u
        # The answer check's residuals when the solver made it, else one compiled pass; its
        # box violation is finite exactly when u is.
        violation = (result.residuals or qp.residuals(u))[1]
        finite = math.isfinite(violation)
        if self._is_rnn and not finite:
            return u, False, 0.0  # the network itself diverged: the simulator reports it
        usable = finite and (self._own_answer or result.status in USABLE)
        clip = 0.0
        if usable and violation > 1e-12:
            if not self._clip:
                usable = False
            else:
                u = qp.project(u)
                clip = violation
                self.clipped_count += 1
        if not usable:
            damped = self._damped_fallback(qp)
            if damped is None:
                damped = self._fallback(qp, result.extras.get(FALLBACK_POINT))
            u = damped
            self.fallback_count += 1
            return u, True, 0.0
        return u, False, clip
