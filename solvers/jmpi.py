"""The chapter's JMPI baseline: ``u = P_Ω(J⁺ b)`` — pseudo-inverse, then clipped to Ω.

It ignores the box while solving, so it is the optimum of (2.10) only when the minimum-norm
solution ``J⁺b`` already lies in Ω (and ``J J⁺ b = b``, i.e. b is reachable at all).  The status
says exactly that, and :func:`baseline_result` (shared with :mod:`.dls`) reports what clipping
did.

**Cost.**  With full row rank, ``J⁺b = Jᵀ(JJᵀ)⁻¹b``: an m×m Cholesky factorisation (m = 3 or 6)
and one step of iterative refinement (its residual ``b − J(Jᵀv)`` taken through J, which
removes the error that squaring the condition number adds), with the clipping, both residuals
and the status checks in one compiled call (:func:`answer`).  Where the factorisation is not
trusted — a pivot below ``_baseline_kernels.PIVOT_RTOL`` (1e-10) times the largest diagonal of
JJᵀ, i.e. J near rank loss — ``u_raw`` is ``numpy.linalg.pinv(J) @ b`` with pinv's default
cut-off (``rcond = 1e-15``), as before.  The infeasibility certificate is only sought when the
answer is not optimal, one candidate direction at a time, stopping at the first proof.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status

__all__ = ["EXACT_TOL", "Checks", "JMPISolver", "answer", "baseline_result", "result_of"]

#: Equality residual ‖J u − b‖∞ [m/s] below which an unclipped baseline answer counts as exact.
EXACT_TOL = 1e-9

#: The compiled kernels' module (:mod:`._baseline_kernels`), imported on the first solve.
_KERNELS: Any = None

#: ``(solved, clipped, clip amount, ‖Ju − b‖∞, ‖Ju_raw − b‖∞, proof)``: see :func:`answer`.
Checks = tuple[bool, int, float, float, float, int]


def answer(
    qp: VelocityQP,
    mu2: float,
    can_be_exact: bool,
    u_raw: np.ndarray,
    u: np.ndarray,
    d: np.ndarray,
    solve: bool = True,
) -> Checks:
    """:func:`._baseline_kernels.baseline` on ``qp``'s arrays: the whole answer in one call.

    ``solve``: ``u_raw = Jᵀ(JJᵀ + μ²I)⁻¹b`` first (``solved`` False, nothing else done, if the
    m×m factorisation is refused); otherwise ``u_raw`` is given.  Then ``u = P_Ω(u_raw)`` in
    place, the residuals, and ``proof``: −2 when optimal (``can_be_exact`` and W = I, nothing
    clipped, ``‖Ju − b‖∞ ≤ EXACT_TOL``), else the index of the certificate left in ``d``
    (0: ``b − J u_raw``, 1: ``b − J u``, 2: ``b``, normalised), or −1 if none proves
    infeasibility.
    """
    global _KERNELS
    if _KERNELS is None:
        from . import _baseline_kernels  # lazy: numba is imported on first use

        _KERNELS = _baseline_kernels
    tol = EXACT_TOL if can_be_exact and qp.W is None else -1.0
    out: Checks = _KERNELS.baseline(qp.J, qp.b, qp.lb, qp.ub, mu2, solve, tol, u_raw, u, d)
    return out


def result_of(checks: Checks, u: np.ndarray, d: np.ndarray, extras: dict[str, Any]) -> SolveResult:
    """The :class:`SolveResult` of :func:`answer`'s ``checks`` (see :func:`baseline_result`)."""
    _, clipped, amount, residual, raw_residual, proof = checks
    if proof == -2:
        status = Status.OPTIMAL
    else:
        status = Status.INFEASIBLE if proof >= 0 else Status.INACCURATE
    return SolveResult(
        u=u,
        lam=None,
        status=status,
        iterations=0,
        extras={
            "clipped": clipped,
            "clip_amount": amount,
            "equality_residual": residual,
            "raw_equality_residual": raw_residual,
            "infeasibility_certificate": d if proof >= 0 else None,
            **extras,
        },
    )


def baseline_result(
    qp: VelocityQP, u_raw: np.ndarray, can_be_exact: bool, **extras: Any
) -> SolveResult:
    """Clip a box-ignoring answer ``u_raw = Jᵀv`` to Ω and give it an honest status.

    OPTIMAL only when the answer is the optimum of (2.10): ``can_be_exact`` (the method is the
    minimum-norm solution, W = I), nothing was clipped and ``‖J u − b‖∞ ≤ EXACT_TOL``
    (then u is the minimum-norm solution of J u = b and lies in Ω).  INFEASIBLE only when a
    certificate proves it (tried along ``b − J u_raw``, ``b − J u`` and ``b``, as
    :func:`rr_toolkit.qp.kernels.infeasibility_certificate` tries them; sought only when not
    optimal).  INACCURATE otherwise.  In every case ``u`` is the clipped answer (finite): a
    baseline always has a command, which the controller applies as published unless told to
    put the baseline behind the fallback policy.  ``lam`` is ``None``: these methods have no
    multiplier.  (The solvers get the same result from one :func:`answer` call.)
    """
    u, d = np.empty(qp.n), np.empty(qp.m)
    checks = answer(qp, 0.0, can_be_exact, np.asarray(u_raw, dtype=float), u, d, solve=False)
    return result_of(checks, u, d, extras)


class JMPISolver(BaseSolver):
    """JMPI: ``u = clip(J⁺ b, lb, ub)``.

    ``J⁺b`` by :func:`answer` (μ = 0) when JJᵀ factorises safely, else
    ``numpy.linalg.pinv(J) @ b`` (its default cut-off, ``rcond = 1e-15``); the two agree to
    round-off where both apply (``tests/solvers/test_baseline_kernels.py``).  No settings, no
    multiplier, no iterations.  ``backend_time_s`` is the compiled call (the solve, the
    clipping and the status checks: one kernel); building the result is the rest of
    ``solve_time_s``.  ``W`` is ignored (the chapter's JMPI is the plain pseudo-inverse), so a
    weighted QP is never reported optimal.  It always answers (``always_answers``).
    """

    name = "jmpi"
    description = "JMPI baseline: pseudo-inverse J⁺b, then clipped to Ω"
    requires = ()
    install = "(numpy only)"
    check_tolerance = EXACT_TOL
    always_answers = True

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        """``clip(J⁺ b)``; ``warm_start`` is ignored (nothing to seed)."""
        t0 = time.perf_counter()
        u_raw, u, d = np.empty(qp.n), np.empty(qp.n), np.empty(qp.m)
        checks = answer(qp, 0.0, True, u_raw, u, d)
        if not checks[0]:  # J near rank loss: the SVD's cut-off
            u_raw = np.linalg.pinv(qp.J) @ qp.b
            checks = answer(qp, 0.0, True, u_raw, u, d, solve=False)
        self._backend_s = time.perf_counter() - t0
        return result_of(checks, u, d, {})
