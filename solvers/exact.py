"""``exact``: the reference optimum u* of (2.10), by exploiting the structure of the QP class.

Problem: ``min ½ uᵀWu  s.t.  J u = b,  lb ≤ u ≤ ub`` with m ≤ 6 rows and n ≤ 7 columns.

**Hot path (W = I, or W diagonal after the change of variables w = W^½ u).**  With the box
pattern ``s ∈ {−1, 0, +1}ⁿ`` (at lb / free / at ub) fixed, the optimum of the equality-
constrained piece is ``u_F = −J_Fᵀλ`` with ``(J_F J_Fᵀ) λ = J_A u_A − b``, an m×m SPD system
solved by Cholesky.  The pattern is then re-read from ``u = P_Ω(−Jᵀλ)`` (the RNN's equilibrium
map of (2.12a)) and the step repeated: this is the semismooth Newton method on the m-dimensional
dual equation ``J P_Ω(−Jᵀλ) = b`` (equivalently a primal-dual active set method on the box).
On the correct pattern it terminates exactly: the next λ reproduces the pattern.  Because
``u = P_Ω(−Jᵀλ)`` holds by construction, stationarity is exact and the KKT residual is
``‖Ju − b‖∞``, which is checked before OPTIMAL is reported.  It starts from the previous call's
pattern (``warm_start=True``), or from "all free" (the minimum-norm solution J⁺b).  For m = 3
(position tasks) the reference kernel is plain Python on floats: for a 3×7 problem that is
cheaper than the dozen NumPy calls per iteration a vectorised version needs.  Setting
``kernel``: ``"compiled"`` (default) runs the same iteration, for any m, as one numba-compiled
call (:func:`rr_toolkit.qp._box_kernels.pdas`, with the infeasibility test's least squares
(:mod:`rr_toolkit.qp.boxqp`) and margin compiled too); ``"numpy"`` runs the readable reference
(``_pdas3`` / ``_pdas_np``, the NumPy least squares and margin).

**Robust path** (singular or ill-conditioned J_F J_Fᵀ, no convergence within ``max_iter``
Newton steps, a full SPD W, or an infeasible problem): :func:`box_least_squares` gives a point
of Ω minimising ‖Ju − b‖; if its residual is not zero the problem is infeasible and
``d = b − J u_ls`` is the certificate (``dᵀb − max_{u∈Ω} dᵀJu = ‖d‖² > 0`` in exact
arithmetic; the margin is recomputed and must be positive).  Otherwise a primal active-set
method (Nocedal & Wright, Alg. 16.3) started from that feasible point finds the optimum, with
dependent rows of J removed first (rank-deficient J).

On an infeasible problem :meth:`ExactSolver.solve` returns status INFEASIBLE with a NaN ``u``
(honest: no solution exists); the controller's fallback policy calls :func:`box_least_squares`
itself.  ``extras`` then hold ``certificate`` (d) and ``certificate_margin``
(``dᵀb − max_{u∈Ω} dᵀJu``, > 0).
"""

from __future__ import annotations

import functools
import math
import time
from types import ModuleType
from typing import Any

import numpy as np

from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.kernels import (
    box_least_squares,
    dual_newton,
    infeasibility_margin,
    infeasibility_margin_arrays,
    infeasibility_margin_compiled,
    primal_active_set,
    regularised_box_least_squares,
    regularised_box_least_squares_reference,
)
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status

__all__ = ["KERNELS", "LEAST_SQUARES_POINT", "ExactSolver"]

#: Implementations of the hot path: numba-compiled, or the NumPy / plain-Python reference.
KERNELS = ("compiled", "numpy")

_PIVOT_RTOL = 1e-12  # smallest Cholesky pivot (relative to its diagonal) the hot path accepts


