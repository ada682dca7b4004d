"""quadprog (Goldfarb–Idnani) through ``quadprog.solve_qp``: no persistent state exists.

quadprog solves ``min ½ xᵀGx − aᵀx  s.t.  Cᵀx ≥ b`` with the first ``meq`` rows equalities, so
(2.10) is ``G = W``, ``a = 0``, ``C = [Jᵀ, −I, I]``, ``b = [b; −ub; lb]``, ``meq = m``.  The
library keeps nothing between calls (no warm start exists); the adapter keeps one ``C`` and one
``b`` buffer per size, whose identity blocks never change, and writes J and the bounds into them.

Multipliers: quadprog's ``lagrangian`` is ≥ 0 on the inequalities and satisfies
``G x − a = C lagrangian``; hence ``lam = −lagrangian[:m]`` and
``z_box = lagrangian[m:m+n] − lagrangian[m+n:]`` (positive at an upper bound), the convention of
:mod:`rr_toolkit.qp.problem`.  An infinite bound gives a constraint quadprog never activates.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from rr_toolkit.qp.contract import BackendFailure
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status

from ._backend import RawCall
from ._direct import DirectSolver, columns_and_rhs, result_of, split_multipliers, writable

__all__ = ["QuadprogSolver", "raw_calls"]

#: quadprog's ValueError text for a QP without solution (anything else it raises is an error).
_INCONSISTENT = "constraints are inconsistent"


class _Slot:
    """Reused quadprog inputs of one (m, n): ``C = [Jᵀ, −I, I]`` and ``b = [b; −ub; lb]``."""

    __slots__ = ("C", "C_J", "rhs", "zeros", "eye")

    def __init__(self, m: int, n: int) -> None:
        self.C = np.hstack([np.zeros((n, m)), -np.eye(n), np.eye(n)])
        self.C_J = self.C[:, :m]
        self.rhs = np.empty(m + 2 * n)
        self.zeros = np.zeros(n)
        self.eye = np.eye(n)


class QuadprogSolver(DirectSolver):
    """quadprog's dual active-set method (Goldfarb–Idnani); stateless, no settings.

    quadprog has no tolerance, iteration or time setting and no warm start; a ``warm_start``
    result passed to :meth:`solve` is ignored.  Acceptance of an OPTIMAL answer: 1e-8 (round-off
    of an exact KKT solve, absolute).

    Timing: ``backend_time_s`` is the ``quadprog.solve_qp`` call.  Status: an answer →
    optimal; quadprog's "constraints are inconsistent" → infeasible; any other exception
    (e.g. a non-positive-definite W) → error.
    """

    name = "quadprog"
    description = "quadprog (Goldfarb-Idnani dual active set), stateless"
    requires = ("quadprog",)
    install = "pip install quadprog"
    trusted_results = True  # results built well formed here (BaseSolver.solve)
    defaults: ClassVar[dict[str, Any]] = {}
    passthrough = False
    check_tolerance = 1e-8

    def validate(self) -> None:
        """Import the backend once."""
        import quadprog

        super().validate()
        self._solve_qp = quadprog.solve_qp

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        """One ``quadprog.solve_qp`` call on the reused buffers of this size."""
        del warm_start  # quadprog has no warm start
        m, n = qp.m, qp.n
        slot = self.buffer_slot(qp, _Slot)
        rhs = slot.rhs
        columns_and_rhs(qp, slot.C_J, rhs, -1.0)  # C = [Jᵀ, −I, I], rhs = [b; −ub; lb]
        G = slot.eye if qp.W is None else writable(qp.W)
        try:
            x, _, _, iterations, lagrangian, _ = self.backend_call(
                self._solve_qp, G, slot.zeros, slot.C, rhs, m
            )
        except BackendFailure as exc:
            if _INCONSISTENT not in str(exc):
                raise
            return SolveResult.failed(n, Status.INFEASIBLE, raw_status=str(exc))
        lam, box = split_multipliers(lagrangian, m, n, -1.0)
        return result_of(x, lam, Status.OPTIMAL, int(iterations[0]), box, "solved")


def raw_calls(qps: Sequence[VelocityQP]) -> list[RawCall]:
    """The adapter's raw backend call(s), timed beside it by ``studies/bench_cycle.py``.

    ``quadprog.solve_qp`` on prepared G, a, C and the right-hand side, on inputs already in the
    library's format (prepared before timing), reading the answer the adapter reads;
    ``raw+conv`` (where listed) adds the conversion a direct user would write inside the loop.
    Returns ``[(label, call(i))]``, ``call(i)`` solving ``qps[i]``.
    """
    import quadprog

    n, m = qps[0].n, qps[0].m
    G, a, eye = np.eye(n), np.zeros(n), np.eye(n)
    C = [np.hstack([qp.J.T, -eye, eye]) for qp in qps]
    rhs = [np.concatenate([qp.b, -qp.ub, qp.lb]) for qp in qps]

    def native(i: int) -> Any:
        x, _, _, _, lagrangian, _ = quadprog.solve_qp(G, a, C[i], rhs[i], m)
        return x, lagrangian

    def converted(i: int) -> Any:
        qp = qps[i]
        C_i = np.hstack([qp.J.T, -eye, eye])
        x, _, _, _, lagrangian, _ = quadprog.solve_qp(
            G, a, C_i, np.concatenate([qp.b, -qp.ub, qp.lb]), m
        )
        return x, lagrangian

    return [("quadprog.solve_qp", native), ("raw+conv", converted)]
