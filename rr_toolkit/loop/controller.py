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
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from rr_toolkit.core._validation import as_shaped, as_vector, real_array
from rr_toolkit.core.compiled import LazyKernel
from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.loop.adaptation import check_adaptation, make_adaptation
from rr_toolkit.model.robot import Limits, Robot
from rr_toolkit.qp.kernels import box_least_squares, regularised_box_least_squares
from rr_toolkit.qp.problem import VelocityQP, velocity_box
from rr_toolkit.qp.result import SolveResult, Status, malformed
from rr_toolkit.qp.solver import SOLVER_ERROR, BaseSolver, _SigintWatch

__all__ = [
    "FALLBACK_POINT",
    "FALLBACK_POLICIES",
    "OMEGA_POLICIES",
    "TASK_DIMENSIONS",
    "USABLE",
    "Controller",
    "check_solver",
    "ControllerConfig",
    "damped_box_least_squares",
    "fallback_damping",
    "StepOutput",
    "orientation_error",
]

#: Task name -> its dimension m: ``position`` (the chapter's) and ``pose`` (SPEC §5).
TASK_DIMENSIONS = {"position": 3, "pose": 6}

#: Statuses whose u the controller applies (after the Ω policy).
USABLE = (Status.OPTIMAL, Status.INACCURATE)

#: ``extras`` key of a solver result holding a box least-squares point the solver computed
#: anyway (the ``exact`` solver's infeasibility test): the ``least_squares`` fallback reuses it
#: instead of solving again, so an infeasible cycle costs about what a feasible one does.
FALLBACK_POINT = "least_squares_u"

#: What the controller does with a usable answer outside Ω (see ``ControllerConfig``).
OMEGA_POLICIES = ("clip", "fallback")


def _fallback_box_least_squares(qp: VelocityQP, hint: np.ndarray | None = None) -> np.ndarray:
    """Lexicographic: u ∈ Ω minimising ‖Ĵu − b₀‖, then the least ‖u‖ among those (exact, slow)."""
    del hint
    return box_least_squares(qp)


def _fallback_least_squares(qp: VelocityQP, hint: np.ndarray | None = None) -> np.ndarray:
    """Box least squares on the task, lightly regularised: ``min ‖Ĵu − b₀‖² + δ‖u‖²`` over Ω.

    δ = 1e-8‖Ĵ‖²_F/m (:func:`~rr_toolkit.qp.kernels.regularised_box_least_squares`); the
    exact lexicographic :func:`~rr_toolkit.qp.kernels.box_least_squares` if its check fails.
    ``hint`` is that same point when the solver computed it already (``FALLBACK_POINT``).
    """
    if hint is not None:
        return hint
    u = regularised_box_least_squares(qp.J, qp.b, qp.lb, qp.ub)
    return box_least_squares(qp) if u is None else u


def fallback_damping(J: np.ndarray, sigma_min_m: float, damping_max: float) -> float:
    """λ² of the damped fallback: ``λ_max² (1 − (σ_min/ε)²)`` if σ_min(Ĵ) < ε, else 0.

    The classic rule (Nakamura & Hanafusa; Chiaverini): damping grows smoothly from 0 at
    σ_min = ε to λ_max² at a singularity; a well-conditioned Ĵ (σ_min ≥ ε) is left
    undamped, so the fallback there is exactly :func:`_fallback_least_squares`.  ε and λ_max
    are in Ĵ's units (m/rad for the position rows).
    """
    if damping_max <= 0.0 or sigma_min_m <= 0.0:
        return 0.0
    sigma = float(np.linalg.svd(J, compute_uv=False)[-1])
    if sigma >= sigma_min_m:
        return 0.0
    return damping_max**2 * (1.0 - (sigma / sigma_min_m) ** 2)