# ------------------------------------------------------------------------------- hot path
def _pdas3(
    cols: list[list[float]],
    b: list[float],
    lo: list[float],
    hi: list[float],
    s: list[int],
    max_iter: int,
    tol: float,
) -> tuple[list[float], tuple[float, float, float], int, float] | None:
    """Semismooth Newton / primal-dual active set for m = 3 in plain Python floats.

    ``cols`` are the columns of J, ``s`` the starting pattern (mutated in place).  Each
    iteration assembles ``J_F J_Fᵀ`` and ``J_A u_A − b`` for the pattern, solves for λ by
    Cholesky, then reads the new pattern from ``u = P_Ω(−Jᵀλ)`` while accumulating ``Ju − b``.
    Returns ``(u, λ, iterations, ‖Ju − b‖∞)``, or ``None`` (singular piece, no convergence).
    """
    b0, b1, b2 = b
    sqrt = math.sqrt
    for it in range(1, max_iter + 1):
        h00 = h01 = h02 = h11 = h12 = h22 = 0.0
        r0, r1, r2 = -b0, -b1, -b2
        for (c0, c1, c2), si, x_lo, x_hi in zip(cols, s, lo, hi, strict=True):
            if si == 0:
                h00 += c0 * c0
                h01 += c0 * c1
                h02 += c0 * c2
                h11 += c1 * c1
                h12 += c1 * c2
                h22 += c2 * c2
            else:
                x = x_hi if si > 0 else x_lo
                r0 += c0 * x
                r1 += c1 * x
                r2 += c2 * x
        # λ = (J_F J_Fᵀ)⁻¹ (J_A u_A − b) by Cholesky; refuse (near-)singular pieces.
        if h00 <= 0.0:
            return None
        l00 = sqrt(h00)
        l10 = h01 / l00
        l20 = h02 / l00
        d11 = h11 - l10 * l10
        if d11 <= _PIVOT_RTOL * h11:
            return None
        l11 = sqrt(d11)
        l21 = (h12 - l20 * l10) / l11
        d22 = h22 - l20 * l20 - l21 * l21
        if d22 <= _PIVOT_RTOL * h22:
            return None
        y0 = r0 / l00
        y1 = (r1 - l10 * y0) / l11
        a2 = (r2 - l20 * y0 - l21 * y1) / d22
        a1 = (y1 - l21 * a2) / l11
        a0 = (y0 - l10 * a1 - l20 * a2) / l00
        # u = P_Ω(−Jᵀλ), its pattern and J u − b in one pass.
        new = []
        u = []
        e0, e1, e2 = -b0, -b1, -b2
        for (c0, c1, c2), x_lo, x_hi in zip(cols, lo, hi, strict=True):
            v = -(c0 * a0 + c1 * a1 + c2 * a2)
            if v >= x_hi:
                v = x_hi
                new.append(1)
            elif v <= x_lo:
                v = x_lo
                new.append(-1)
            else:
                new.append(0)
            e0 += c0 * v
            e1 += c1 * v
            e2 += c2 * v
            u.append(v)
        if new == s:
            res = max(abs(e0), abs(e1), abs(e2))
            if res <= tol:
                return u, (a0, a1, a2), it, res
            return None
        s[:] = new
    return None


def _pdas_np(
    J: np.ndarray,
    b: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    s: np.ndarray,
    max_iter: int,
    tol: float,
) -> tuple[np.ndarray, np.ndarray, int, float] | None:
    """The same iteration as :func:`_pdas3` for any m, vectorised with NumPy."""
    m = J.shape[0]
    for it in range(1, max_iter + 1):
        free = s == 0
        JF = J[:, free]
        H = JF @ JF.T
        uA = np.where(s > 0, ub, np.where(s < 0, lb, 0.0))
        rhs = J @ uA - b
        try:
            L = np.linalg.cholesky(H)
        except np.linalg.LinAlgError:
            return None
        if np.min(np.diag(L) ** 2 / np.maximum(np.diag(H), 1e-300)) <= _PIVOT_RTOL or (
            JF.shape[1] < m
        ):
            return None
        lam = np.linalg.solve(L.T, np.linalg.solve(L, rhs))
        v = -(J.T @ lam)
        ns = np.where(v >= ub, 1, np.where(v <= lb, -1, 0))
        if np.array_equal(ns, s):
            u = np.minimum(np.maximum(v, lb), ub)
            res = float(np.max(np.abs(J @ u - b)))
            if res <= tol:
                return u, lam, it, res
            return None
        s[:] = ns
    return None


