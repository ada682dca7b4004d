"""Clarabel through its own API: one ``DefaultSolver`` per size, its data updated in place.

Clarabel's form is ``min ½ xᵀPx + qᵀx  s.t.  A x + s = b,  s ∈ K``; (2.10) is
``A = [J; I; −I]``, ``b = [b; ub; −lb]``, ``K = {0}ᵐ × ℝ₊ⁿ × ℝ₊ⁿ`` (finite bounds only: a row
per finite bound).  Clarabel allows data updates when its presolve is off and structural zeros
are kept (``presolve_enable = False``, ``input_sparse_dropzeros = False``, set here): the solver
object of a size is built once and every later call is ``update(A=values, b=rhs)`` then
``solve()`` — no new solver object per call.  ``A`` keeps all m·n entries of J in its pattern,
exact zeros included.  Clarabel (an interior-point method) takes no starting point: the update
saves the set-up (equilibration structure, symbolic factorisation), not iterations.

Multipliers: Clarabel's stationarity is ``P x + q + Aᵀz = 0``, so ``lam = z[:m]`` and
``z_box = z_upper − z_lower`` (positive at an upper bound), the convention of
:mod:`rr_toolkit.qp.problem`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status

from ._backend import RawCall, StatusNames, StatusTable, settings_of
from ._direct import (
    DirectSolver,
    apply_checked,
    check_backend_settings,
    columns_and_rhs,
    result_of,
    split_multipliers,
    tier_settings,
)
from .osqp_ import TIME_LIMIT_S

__all__ = ["ClarabelSolver", "raw_calls"]

#: Settings this adapter needs for in-place updates (a user value is overridden).
_UPDATABLE = {"presolve_enable": False, "input_sparse_dropzeros": False}


class _Slot:
    """The persistent Clarabel solver of one (m, n) and its update buffers."""

    __slots__ = ("backend", "values", "columns", "rhs", "identity")

    def __init__(self, m: int, n: int) -> None:
        self.backend: Any = None
        # A's CSC values: row j of ``values`` is column j of [J; I; −I] (J[:, j], then +1, −1).
        self.values = np.empty((n, m + 2))
        self.values[:, m] = 1.0
        self.values[:, m + 1] = -1.0
        self.columns = self.values[:, :m]
        self.rhs = np.empty(m + 2 * n)
        self.identity = True


def _matrices(
    qp: VelocityQP, finite_upper: np.ndarray, finite_lower: np.ndarray
) -> tuple[Any, Any]:
    """``P`` (upper triangle, CSC) and ``A = [J; I_U; −I_L]`` (CSC, all of J's entries stored).

    ``finite_upper``/``finite_lower`` select the bounds that get a row.
    """
    import scipy.sparse as spa

    m, n = qp.m, qp.n
    P = spa.csc_matrix(np.triu(qp.P))
    upper_row = m + np.cumsum(finite_upper) - 1
    lower_row = m + int(finite_upper.sum()) + np.cumsum(finite_lower) - 1
    indices, data, indptr = [], [], [0]
    for j in range(n):
        col_rows = list(range(m))
        col_data = list(qp.J[:, j])
        if finite_upper[j]:
            col_rows.append(int(upper_row[j]))
            col_data.append(1.0)
        if finite_lower[j]:
            col_rows.append(int(lower_row[j]))
            col_data.append(-1.0)
        indices += col_rows
        data += col_data
        indptr.append(len(indices))
    shape = (m + int(finite_upper.sum()) + int(finite_lower.sum()), n)
    A = spa.csc_matrix((np.array(data), np.array(indices), np.array(indptr)), shape=shape)
    return P, A


class ClarabelSolver(DirectSolver):
    """Clarabel (conic interior point), one persistent ``DefaultSolver`` per size, updated.

    Settings: ``time_limit`` [s] is :data:`~rr_toolkit.solvers.osqp_.TIME_LIMIT_S` by default
    (Clarabel's default is none); ``verbose`` is ``False`` (no output on stdout).  Every other
    setting is Clarabel's own (``tol_feas``, ``tol_gap_abs``, ``max_iter``, ...), checked
    against ``clarabel.DefaultSettings()`` when the solver is built.  ``presolve_enable`` and
    ``input_sparse_dropzeros`` are always off (data updates need it).  No warm start exists: a
    ``warm_start`` result passed to :meth:`solve` is ignored.

    Timing: ``backend_time_s`` is the ``DefaultSolver`` construction (first call of a size) or
    ``update`` + ``solve``.  Acceptance of an OPTIMAL answer: 10 × ``tol_feas`` ·
    (1 + ‖b‖∞) (Clarabel's feasibility test is relative; ``tol_feas`` = 1e-8 by default).

    Status: Solved → optimal, AlmostSolved → inaccurate, (Almost)PrimalInfeasible →
    infeasible, MaxIterations / MaxTime → max_iter, anything else → error.
    """

    name = "clarabel"
    description = "Clarabel interior point, persistent solver per size, data updated in place"
    requires = ("clarabel",)
    install = "pip install clarabel"
    trusted_results = True  # results built well formed here (BaseSolver.solve)
    defaults = {"time_limit": TIME_LIMIT_S, "verbose": False}
    own = ()
    #: Clarabel's ``SolverStatus`` members by the Status they mean (any other: error).
    statuses: ClassVar[StatusNames] = {
        Status.OPTIMAL: ("Solved",),
        Status.INACCURATE: ("AlmostSolved",),
        Status.INFEASIBLE: ("PrimalInfeasible", "AlmostPrimalInfeasible"),
        Status.MAX_ITER: ("MaxIterations", "MaxTime"),
    }

    def validate(self) -> None:
        """Every setting is a Clarabel setting of the right type (tried on a settings object)."""
        import clarabel

        super().validate()
        self._clarabel = clarabel
        reference = clarabel.DefaultSettings()
        names = settings_of(reference)
        names.pop("default", None)
        self._backend = {**self.backend_settings(), **_UPDATABLE}
        check_backend_settings("clarabel", self._backend, names)
        apply_checked("clarabel", lambda k, v: setattr(reference, k, v), self._backend)
        self._settings_object = reference
        tol = float(self._backend.get("tol_feas", names["tol_feas"]))
        self.check_tolerance = self.rel_tolerance = 10.0 * tol
        self._status = StatusTable(clarabel.SolverStatus, self.statuses)

    @classmethod
    def tolerance_settings(cls, tolerance: float) -> dict[str, Any] | None:
        """The qpbenchmark Clarabel settings: ``tol_feas``, ``tol_gap_abs``, ``tol_gap_rel = 0``."""
        return tier_settings("clarabel", tolerance)

    def _build(self, qp: VelocityQP, finite_upper: np.ndarray, finite_lower: np.ndarray) -> Any:
        """A new Clarabel solver for ``qp`` (rows for the selected finite bounds only)."""
        clarabel = self._clarabel
        P, A = _matrices(qp, finite_upper, finite_lower)
        rhs = np.concatenate([qp.b, qp.ub[finite_upper], -qp.lb[finite_lower]])
        cones = [clarabel.ZeroConeT(qp.m), clarabel.NonnegativeConeT(rhs.size - qp.m)]
        return self.backend_call(
            clarabel.DefaultSolver, P, np.zeros(qp.n), A, rhs, cones, self._settings_object
        )

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        """Update the solver of this size and solve (see the class docstring)."""
        del warm_start  # Clarabel takes no starting point
        m, n = qp.m, qp.n
        slot = self.buffer_slot(qp, _Slot)
        if not columns_and_rhs(qp, slot.columns, slot.rhs, 1.0):
            return self._solve_one_off(qp)  # an infinite bound: a solver without its row
        if slot.backend is None or qp.W is not None or not slot.identity:
            slot.backend = self._build(qp, *_all_finite(n))
            slot.identity = qp.W is None
            solution = self.backend_call(slot.backend.solve)
        else:
            values = slot.values.ravel()
            solution = self.backend_call(_update_and_solve, slot.backend, values, slot.rhs)
        lam, z_box = split_multipliers(np.array(solution.z), m, n, 1.0)
        return self._result(solution, lam, z_box)

    def _result(self, solution: Any, lam: np.ndarray, z_box: np.ndarray) -> SolveResult:
        raw = solution.status
        status = self._status[raw]
        u = np.array(solution.x)
        return result_of(u, lam, status, solution.iterations, z_box, str(raw))

    def _solve_one_off(self, qp: VelocityQP) -> SolveResult:
        """A QP with infinite bounds: a new solver whose rows are the finite bounds only."""
        finite_upper, finite_lower = np.isfinite(qp.ub), np.isfinite(qp.lb)
        backend = self._build(qp, finite_upper, finite_lower)
        solution = self.backend_call(backend.solve)
        z = np.array(solution.z)
        m, n = qp.m, qp.n
        z_box = np.zeros(n)
        k = m + int(finite_upper.sum())
        z_box[finite_upper] = z[m:k]
        z_box[finite_lower] -= z[k:]
        return self._result(solution, z[:m], z_box)


def _all_finite(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Both bound masks all true: a row for every bound."""
    return np.ones(n, dtype=bool), np.ones(n, dtype=bool)


def _update_and_solve(backend: Any, values: np.ndarray, rhs: np.ndarray) -> Any:
    """Clarabel's two calls of one period (timed together as the backend call)."""
    backend.update(A=values, b=rhs)
    return backend.solve()


def raw_calls(qps: Sequence[VelocityQP]) -> list[RawCall]:
    """The adapter's raw backend call(s), timed beside it by ``studies/bench_cycle.py``.

    Clarabel ``DefaultSolver.update`` + ``solve`` on a persistent solver with the adapter's
    settings, on inputs already in the library's format (prepared before timing), reading the
    answer the adapter reads; ``raw+conv`` (where listed) adds the conversion a direct user
    would write inside the loop.  Returns ``[(label, call(i))]``, ``call(i)`` solving
    ``qps[i]``.
    """
    import clarabel
    import scipy.sparse as spa

    n, m = qps[0].n, qps[0].m
    ones = np.ones((1, n))

    def values(qp: VelocityQP) -> np.ndarray:
        return np.vstack([qp.J, ones, -ones]).T.ravel()

    def rhs(qp: VelocityQP) -> np.ndarray:
        return np.concatenate([qp.b, qp.ub, -qp.lb])

    qp0 = qps[0]
    indices = np.concatenate([np.r_[np.arange(m), m + j, m + n + j] for j in range(n)])
    A = spa.csc_matrix(
        (values(qp0), indices, np.arange(0, (m + 2) * n + 1, m + 2)), shape=(m + 2 * n, n)
    )
    settings = clarabel.DefaultSettings()
    settings.verbose = settings.presolve_enable = settings.input_sparse_dropzeros = False
    settings.time_limit = ClarabelSolver().settings["time_limit"]
    cones = [clarabel.ZeroConeT(m), clarabel.NonnegativeConeT(2 * n)]
    solver = clarabel.DefaultSolver(
        spa.csc_matrix(np.eye(n)), np.zeros(n), A, rhs(qp0), cones, settings
    )
    prepared = [(values(qp), rhs(qp)) for qp in qps]

    def native(i: int) -> Any:
        solver.update(A=prepared[i][0], b=prepared[i][1])
        solution = solver.solve()
        return solution.x, solution.z, solution.status

    def converted(i: int) -> Any:
        solver.update(A=values(qps[i]), b=rhs(qps[i]))
        solution = solver.solve()
        return solution.x, solution.z, solution.status

    return [("DefaultSolver.update+solve", native), ("raw+conv", converted)]