def damped_box_least_squares(qp: VelocityQP, damping: float) -> np.ndarray | None:
    """``argmin_{u∈Ω} ‖Ĵu − b₀‖² + λ²‖u‖²`` (λ² = ``damping`` > 0), or ``None`` if not solved.

    A strictly convex box QP (Hessian ĴᵀĴ + λ²I) by the compiled active set of
    :func:`rr_toolkit.qp.boxqp.box_qp`; finite bounds only (else ``None``).
    """
    from rr_toolkit.qp.boxqp import box_qp

    if not (np.isfinite(qp.lb).all() and np.isfinite(qp.ub).all()):
        return None
    H = qp.J.T @ qp.J + damping * np.eye(qp.n)
    u, residual, _ = box_qp(H, -(qp.J.T @ qp.b), qp.lb, qp.ub)
    if not math.isfinite(residual) or residual > 1e-9 * (1.0 + float(np.max(np.abs(H)))):
        return None
    return np.minimum(np.maximum(u, qp.lb), qp.ub)


def _fallback_task_scaling(qp: VelocityQP, hint: np.ndarray | None = None) -> np.ndarray:
    """Largest s in [0, 1] with s·b₀ reachable in Ω (bisection), then the QP's optimum at s·b₀.

    Reachability of s·b₀ is decided by the regularised box least-squares residual (a point
    with ‖Ĵu − s b₀‖ at round-off level exists); the optimum at the largest such s is
    :func:`~rr_toolkit.qp.kernels.box_least_squares`, which is the optimum of (2.10) for a
    feasible right-hand side.  Needs 0 ∈ Ω (else: the lexicographic box least squares).
    """
    del hint
    if not (np.all(qp.lb <= 0) and np.all(qp.ub >= 0)):
        return box_least_squares(qp)
    low, high = 0.0, 1.0
    scale = 1e-9 * (1.0 + float(np.max(np.abs(qp.b))))
    for _ in range(30):
        mid = 0.5 * (low + high)
        u = regularised_box_least_squares(qp.J, mid * qp.b, qp.lb, qp.ub)
        if u is not None and float(np.max(np.abs(qp.J @ u - mid * qp.b))) <= scale:
            low = mid
        else:
            high = mid
    return box_least_squares(VelocityQP.trusted(qp.J, low * qp.b, qp.lb, qp.ub, qp.W))


def _fallback_zero(qp: VelocityQP, hint: np.ndarray | None = None) -> np.ndarray:
    """Stop: u = P_Ω(0)."""
    del hint
    return qp.project(np.zeros(qp.n))


#: Fallback policies for cycles a discrete solver cannot solve (name -> function of the QP and
#: of the solver's least-squares point if it has one).
FALLBACK_POLICIES: dict[str, Callable[[VelocityQP, np.ndarray | None], np.ndarray]] = {
    "least_squares": _fallback_least_squares,
    "box_least_squares": _fallback_box_least_squares,
    "task_scaling": _fallback_task_scaling,
    "zero": _fallback_zero,
}