@functools.cache
def _compiled_kernels() -> ModuleType:
    """:mod:`rr_toolkit.qp._box_kernels`, imported on first use (it imports numba)."""
    from rr_toolkit.qp import _box_kernels

    return _box_kernels


# -------------------------------------------------------------------------------- solver
#: ``extras`` key of an INFEASIBLE result holding the regularised box least-squares point the
#: certificate was read from (W = I only): the controller's default fallback reuses it instead
#: of solving again (:data:`rr_toolkit.loop.controller.FALLBACK_POINT` names the same key).
LEAST_SQUARES_POINT = "least_squares_u"


class ExactSolver(BaseSolver):
    """Reference optimum of (2.10) (see the module docstring for the method).

    Settings:
        warm_start: start from the previous call's box pattern (same m, n) [default True].
            After an infeasible call the next one tries the cheap infeasibility test first
            (a control loop meets infeasible QPs in runs: the start of a regulation).
        tol: acceptance threshold on ‖Ju − b‖∞ for the Newton hot path [default 1e-12, > 0];
            the reported KKT residual is always ≤ 1e-10 when the status is OPTIMAL.
        max_iter: Newton steps on the hot path before the robust path takes over [>= 1].
        kernel: ``"compiled"`` (numba, default) or ``"numpy"`` (the reference); the same
            iteration, the same statuses and answers (tests/core/test_compiled.py).

    ``backend_time_s`` is the numerical kernel: everything but building the result.
    """

    name = "exact"
    description = "structured exact solver: dual semismooth Newton on the box, KKT-verified"
    defaults = {"warm_start": True, "tol": 1e-12, "max_iter": 20, "kernel": "compiled"}
    check_tolerance = 1e-9

    def validate(self) -> None:
        """``tol`` in (0, 1e-6], ``max_iter`` >= 1, ``kernel`` one of :data:`KERNELS`."""
        tol, max_iter = self.settings["tol"], self.settings["max_iter"]
        if not 0.0 < tol <= 1e-6:
            raise InvalidInputError(
                f"setting 'tol' of solver 'exact' must be in (0, 1e-6] (its answers are exact to "
                f"round-off; a looser tol would accept non-optimal points), got {tol!r}"
            )
        if max_iter < 1:
            raise InvalidInputError(
                f"setting 'max_iter' of solver 'exact' must be >= 1, got {max_iter}"
            )
        if self.settings["kernel"] not in KERNELS:
            raise UnknownNameError("kernel", self.settings["kernel"], KERNELS)
        self._compiled = self.settings["kernel"] == "compiled"
        self._max_iter, self._tol = int(max_iter), float(tol)
        self._pdas: Any = None  # the compiled kernel, loaded on first use

    def reset(self) -> None:
        """Forget the previous call's box pattern."""
        self._pattern: list[int] | np.ndarray | None = None
        self._shape: tuple[int, int] = (0, 0)
        self._last_infeasible = False
        self._work: tuple[np.ndarray, np.ndarray] = (np.empty((0, 0)), np.empty(0))

    def __init__(self, **settings: Any) -> None:
        super().__init__(**settings)
        self.reset()

    def _start_pattern(
        self, qp: VelocityQP, warm_start: SolveResult | None
    ) -> list[int] | np.ndarray:
        m, n = qp.m, qp.n
        if warm_start is not None and warm_start.u.shape == (n,):
            u = warm_start.u
            if np.all(np.isfinite(u)):
                return [
                    1 if x >= h else (-1 if x <= lo else 0)
                    for x, lo, h in zip(u.tolist(), qp.lb.tolist(), qp.ub.tolist(), strict=True)
                ]
        if self.settings["warm_start"] and self._pattern is not None and self._shape == (m, n):
            # the compiled Newton updates it in place; every path that fails afterwards stores
            # its own pattern (or None), so no copy is needed there
            return self._pattern if self._compiled else list(self._pattern)
        return [0] * n

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        """Solve ``qp`` exactly; INFEASIBLE (NaN u, certificate in extras) if it has none."""
        start = time.perf_counter()
        result = self._kernel(qp, warm_start)
        self._backend_s = time.perf_counter() - start
        self._last_infeasible = result.status is Status.INFEASIBLE
        return result

    def _kernel(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        m, n = qp.m, qp.n
        J, lb, ub, W = qp.J, qp.lb, qp.ub, qp.W
        sqrt_w = None
        if W is not None:
            if np.count_nonzero(W - np.diag(np.diagonal(W))):
                return self._robust(qp)
            sqrt_w = np.sqrt(np.diagonal(W))  # w = W^½ u: J → J W^-½, box scaled
            J, lb, ub = J / sqrt_w, lb * sqrt_w, ub * sqrt_w
        if self._last_infeasible and self.settings["warm_start"] and warm_start is None:
            quick = self._quick_certificate(qp, J, lb, ub)
            if quick is not None:
                return quick
        s = self._start_pattern(qp, warm_start)
        found: tuple[Any, Any, int, float] | None
        if self._compiled:  # the hot path: fresh float arrays u, λ from the kernel
            if not isinstance(s, np.ndarray):
                s = np.array(s, dtype=np.int64)
            found = self._newton_compiled(J, qp.b, lb, ub, s)
        else:
            found, s = self._newton_reference(J, qp.b, lb, ub, s)
        if found is not None:
            u, lam, iterations, res = found
            if sqrt_w is not None:
                u /= sqrt_w
            self._pattern, self._shape = s, (m, n)
            return SolveResult(
                u,
                lam,
                Status.OPTIMAL,
                iterations,
                extras={"path": "newton", "equality_residual": res},
            )
        quick = self._quick_certificate(qp, J, lb, ub)
        if quick is not None:
            return quick
        return self._globalised(qp, J, lb, ub, sqrt_w)

    def _newton_compiled(
        self, J: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray, s: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, int, float] | None:
        """:func:`rr_toolkit.qp._box_kernels.pdas` on work buffers kept per shape (s in place)."""
        m, n = J.shape
        H, r = self._work
        if r.size != m:
            H, r = self._work = np.empty((m, m)), np.empty(m)
        u, lam = np.empty(n), np.empty(m)
        pdas = self._pdas
        if pdas is None:
            pdas = self._pdas = _compiled_kernels().pdas
        iterations, res = pdas(J, b, lb, ub, s, self._max_iter, self._tol, H, r, u, lam)
        return (u, lam, iterations, res) if iterations > 0 else None

    def _newton_reference(
        self, J: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray, s: Any
    ) -> tuple[tuple[np.ndarray, np.ndarray, int, float] | None, list[int]]:
        """The NumPy (or, for m = 3, plain Python) Newton; ``(found, pattern)``."""
        max_iter, tol = self._max_iter, self._tol
        found: tuple[Any, Any, int, float] | None
        if J.shape[0] == 3:
            s = list(s)
            found = _pdas3(J.T.tolist(), b.tolist(), lb.tolist(), ub.tolist(), s, max_iter, tol)
        else:
            s_arr = np.array(s)
            found = _pdas_np(J, b, lb, ub, s_arr, max_iter, tol)
            s = s_arr.tolist()
        if found is None:
            return None, s
        u, lam, iterations, res = found
        return (np.asarray(u, dtype=float), np.asarray(lam, dtype=float), iterations, res), s

    def _quick_certificate(
        self, qp: VelocityQP, J: np.ndarray, lb: np.ndarray, ub: np.ndarray
    ) -> SolveResult | None:
        """INFEASIBLE at once, with a checked proof, when one cheap least-squares solve shows it.

        If the regularised box least-squares point leaves a residual ``d = b − J u_ls`` whose
        margin ``dᵀb − max_{u∈Ω} dᵀJu`` is positive, no u ∈ Ω solves ``Ju = b`` (the margin is
        recomputed here and does not depend on how u_ls was found); ``None`` to go on otherwise.
        For W = I the point itself is kept in ``extras[LEAST_SQUARES_POINT]``.
        """
        if not (np.isfinite(lb).all() and np.isfinite(ub).all()):
            return None
        if self._compiled:  # rr_toolkit.qp.boxqp's compiled active set
            u_ls = regularised_box_least_squares(J, qp.b, lb, ub)
        else:
            u_ls = regularised_box_least_squares_reference(J, qp.b, lb, ub)
        if u_ls is None:
            return None
        d = qp.b - J @ u_ls
        if float(np.max(np.abs(d))) <= 1e-9 * (1.0 + float(np.max(np.abs(qp.b)))):
            return None
        if self._compiled:
            margin = infeasibility_margin_compiled(J, qp.b, lb, ub, d)
        else:
            margin = infeasibility_margin_arrays(J, qp.b, lb, ub, d)
        if not margin > 0.0:
            return None
        self._pattern = None
        extras: dict[str, Any] = {"certificate": d, "certificate_margin": margin, "path": "ls"}
        if qp.W is None:
            extras[LEAST_SQUARES_POINT] = u_ls
        return SolveResult.failed(qp.n, Status.INFEASIBLE, **extras)

    def _globalised(
        self,
        qp: VelocityQP,
        J: np.ndarray,
        lb: np.ndarray,
        ub: np.ndarray,
        sqrt_w: np.ndarray | None,
    ) -> SolveResult:
        """Damped Newton on the dual (W = I or diagonal) when the plain iteration failed."""
        m, n, b = qp.m, qp.n, qp.b
        lam, outcome, iterations = dual_newton(
            J, b, lb, ub, np.zeros(m), 0.0, max_iter=60, tol=self.settings["tol"]
        )
        if outcome == "infeasible":
            d = -lam / np.linalg.norm(lam)
            result = SolveResult.failed(
                n,
                Status.INFEASIBLE,
                certificate=d,
                certificate_margin=infeasibility_margin(qp, d),
                path="dual-newton",
            )
            result.iterations = iterations
            self._pattern = None
            return result
        if outcome == "converged":
            w = np.minimum(np.maximum(-(J.T @ lam), lb), ub)
            u = w if sqrt_w is None else w / sqrt_w
            kkt = qp.kkt_residual(u, lam)
            if kkt <= 1e-10:
                self._pattern = np.where(w >= ub, 1, np.where(w <= lb, -1, 0)).tolist()
                self._shape = (m, n)
                return SolveResult(
                    u,
                    lam,
                    Status.OPTIMAL,
                    iterations,
                    extras={"path": "dual-newton", "kkt_residual": kkt},
                )
        return self._robust(qp)

    def _robust(self, qp: VelocityQP) -> SolveResult:
        m, n = qp.m, qp.n
        J, b, lb, ub = qp.J, qp.b, qp.lb, qp.ub
        u_ls = box_least_squares(qp)
        d = b - J @ u_ls
        scale = 1.0 + float(np.max(np.abs(b)))
        if float(np.max(np.abs(d))) > 1e-9 * scale:
            margin = infeasibility_margin(qp, d)
            self._pattern = None
            if margin > 0.0:
                return SolveResult.failed(
                    n, Status.INFEASIBLE, certificate=d, certificate_margin=margin, path="robust"
                )
            # neither solved nor proven infeasible: say so
            return SolveResult.failed(n, Status.ERROR, path="robust", ls_residual=d)
        u, lam, iterations, converged = primal_active_set(qp.W, J, b, lb, ub, u_ls)
        kkt = qp.kkt_residual(u, lam)
        status = Status.OPTIMAL if converged and kkt <= 1e-10 else Status.INACCURATE
        span = np.maximum(1.0, np.abs(u))
        self._pattern = np.where(
            u >= ub - 1e-12 * span, 1, np.where(u <= lb + 1e-12 * span, -1, 0)
        ).tolist()
        self._shape = (m, n)
        return SolveResult(
            u, lam, status, iterations, extras={"path": "robust", "kkt_residual": kkt}
        )
