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

from rr_toolkit.problem import VelocityQP
from rr_toolkit.result import SolveResult, Status
from rr_toolkit.solver import BaseSolver

__all__ = ["EXACT_TOL", "JMPISolver", "baseline_result", "infeasibility_certificate"]

#: Equality residual ‖J u − b‖∞ [m/s] below which an unclipped baseline answer counts as exact.
EXACT_TOL = 1e-9


def _support(qp: VelocityQP, d: np.ndarray) -> float:
    """``h(d) = max_{u∈Ω} dᵀJu = Σ max(cᵢ lbᵢ, cᵢ ubᵢ)`` with ``c = Jᵀd`` (inf if unbounded)."""
    c = qp.J.T @ d
    with np.errstate(invalid="ignore"):
        terms = np.where(c > 0, c * qp.ub, np.where(c < 0, c * qp.lb, 0.0))
    return float(np.sum(terms))


def infeasibility_certificate(qp: VelocityQP, candidates: list[np.ndarray]) -> np.ndarray | None:
    """A direction d proving ``J u = b`` has no solution in Ω, or ``None``.

    d proves it when ``dᵀb > h(d)`` (the support function of the box image J Ω), with a margin
    of ``1e-9 · max(1, |dᵀb|)``.  Each candidate is normalised and checked; nothing is assumed.
    """
    for d in candidates:
        norm = float(np.linalg.norm(d))
        if not np.isfinite(norm) or norm == 0.0:
            continue
        d = d / norm
        reach = float(d @ qp.b)
        if reach - _support(qp, d) > 1e-9 * max(1.0, abs(reach)):
            return d
    return None


def baseline_result(
    qp: VelocityQP,
    u_raw: np.ndarray,
    solve_time_s: float,
    can_be_exact: bool,
    **extras: Any,
) -> SolveResult:
    """Clip a box-ignoring answer ``u_raw = Jᵀv`` to Ω and give it an honest status.

    OPTIMAL only when the answer is the optimum of (2.10): ``can_be_exact`` (the method is the
    minimum-norm solution, W = I), nothing was clipped and ``‖J u − b‖∞ ≤ EXACT_TOL``
    (then u is the minimum-norm solution of J u = b and lies in Ω).  INFEASIBLE only when
    :func:`infeasibility_certificate` finds a proof (tried along ``b − J u_raw``, ``b − J u``
    and ``b``).  INACCURATE otherwise.  ``lam`` is ``None``: these methods have no multiplier.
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
        solve_time_s=solve_time_s,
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

    No settings, no multiplier, no iterations.  ``solve_time_s`` covers the pseudo-inverse and
    the clipping; the status checks (see :func:`baseline_result`) are outside it.  ``W`` is
    ignored (the chapter's JMPI is the plain pseudo-inverse), so a weighted QP is never reported
    optimal.
    """

    name = "jmpi"
    description = "JMPI baseline: pseudo-inverse J⁺b, then clipped to Ω"
    requires = ()
    install = "(numpy only)"

    def solve(self, qp: VelocityQP, warm_start: SolveResult | None = None) -> SolveResult:
        """``clip(J⁺ b)``; ``warm_start`` is ignored (nothing to seed)."""
        t0 = time.perf_counter()
        u_raw = np.linalg.pinv(qp.J) @ qp.b
        solve_time_s = time.perf_counter() - t0
        return baseline_result(qp, u_raw, solve_time_s, can_be_exact=True)
