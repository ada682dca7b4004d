"""The velocity-level QP (2.10) as a plain object that checks its own answers.

``min ½ uᵀ W u  s.t.  J u = b,  lb ≤ u ≤ ub``  (W = I by default, the chapter's ``uᵀu``).

Multiplier convention, used by every solver and metric here: ``lam`` is the equality multiplier
of the Lagrangian ``½uᵀWu + lamᵀ(J u − b) + z_boxᵀ u`` (the convention of OSQP, ProxSuite and
qpsolvers), so stationarity reads ``W u + Jᵀ lam + z_box = 0`` and, for W = I, the optimum is
``u = P_Ω(−Jᵀ lam)`` — exactly the RNN's state λ in (2.12a,b).  ``z_box`` is positive where the
upper bound is active and negative where the lower bound is.

The problem is built apart from any solver (:func:`build_velocity_qp`, Pink's build/solve split)
and every residual is defined once, here, for tests, studies and solvers' stopping rules alike.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rr_toolkit.core._validation import FLOAT64, as_matrix, as_shaped, as_vector, real_array
from rr_toolkit.core.compiled import LazyKernel, residuals
from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.model.definition import Limits
from rr_toolkit.model.kinematics import KinematicModel
from rr_toolkit.model.robot import Robot

__all__ = ["VelocityQP", "build_velocity_qp", "velocity_box"]


class VelocityQP:
    """``min ½ uᵀWu  s.t.  J u = b, lb ≤ u ≤ ub``; inputs validated at construction.

    The QP holds its own copies of the arrays, read-only (``J``, ``b``, ``lb``, ``ub``, ``W``):
    a caller's later ``J[0, 0] = nan`` is not seen, and ``qp.ub[:] = 1e9`` raises
    ``ValueError`` (assignment destination is read-only).  Only real numbers are taken:
    complex, boolean or string entries are an :class:`~rr_toolkit.core.errors.InvalidInputError`.

    Args:
        J: (m, n) task Jacobian [m/rad].
        b: (m,) task velocity [m/s].
        lb, ub: (n,) joint-velocity bounds [rad/s]; infinite entries mean no bound.
        weights: ``None`` (W = I), an (n,) positive diagonal, or an (n, n) symmetric positive
            definite matrix.
    """

    __slots__ = ("J", "b", "lb", "ub", "W", "m", "n")

    def __init__(
        self,
        J: object,
        b: object,
        lb: object,
        ub: object,
        weights: object | None = None,
    ) -> None:
        J = as_matrix(J, (None, None), "J")
        m, n = J.shape
        if m == 0 or n == 0:
            raise InvalidInputError(f"J must be non-empty, got shape {J.shape}")
        b = as_vector(b, m, f"b (one entry per row of J, m={m})")
        lb = as_vector(lb, n, f"lb (one entry per column of J, n={n})", allow_inf=True)
        ub = as_vector(ub, n, f"ub (one entry per column of J, n={n})", allow_inf=True)
        low, high = lb.tolist(), ub.tolist()  # n Python floats: cheaper than 6 NumPy calls
        if any(lo > hi for lo, hi in zip(low, high, strict=True)):
            bad = np.flatnonzero(lb > ub).tolist()
            raise InvalidInputError(f"lb must be <= ub; violated at indices {bad}: {lb} > {ub}")
        if math.inf in low or -math.inf in high:
            raise InvalidInputError("lb cannot be +inf and ub cannot be -inf")
        W = None
        if weights is not None:
            w = real_array(weights, "weights")
            if w.ndim == 1:
                w = as_vector(w, n, "weights (diagonal)")
                if np.any(w <= 0):
                    raise InvalidInputError(f"diagonal weights must be > 0, got {w}")
                W = np.diag(w)
            else:
                W = as_matrix(w, (n, n), "weights")
                if not np.allclose(W, W.T) or np.linalg.eigvalsh(W).min() <= 0:
                    raise InvalidInputError("weights must be symmetric positive definite")
                W = W.copy()
        # The QP's own copies: a caller's later change to its arrays is not seen here.
        self._set(J.copy(), b.copy(), lb.copy(), ub.copy(), W)

    def _set(
        self,
        J: np.ndarray,
        b: np.ndarray,
        lb: np.ndarray,
        ub: np.ndarray,
        W: np.ndarray | None,
        freeze: bool = True,
    ) -> None:
        """Hold the arrays; ``freeze``: read-only, so ``qp.ub[:] = 1e9`` cannot widen Ω."""
        if freeze:
            for array in (J, b, lb, ub) if W is None else (J, b, lb, ub, W):
                array.setflags(write=False)
        self.J, self.b, self.lb, self.ub, self.W = J, b, lb, ub, W
        self.m, self.n = J.shape

    @classmethod
    def trusted(
        cls,
        J: np.ndarray,
        b: np.ndarray,
        lb: np.ndarray,
        ub: np.ndarray,
        W: np.ndarray | None = None,
    ) -> VelocityQP:
        """Build without validation, copies or freezing: the per-cycle form of the controller.

        For arrays the caller made for this QP alone and never writes again (the controller's
        fresh Ĵ and b₀ of each period, its read-only Ω); no check, no copy, no flag is paid.
        """
        qp = cls.__new__(cls)
        qp._set(J, b, lb, ub, W, freeze=False)
        return qp

    def copy(self) -> VelocityQP:
        """A deep copy, read-only (recorded problems must not alias the controller's buffers)."""
        W = None if self.W is None else self.W.copy()
        qp = VelocityQP.__new__(VelocityQP)
        qp._set(self.J.copy(), self.b.copy(), self.lb.copy(), self.ub.copy(), W)
        return qp

    # ------------------------------------------------------------------------------ pieces
    @property
    def P(self) -> np.ndarray:
        """The Hessian W as a dense (n, n) matrix."""
        return np.eye(self.n) if self.W is None else self.W

    def qpsolvers_problem(self, P: Any = None, J: Any = None) -> Any:
        """The QP as a ``qpsolvers.Problem``: ``P = W``, ``q = 0``, ``A = J``, ``b``, bounds.

        ``P`` and ``J`` replace the dense Hessian and Jacobian when given (a cached identity, a
        sparse matrix for a sparse backend: the qpsolvers adapter's per-cycle form).
        """
        import qpsolvers

        hessian = self.P.copy() if P is None else P
        return qpsolvers.Problem(
            hessian,
            np.zeros(self.n),
            None,
            None,
            self.J if J is None else J,
            self.b,
            self.lb,
            self.ub,
        )

    def weighted(self, u: np.ndarray) -> np.ndarray:
        """``W u``."""
        return u if self.W is None else self.W @ u

    def project(self, v: np.ndarray) -> np.ndarray:
        """``P_Ω(v)``: the Euclidean projection onto the box."""
        return np.minimum(np.maximum(v, self.lb), self.ub)

    # -------------------------------------------------------------------------- self-checks
    def objective(self, u: np.ndarray) -> float:
        """``½ uᵀ W u``."""
        return 0.5 * float(u @ self.weighted(u))

    def equality_residual(self, u: np.ndarray) -> float:
        """``‖J u − b‖∞`` [m/s]."""
        return float(np.max(np.abs(self.J @ u - self.b)))

    def box_violation(self, u: np.ndarray) -> float:
        """``max(0, max(lb − u), max(u − ub))`` [rad/s]: 0 inside Ω."""
        return float(max(0.0, np.max(self.lb - u), np.max(u - self.ub)))

    def residuals(self, u: np.ndarray) -> tuple[float, float]:
        """``(equality_residual(u), box_violation(u))`` by one compiled pass (the hot path).

        The same numbers as the two methods (``tests/qp/test_problem.py`` holds them equal);
        NaN in u gives NaN.  Used by every solver's answer check.
        """
        return residuals(self.J, self._checked_u(u), self.b, self.lb, self.ub)

    def residuals_and_scale(self, u: np.ndarray) -> tuple[float, float, float]:
        """:meth:`residuals` and ``‖b‖∞`` [m/s] in the same compiled pass (the answer check)."""
        u = self._checked_u(u)
        return self._residuals(self.J, u, self.b, self.lb, self.ub)  # Python floats

    def _checked_u(self, u: np.ndarray) -> np.ndarray:
        """``u`` as a contiguous float64 vector of length n, for the compiled pass.

        The pass indexes it by n unchecked; another dtype or a strided view would compile it
        anew.
        """
        if not (
            type(u) is np.ndarray
            and u.dtype is FLOAT64
            and u.shape == self.lb.shape
            and u.flags.carray
        ):
            u = as_shaped(u, self.lb.shape, "u")
        return u

    #: :func:`~rr_toolkit.core.compiled.residuals_and_scale`'s kernel, without its wrapper.
    _residuals = LazyKernel("residuals")

    def bound_scale(self) -> float:
        """``max |finite bound|`` [rad/s] (0 if none): the scale of box-violation tolerances."""
        finite = np.concatenate([self.lb[np.isfinite(self.lb)], self.ub[np.isfinite(self.ub)]])
        return float(np.max(np.abs(finite))) if finite.size else 0.0

    def primal_residual(self, u: np.ndarray) -> float:
        """Qpbenchmark's primal residual: ``max(‖Ju − b‖∞, [lb − u]⁺, [u − ub]⁺)``."""
        return max(self.equality_residual(u), self.box_violation(u))

    def stationarity_residual(self, u: np.ndarray, lam: np.ndarray) -> float:
        """Natural-map residual ``‖u − P_Ω(u − (Wu + Jᵀλ))‖∞``.

        Zero iff u solves the box-constrained stationarity condition for this λ (for W = I:
        ``u = P_Ω(−Jᵀλ)``).
        """
        grad = self.weighted(u) + self.J.T @ lam
        return float(np.max(np.abs(u - self.project(u - grad))))

    def kkt_residual(self, u: np.ndarray, lam: np.ndarray) -> float:
        """``max(‖Ju − b‖∞, ‖u − P_Ω(u − (Wu + Jᵀλ))‖∞)``: zero exactly at a KKT point."""
        return max(self.equality_residual(u), self.stationarity_residual(u, lam))

    def box_multiplier(self, u: np.ndarray, lam: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """The box multiplier implied by (u, λ).

        ``z = −(Wu + Jᵀλ)`` kept only with the sign its active bound allows (positive at ub,
        negative at lb, zero for free components).
        """
        z = -(self.weighted(u) + self.J.T @ lam)
        scale = tol * np.maximum(1.0, np.abs(u))
        at_upper = u >= self.ub - scale
        at_lower = u <= self.lb + scale
        return np.where(at_upper, np.maximum(z, 0.0), 0.0) + np.where(
            at_lower & ~at_upper, np.minimum(z, 0.0), 0.0
        )

    def dual_residual(
        self, u: np.ndarray, lam: np.ndarray, z_box: np.ndarray | None = None
    ) -> float:
        """Qpbenchmark's dual residual ``‖Wu + Jᵀλ + z_box‖∞`` (z_box derived if not given)."""
        z = self.box_multiplier(u, lam) if z_box is None else z_box
        return float(np.max(np.abs(self.weighted(u) + self.J.T @ lam + z)))

    def duality_gap(self, u: np.ndarray, lam: np.ndarray, z_box: np.ndarray | None = None) -> float:
        """Qpbenchmark's duality gap ``|uᵀWu + bᵀλ + lbᵀz⁻ + ubᵀz⁺|`` (q = 0 here).

        It vanishes at a KKT point: there ``uᵀWu = −bᵀλ − uᵀz`` and ``uᵀz = lbᵀz⁻ + ubᵀz⁺``.
        """
        z = self.box_multiplier(u, lam) if z_box is None else z_box
        finite_lb = np.isfinite(self.lb)
        finite_ub = np.isfinite(self.ub)
        lb_term = float(self.lb[finite_lb] @ np.minimum(z, 0.0)[finite_lb])
        ub_term = float(self.ub[finite_ub] @ np.maximum(z, 0.0)[finite_ub])
        return abs(float(u @ self.weighted(u)) + float(self.b @ lam) + lb_term + ub_term)

    def __repr__(self) -> str:
        return f"VelocityQP(m={self.m}, n={self.n}, weighted={self.W is not None})"


def velocity_box(
    theta: np.ndarray,
    speed_limits: Limits,
    joint_limits: Limits | None = None,
    alpha: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Ω of (2.10c): ``u_min = max(α(θ_min − θ), θ̇_min)``, ``u_max = min(α(θ_max − θ), θ̇_max)``.

    Without ``joint_limits``/``alpha`` only the speed box is used (the chapter's numerical
    set-up).  Near or past an angle limit the box can become empty (lb > ub); it is then
    collapsed onto the nearest feasible speed, i.e. ``lb = ub = clip(α(limit − θ))``.
    """
    lb = speed_limits.lower.copy()
    ub = speed_limits.upper.copy()
    if joint_limits is not None and alpha is not None:
        if alpha <= 0:
            raise InvalidInputError(f"alpha must be > 0 [1/s], got {alpha}")
        with np.errstate(invalid="ignore"):
            lb = np.maximum(lb, alpha * (joint_limits.lower - theta))
            ub = np.minimum(ub, alpha * (joint_limits.upper - theta))
        empty = lb > ub
        if empty.any():
            mid = np.clip(
                np.where(lb > speed_limits.upper, lb, ub), speed_limits.lower, speed_limits.upper
            )
            lb = np.where(empty, mid, lb)
            ub = np.where(empty, mid, ub)
    return lb, ub


def build_velocity_qp(
    robot: Robot,
    theta: object,
    a_hat: object,
    b0: object,
    speed_limits: Limits | None = None,
    joint_limits: Limits | None = None,
    alpha: float | None = None,
    model: KinematicModel | None = None,
) -> VelocityQP:
    """Form (2.10) from a robot: ``J = J(θ, â)``, ``b = b₀``, Ω from :func:`velocity_box`.

    ``speed_limits`` defaults to the robot's; ``joint_limits`` (with ``alpha``) adds the angle
    terms.  ``model`` lets a controller pass its own estimated :class:`KinematicModel`.
    """
    theta = robot.check_theta(theta)
    a_hat = robot.check_parameters(a_hat)
    b0 = as_vector(b0, robot.m, f"b0 (task velocity, m={robot.m})")
    if model is None:
        model = robot.model(a_hat)
    else:
        model.set_parameters(a_hat)
    J = model.jacobian(theta).copy()
    lb, ub = velocity_box(theta, speed_limits or robot.speed_limits, joint_limits, alpha)
    return VelocityQP(J, b0, lb, ub)