@dataclass
class ControllerConfig:
    """Gains and options; defaults are the chapter's set-up (Sect. 2.4.1).

    Attributes:
        k: position-loop gain [1/s] (2.6).
        rho: exponent of the finite-time variant ``k |e|^ρ sgn(e)``; 1 is (2.6).
        gamma: adaptation gain Γ (scalar or diagonal, length l) (2.9).
        adapt: run the adaptation law; False is the law ``off`` whatever ``adaptation`` says.
        adaptation: name in :data:`rr_toolkit.loop.adaptation.ADAPTATION_LAWS` (``chapter``: (2.9),
            ``feasible-only``, ``dead-zone``, ``sigma``, ``projection``, ``off``).
        adaptation_settings: the law's settings (e.g. ``{"threshold_m": 1e-3}``), checked here.
        speed_limit_rad_s: symmetric speed box ±value; ``None`` uses the robot's URDF limits.
        alpha: angle-limit gain α [1/s] of (2.10c); ``None`` = speed box only (the chapter).
        fallback: name in :data:`FALLBACK_POLICIES`, applied to every discrete solver alike:
            ``least_squares`` (default: box least squares on the task, regularised by
            1e-8‖Ĵ‖²‖u‖²), ``box_least_squares`` (lexicographic, exact but slower),
            ``task_scaling`` (largest feasible fraction of b₀, bisection), ``zero`` (stop).
            ``least_squares`` is damped near singularities: ``+ λ²‖u‖²`` with
            λ² = λ_max²(1 − (σ_min(Ĵ)/ε)²) while σ_min(Ĵ) < ε (:func:`fallback_damping`;
            ε = ``fallback_damping_sigma``, λ_max = ``fallback_damping_max``, 0 = off).
            It replaces u when the solver returns no usable answer: a status other than
            optimal/inaccurate, a non-finite or malformed u, or an exception (counted, the
            first message kept).
        fallback_for_baselines: put the JMPI/DLS baselines (solvers that always answer) behind
            the fallback policy too; default ``False``: they apply their own clipped answer
            every cycle, as published.
        outside_omega: what to do with a usable answer outside Ω (by more than 1e-12 rad/s):
            ``clip`` (default: project it onto Ω and count the cycle and the amount) or
            ``fallback`` (treat it as unusable).  The plant never receives u outside Ω.
        fallback_damping_sigma: ε [Ĵ's units, m/rad] below which σ_min(Ĵ) damps the
            ``least_squares`` fallback; default 0 (undamped, as before).  Scenarios resolve it
            per robot (:meth:`rr_toolkit.loop.scenarios.Scenario.controller_config`: 0.2 m/rad on
            every robot but the chapter's JACO2).
        fallback_damping_max: λ_max [m/rad], the damping at a singularity (default 0.05).
        dt_s: control period [s].
        task: ``position`` (m = 3) or ``pose`` (m = 6: position and orientation, SPEC §5).
        k_o: orientation-loop gain [1/s] of the pose task (``ω_d + k_o e_o``).
    """

    k: float = 8.0
    rho: float = 1.0
    gamma: float | list[float] = 0.5
    adapt: bool = True
    adaptation: str = "chapter"
    adaptation_settings: dict[str, Any] = field(default_factory=dict)
    speed_limit_rad_s: float | None = 2.0
    alpha: float | None = None
    fallback: str = "least_squares"
    fallback_for_baselines: bool = False
    outside_omega: str = "clip"
    fallback_damping_sigma: float = 0.0
    fallback_damping_max: float = 0.05
    dt_s: float = 1e-3
    task: str = "position"
    k_o: float = 8.0

    def __post_init__(self) -> None:
        if self.task not in TASK_DIMENSIONS:
            raise UnknownNameError("task", str(self.task), TASK_DIMENSIONS)
        for name in ("k", "rho", "dt_s", "k_o"):
            value = getattr(self, name)
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (number and math.isfinite(value) and value > 0):
                raise InvalidInputError(
                    f"controller {name} must be a finite number > 0, got {value!r}"
                )
        for name in ("fallback_damping_sigma", "fallback_damping_max"):
            value = getattr(self, name)
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (number and math.isfinite(value) and value >= 0):
                raise InvalidInputError(
                    f"controller {name} must be a finite number >= 0, got {value!r}"
                )
        if self.fallback not in FALLBACK_POLICIES:
            raise UnknownNameError("fallback policy", self.fallback, FALLBACK_POLICIES)
        if self.outside_omega not in OMEGA_POLICIES:
            raise UnknownNameError("outside-Omega policy", self.outside_omega, OMEGA_POLICIES)
        if not isinstance(self.fallback_for_baselines, bool):
            raise InvalidInputError(
                f"fallback_for_baselines must be true or false, got {self.fallback_for_baselines!r}"
            )
        check_adaptation(self.adaptation, self.adaptation_settings)
        if self.speed_limit_rad_s is not None and not self.speed_limit_rad_s > 0:
            raise InvalidInputError(f"speed_limit_rad_s must be > 0, got {self.speed_limit_rad_s}")
        if self.alpha is not None and not self.alpha > 0:
            raise InvalidInputError(f"alpha must be > 0 [1/s], got {self.alpha}")

    @property
    def adaptation_law(self) -> str:
        """The law the controller runs: ``adaptation``, or ``off`` when ``adapt`` is False."""
        return self.adaptation if self.adapt else "off"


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


