"""The chapter's JMPI baseline: ``u = P_Ω(J⁺ b)`` — pseudo-inverse, then clipped to Ω.

It ignores the box while solving, so it is the optimum of (2.10) only when the minimum-norm
solution ``J⁺b`` already lies in Ω (and ``J J⁺ b = b``, i.e. b is reachable at all).  The status
says exactly that, and :func:`baseline_result` (shared with :mod:`.dls`) reports what clipping
did.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from rr_toolkit.kernels import infeasibility_certificate
from rr_toolkit.problem import VelocityQP
from rr_toolkit.result import SolveResult, Status
from rr_toolkit.solver import BaseSolver

__all__ = ["EXACT_TOL", "JMPISolver", "baseline_result"]

#: Equality residual ‖J u − b‖∞ [m/s] below which an unclipped baseline answer counts as exact.
EXACT_TOL = 1e-9


def baseline_result(
    qp: VelocityQP, u_raw: np.ndarray, can_be_exact: bool, **extras: Any
) -> SolveResult:
    """Clip a box-ignoring answer ``u_raw = Jᵀv`` to Ω and give it an honest status.

    OPTIMAL only when the answer is the optimum of (2.10): ``can_be_exact`` (the method is the
    minimum-norm solution, W = I), nothing was clipped and ``‖J u − b‖∞ ≤ EXACT_TOL``
    (then u is the minimum-norm solution of J u = b and lies in Ω).  INFEASIBLE only when
    :func:`~rr_toolkit.kernels.infeasibility_certificate` finds a proof (tried along
    ``b − J u_raw``, ``b − J u`` and ``b``).  INACCURATE otherwise.  In every case ``u`` is the
    clipped answer (finite): a baseline always has a command, which the controller applies as
    published unless told to put the baseline behind the fallback policy.  ``lam`` is
    ``None``: these methods have no multiplier.
    """
    u = qp.project(u_raw)
    outside = (u_raw < qp.lb) | (u_raw > qp.ub)
    residual = qp.equality_residual(u)
    if can_be_exact and qp.W is None and not outside.any() and residual <= EXACT_TOL:
        status = Status.OPTIMAL
        certificate = None
    else:
        certificate = infeasibility_certificate(
            qp, [qp.b - qp.J @ u_raw, qp.b - qp.J @ u, qp.b.copy()]
        )
        status = Status.INFEASIBLE if certificate is not None else Status.INACCURATE
    return SolveResult(
        u=u,
        lam=None,
        status=status,
        iterations=0,
        extras={
            "clipped": int(outside.sum()),
            "clip_amount": float(np.max(np.abs(u - u_raw))),
            "equality_residual": residual,
            "raw_equality_residual": qp.equality_residual(u_raw),
            "infeasibility_certificate": certificate,
            **extras,
        },
    )


class JMPISolver(BaseSolver):
    """JMPI: ``u = clip(J⁺ b, lb, ub)`` (``numpy.linalg.pinv``, its default cut-off).

    No settings, no multiplier, no iterations.  ``backend_time_s`` is the pseudo-inverse and
    the clipping (its kernel); the status checks (see :func:`baseline_result`) are the rest of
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
        u_raw = np.linalg.pinv(qp.J) @ qp.b
        self._backend_s = time.perf_counter() - t0
        return baseline_result(qp, u_raw, can_be_exact=True)
