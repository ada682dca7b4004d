"""HiGHS through highspy's own API: one ``highspy.Highs`` object per size, its model modified.

The QP (2.10) is HiGHS's ``min ½ xᵀQx + cᵀx  s.t.  L ≤ A x ≤ U,  l ≤ x ≤ u`` with ``Q = W``,
``c = 0``, ``A = J`` (rows with ``L = U = b``), ``l = lb``, ``u = ub``.  The model is passed once
per (m, n); every later call replaces the rows (``deleteRows`` + ``addRows``: two calls instead
of m·n ``changeCoeff``) and the column bounds, then ``run()``.  With ``warm_start`` the previous
solution is handed back with ``setSolution`` (HiGHS's hot start; off by default, see the class
docstring); the solver is cleared before every run (a stale basis gave wrong stops).

Multipliers: HiGHS's duals satisfy ``Q x + c − Aᵀ row_dual − col_dual = 0``, so
``lam = −row_dual`` and ``z_box = −col_dual`` (positive at an upper bound), the convention of
:mod:`rr_toolkit.qp.problem`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status

from ._backend import RawCall, StatusNames, StatusTable, settings_of
from ._direct import DirectSolver, check_backend_settings, result_of, seed_of, tier_settings
from .osqp_ import TIME_LIMIT_S

__all__ = [
    "HiGHSSolver",
    "Slot",
    "build_model",
    "new_highs",
    "quietly",
    "replace_and_run",
    "raw_calls",
]


def quietly(fn: Any) -> Any:
    """``fn()`` with file descriptor 1 sent to /dev/null.

    HiGHS prints a banner from C++ when the first ``Highs`` object of a process is built,
    before any option can be set.
    """
    devnull = os.open(os.devnull, os.O_WRONLY)
    saved = os.dup(1)
    try:
        os.dup2(devnull, 1)
        return fn()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def new_highs(options: dict[str, Any]) -> Any:
    """A ``highspy.Highs`` object with ``options`` set, built without HiGHS's banner on stdout.

    Public so that a benchmark can time HiGHS's own calls on the object the adapter would use.
    """
    import highspy

    backend = quietly(highspy.Highs)
    for key, value in options.items():
        backend.setOptionValue(key, value)
    return backend


def build_model(qp: VelocityQP) -> Any:
    """The ``highspy.HighsModel`` of (2.10): rows J (row-wise, all m·n entries), Q = W.

    Public so that a benchmark can pass the same model to HiGHS directly.
    """
    import highspy as hp

    m, n = qp.m, qp.n
    lp = hp.HighsLp()
    lp.num_col_, lp.num_row_ = n, m
    lp.col_cost_ = np.zeros(n)
    lp.col_lower_, lp.col_upper_ = qp.lb, qp.ub
    lp.row_lower_, lp.row_upper_ = qp.b, qp.b
    lp.a_matrix_.format_ = hp.MatrixFormat.kRowwise
    lp.a_matrix_.start_ = np.arange(0, m * n + 1, n, dtype=np.int32)
    lp.a_matrix_.index_ = np.tile(np.arange(n, dtype=np.int32), m)
    lp.a_matrix_.value_ = qp.J.ravel()
    hessian = hp.HighsHessian()
    hessian.dim_ = n
    hessian.format_ = hp.HessianFormat.kTriangular
    W = qp.P  # HiGHS's triangular format: the lower triangle, column by column
    columns = [j + np.flatnonzero(W[j:, j] != 0) for j in range(n)]
    hessian.start_ = np.cumsum([0] + [c.size for c in columns])
    hessian.index_ = np.concatenate(columns)
    hessian.value_ = np.concatenate([W[c, j] for j, c in enumerate(columns)])
    model = hp.HighsModel()
    model.lp_, model.hessian_ = lp, hessian
    return model


class Slot:
    """The persistent HiGHS object of one (m, n) and its row-replacement buffers.

    Public for benchmarks: :func:`replace_and_run` takes one.
    """

    __slots__ = ("backend", "rows", "cols", "starts", "index", "solution", "identity")

    def __init__(self, backend: Any, m: int, n: int) -> None:
        self.backend = backend
        self.rows = np.arange(m, dtype=np.int32)
        self.cols = np.arange(n, dtype=np.int32)
        self.starts = np.arange(0, m * n, n, dtype=np.int32)  # J row-wise, every entry kept
        self.index = np.tile(np.arange(n, dtype=np.int32), m)
        self.solution: Any = None  # the previous HighsSolution (hot start)
        self.identity = True


def replace_and_run(backend: Any, slot: Slot, qp: VelocityQP, solution: Any) -> Any:
    """HiGHS's calls of one period: J's rows, the column bounds, the hot start, ``run``.

    ``solution`` is the previous ``HighsSolution`` (hot start) or ``None`` (``clearSolver``:
    cold).  The adapter times it as one backend call; public so that a benchmark can make the
    same calls.
    """
    m, n = qp.m, qp.n
    backend.deleteRows(m, slot.rows)
    backend.addRows(m, qp.b, qp.b, m * n, slot.starts, slot.index, qp.J.ravel())
    backend.changeColsBounds(n, slot.cols, qp.lb, qp.ub)
    # The basis of the previous model is stale once its rows are replaced: kept, it made HiGHS
    # stop at non-optimal points on 70 % of the recorded control-loop QPs (solver_comparison,
    # warm rows).  So the solver is always cleared; a warm start hands back the previous
    # primal solution only.
    backend.clearSolver()
    if solution is not None:
        backend.setSolution(solution)
    return backend.run()


class HiGHSSolver(DirectSolver):
    """HiGHS (its QP solver: a primal active-set method), one persistent ``Highs`` per (m, n).

    Settings:
        warm_start: ``False`` (default): ``clearSolver`` before every run (no basis, no
            solution carried).  ``True``: the previous optimal solution of the same size is
            handed to HiGHS with ``setSolution``.  Measured with HiGHS 1.16 on the 8000
            recorded control-loop QPs of ``studies/solver_comparison.py``: with it HiGHS stops
            at non-optimal points (status not optimal) on 72–86 % of them, while it buys no
            iterations (7 either way on the test QPs), so it is off by default.
        time_limit: HiGHS's time limit [s], :data:`~rr_toolkit.solvers.osqp_.TIME_LIMIT_S` by
            default; ``output_flag`` is ``False`` by default (no output on stdout).
        Any other setting is a HiGHS option (``primal_feasibility_tolerance``, ...), checked
        against the options of a ``Highs`` object when the solver is built.

    A ``warm_start`` result passed to :meth:`solve` seeds the primal solution (``setSolution``).

    Timing: ``backend_time_s`` is the first ``passModel`` + ``run`` of a size, then the row
    replacement, bounds, hot start and ``run`` of each call, and the reading of the solution.
    Acceptance of an OPTIMAL answer: 10 × ``primal_feasibility_tolerance`` (absolute; 1e-7 by
    default).

    Status: Optimal → optimal, Infeasible → infeasible, iteration or time limit → max_iter,
    anything else → error.  A solution without n values (HiGHS's ``kModelEmpty`` when J's
    entries exceed its infinity, 1e15: J scaled by 1e150) is status error, u NaN, with the
    reason in ``extras["reason"]``.
    """

    name = "highs"
    description = "HiGHS QP (active set), persistent Highs object per size, hot-started"
    requires = ("highspy",)
    install = "pip install highspy"
    trusted_results = True  # results built well formed here (BaseSolver.solve)
    defaults = {"warm_start": False, "time_limit": TIME_LIMIT_S, "output_flag": False}
    #: HiGHS's ``HighsModelStatus`` members by the Status they mean (any other: error).
    statuses: ClassVar[StatusNames] = {
        Status.OPTIMAL: ("kOptimal",),
        Status.INFEASIBLE: ("kInfeasible",),
        Status.MAX_ITER: ("kIterationLimit", "kTimeLimit"),
    }

    def validate(self) -> None:
        """Every setting is a HiGHS option of the right type (tried on a ``Highs`` object)."""
        import highspy

        super().validate()
        self._highspy = highspy
        probe = quietly(highspy.Highs)
        probe.setOptionValue("output_flag", False)
        options = probe.getOptions()
        names = settings_of(options)
        self._backend = self.backend_settings()
        check_backend_settings("highs", self._backend, names)
        ok = highspy.HighsStatus.kOk
        for key, value in self._backend.items():
            try:
                refused = probe.setOptionValue(key, value) != ok
            except (TypeError, ValueError, OverflowError) as exc:  # a type pybind11 cannot pass
                raise InvalidInputError(
                    f"setting {key!r} of solver 'highs': HiGHS refuses {value!r} ({exc})"
                ) from exc
            if refused:
                raise InvalidInputError(
                    f"setting {key!r} of solver 'highs': HiGHS refuses {value!r}"
                )
        tol = float(self._backend.get("primal_feasibility_tolerance", 1e-7))
        self.check_tolerance = 10.0 * tol
        self._warm = bool(self.settings["warm_start"])
        self._status = StatusTable(highspy.HighsModelStatus, self.statuses)

    @classmethod
    def tolerance_settings(cls, tolerance: float) -> dict[str, Any] | None:
        """The qpbenchmark HiGHS settings: primal and dual feasibility tolerances."""
        return tier_settings("highs", tolerance)

    def _setup(self, qp: VelocityQP) -> tuple[Slot, Any]:
        backend = new_highs(self._backend)
        slot = self.slots[(qp.m, qp.n)] = Slot(backend, qp.m, qp.n)
        slot.identity = qp.W is None
        self.backend_call(backend.passModel, build_model(qp))
        return slot, self.backend_call(backend.run)

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        """Modify the model of this size and run (see the class docstring)."""
        slot = self.slots.get((qp.m, qp.n))
        if slot is None or qp.W is not None or not slot.identity:
            slot, _ = self._setup(qp)
        else:
            seed = slot.solution if self._warm else None
            if warm_start is not None:
                seed = self._seed(qp, warm_start)
            self.backend_call(replace_and_run, slot.backend, slot, qp, seed)
        backend = slot.backend
        model_status = self.backend_call(backend.getModelStatus)
        solution = self.backend_call(backend.getSolution)
        status = self._status[model_status]
        slot.solution = solution if status is Status.OPTIMAL else None
        if status is not Status.OPTIMAL:
            # After an infeasible or capped run the modified model kept failing (max_iter on
            # feasible QPs, 98 % of a 20 s closed loop): the next call sets up a fresh one.
            self.slots.pop((qp.m, qp.n), None)
        iterations = self.backend_call(backend.getInfo).qp_iteration_count
        if len(solution.col_value) != qp.n:
            # HiGHS drops coefficients it deems infinite (|a| >= 1e15): with J scaled by 1e150
            # the model is "empty" and the solution has no column at all.
            self.slots.pop((qp.m, qp.n), None)
            return SolveResult.failed(
                qp.n,
                Status.ERROR if status is Status.OPTIMAL else status,
                raw_status=str(model_status),
                reason=f"HiGHS returned {len(solution.col_value)} values for n = {qp.n} "
                f"(model status {model_status})",
            )
        return result_of(
            np.array(solution.col_value),
            -np.array(solution.row_dual),
            status,
            iterations,
            -np.array(solution.col_dual),
            str(model_status),
        )

    def _seed(self, qp: VelocityQP, source: SolveResult) -> Any:
        """A ``HighsSolution`` holding ``source.u`` (``None`` if it has no usable u)."""
        u = seed_of(qp, source)
        if u is None:
            return None
        seed = self._highspy.HighsSolution()
        seed.col_value = u
        seed.value_valid = True
        return seed


def raw_calls(qps: Sequence[VelocityQP]) -> list[RawCall]:
    """The adapter's raw backend call(s), timed beside it by ``studies/bench_cycle.py``.

    HiGHS row/bound replacement + ``setSolution`` + ``run`` + ``getSolution``, the adapter's own
    helpers, on inputs already in the library's format (prepared before timing), reading the
    answer the adapter reads; ``raw+conv`` (where listed) adds the conversion a direct user
    would write inside the loop.  Returns ``[(label, call(i))]``, ``call(i)`` solving
    ``qps[i]``.
    """
    qp0 = qps[0]
    backend = new_highs(HiGHSSolver().backend_settings())
    backend.passModel(build_model(qp0))
    backend.run()
    slot = Slot(backend, qp0.m, qp0.n)
    last: list[Any] = [backend.getSolution()]

    def native(i: int) -> Any:
        replace_and_run(backend, slot, qps[i], last[0])
        solution = last[0] = backend.getSolution()
        return backend.getModelStatus(), solution.col_value, solution.row_dual

    return [("rows+bounds+setSolution+run", native)]
