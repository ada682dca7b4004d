"""Damped least squares, the chapter's second baseline: ``u = P_Ω(Jᵀ(JJᵀ + μ²I)⁻¹ b)``.

The damping μ trades the equality ``J u = b`` for a bounded ``‖u‖`` near singularities; then u
is clipped to Ω.  With μ > 0 the answer is never exactly the optimum of (2.10) (``J u ≠ b``
unless b = 0), so it is reported INACCURATE — or INFEASIBLE when a certificate proves that no
u ∈ Ω reaches b (see :func:`.jmpi.baseline_result`).

**Cost.**  ``(JJᵀ + μ²I) v = b`` is an m×m system solved by Cholesky and one refinement step in
one compiled call (:func:`.jmpi.answer`); only where its pivots are not trusted (μ = 0 and
J near rank loss) does ``numpy.linalg.solve`` run, as before.
"""

from __future__ import annotations

import time

import numpy as np

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status

from .jmpi import EXACT_TOL, answer, result_of

__all__ = ["DLSSolver"]


class DLSSolver(BaseSolver):
    """DLS: ``u = clip(Jᵀ(JJᵀ + μ²I)⁻¹ b, lb, ub)``.

    Settings:
        damping: μ ≥ 0 [m/rad] (the units of J), default 0.05 — a common choice for arms of
            about 1 m reach, where σ_min(J) below ~0.05 m/rad is "near singular".  μ = 0 is the
            undamped right pseudo-inverse (JMPI when J has full row rank; then it can be
            reported optimal, and a singular JJᵀ gives status error).

    The m×m system by :func:`.jmpi.answer` (``numpy.linalg.solve`` where its Cholesky
    pivots are too small, possible only with μ = 0).  No multiplier, no iterations;
    ``backend_time_s`` is the linear solve (its kernel).
    W is ignored.  It always answers (``always_answers``), like JMPI.
    """

    name = "dls"
    description = "damped least squares Jᵀ(JJᵀ+μ²I)⁻¹b, then clipped to Ω"
    requires = ()
    install = "(numpy only)"
    defaults = {"damping": 0.05}
    check_tolerance = EXACT_TOL
    always_answers = True

    def validate(self) -> None:
        """``damping`` >= 0 [m/rad]."""
        mu = self.settings["damping"]
        if mu < 0:
            raise InvalidInputError(f"dls damping must be >= 0 [m/rad], got {mu}")
        self._mu2 = float(mu) ** 2

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        """``clip(Jᵀ(JJᵀ + μ²I)⁻¹ b)``; ``warm_start`` is ignored (nothing to seed)."""
        t0 = time.perf_counter()
        u_raw, u, d = np.empty(qp.n), np.empty(qp.n), np.empty(qp.m)
        exact = self._mu2 == 0.0
        checks = answer(qp, self._mu2, exact, u_raw, u, d)
        if not checks[0]:  # only possible with damping ≈ 0 (J near rank loss)
            gram = qp.J @ qp.J.T + self._mu2 * np.eye(qp.m)
            try:
                u_raw = qp.J.T @ np.linalg.solve(gram, qp.b)
            except np.linalg.LinAlgError as exc:
                self._backend_s = time.perf_counter() - t0
                return SolveResult.failed(qp.n, Status.ERROR, reason=f"JJᵀ is singular: {exc}")
            checks = answer(qp, self._mu2, exact, u_raw, u, d, solve=False)
        self._backend_s = time.perf_counter() - t0
        return result_of(checks, u, d, {"damping": self.settings["damping"]})