def checked_orientation(
    orientation: Any,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(R, R_d, ω_d)`` as real float arrays of shapes (3, 3), (3, 3), (3,); else a clear error."""
    if not isinstance(orientation, (tuple, list)) or len(orientation) != 3:
        raise InvalidInputError(
            "orientation must be a tuple (R, R_d, omega_d): measured and desired 3x3 rotations "
            f"and the desired angular velocity [rad/s], got {type(orientation).__name__}"
        )
    rotation, rotation_d, omega_d = (
        as_shaped(value, shape, name)
        for value, shape, name in zip(
            orientation,
            ((3, 3), (3, 3), (3,)),
            ("orientation R", "orientation R_d", "omega_d"),
            strict=True,
        )
    )
    return rotation, rotation_d, omega_d


@dataclass
class StepOutput:
    """What one control period produced (arrays are fresh copies)."""

    u: np.ndarray
    a_hat: np.ndarray
    b0: np.ndarray
    J_hat_u: np.ndarray
    result: SolveResult
    qp: VelocityQP
    fallback_used: bool
    step_time_s: float = 0.0
    clip_rad_s: float = 0.0
    extras: dict[str, float] = field(default_factory=dict)


class Controller:
    """Position loop + redundancy resolution by ``solver`` + online adaptation, for ``robot``.

    The controller owns a separate estimated Pinocchio model carrying â (the plant's model is
    never touched).  ``a_hat0`` defaults to the robot's nominal parameters.
    """

    def __init__(
        self,
        robot: Robot,
        solver: BaseSolver,
        config: ControllerConfig | None = None,
        a_hat0: np.ndarray | None = None,
    ) -> None:
        self.robot = robot
        self.solver = check_solver(solver)
        #: Whether the solver's own ``solve`` is BaseSolver's (it checks its results itself).
        self._checked = isinstance(solver, BaseSolver) and type(solver).solve is BaseSolver.solve
        if config is not None and not isinstance(config, ControllerConfig):
            raise InvalidInputError(
                f"config must be a ControllerConfig or None, got {type(config).__name__}"
            )
        self.config = config or ControllerConfig()
        cfg = self.config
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
        self._reset_counts()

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
        """
        cfg = self.config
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
            lb, ub = self._velocity_box(
                theta, lo.lower, lo.upper, hi.lower, hi.upper, float(cfg.alpha)
            )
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
        """
        theta = as_vector(theta, self.robot.n, "theta", finite=False)
        x, x_d, xd_dot = (  # the compiled arithmetic indexes them by their lengths: checked
            as_vector(value, 3, name, finite=False)
            for value, name in ((x, "x"), (x_d, "x_d"), (xd_dot, "xd_dot"))
        )
        if orientation is not None and self.config.task == "pose":
            orientation = checked_orientation(orientation)
        u, qp, result, fallback, clip, elapsed = self._advance(theta, x, x_d, xd_dot, orientation)
        return StepOutput(
            u.copy(), self.a_hat.copy(), qp.b, qp.J @ u, result, qp, fallback, elapsed, clip
        )

    def _advance(
        self,
        theta: np.ndarray,
        x: np.ndarray,
        x_d: np.ndarray,
        xd_dot: np.ndarray,
        orientation: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
    ) -> tuple[np.ndarray, VelocityQP, SolveResult, bool, float, float]:
        """:meth:`step` without its copies: ``(u, qp, result, fallback used, clip, time [s])``.

        ``u`` may be the solver's own array and â is :attr:`a_hat` itself (the simulator
        copies both into its log at once).
        """
        start = time.perf_counter()
        cfg = self.config
        e, b0 = np.empty(3), np.empty(3)
        self._task_velocity(x_d, x, xd_dot, float(cfg.k), float(cfg.rho), e, b0)
        e_o = omega_d = None
        if orientation is not None and cfg.task == "pose":
            rotation, rotation_d, omega_d = orientation
            e_o = orientation_error(rotation, rotation_d)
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

    def _solve(self, qp: VelocityQP) -> SolveResult:
        """The solver's result; an exception or a malformed result becomes status ERROR.

        Counted in :attr:`solver_error_count` (first message kept): an exception out of
        ``solve`` (``SystemExit`` included; a ``KeyboardInterrupt`` only when it is not the
        user's Ctrl-C, see :class:`~rr_toolkit.qp.solver.BaseSolver`), a result that is not a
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
