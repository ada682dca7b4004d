"""Every QP backend that qpsolvers reaches, one solver name each: ``qpsolvers:<backend>``.

Each backend is one row of :data:`BACKENDS` and one class (``CLARABEL``, ``DAQP``, ...) made from
it; the class names are the entry points listed in ``pyproject.toml``.  All go through
``qpsolvers.solve_problem(Problem(P, q, None, None, A=J, b=b, lb=lb, ub=ub), solver=backend)``,
so the multiplier convention is qpsolvers' — the same as :mod:`rr_toolkit.qp.problem`
(``W u + Jᵀ y + z_box = 0``, z_box positive at the upper bound): ``lam = solution.y``,
``z_box = solution.z_box``.
"""

from __future__ import annotations

import functools
import re
import warnings
from collections.abc import Sequence
from time import perf_counter
from typing import Any

import numpy as np

from rr_toolkit.core.errors import SolverUnavailableError
from rr_toolkit.qp.contract import BackendFailure, BaseSolver
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status
from rr_toolkit.qp.solver_settings import INT32_MAX, check_numeric_name

from ._backend import RawCall
from ._direct import writable
from ._qpsolvers_table import BACKENDS, Backend
from .osqp_ import TIME_LIMIT_S

#: With the class of each :data:`BACKENDS` row (``CLARABEL``, ...), added after the names.
__all__ = ["BACKENDS", "QpsolversSolver", "raw_calls", "silence_highs_banner"]
__all__ += [solver.upper() for solver in BACKENDS]

_HPIPM_STATUS = {0: "success", 1: "max iterations", 2: "minimum step length", 3: "nan"}


def _raw_status(solver: str, extras: dict[str, Any]) -> str:
    """The backend's own status, as text, from what qpsolvers kept in ``Solution.extras``.

    DAQP, HiGHS and quadprog keep nothing on failure, so their failures read ``""``.
    """
    if solver == "hpipm" and "status" in extras:
        return _HPIPM_STATUS.get(int(extras["status"]), f"status {extras['status']}")
    if solver == "ecos":
        return str(extras.get("infostring", extras.get("exitFlag", "")))
    if solver == "scs":
        return str(extras.get("status", ""))
    if "status" in extras:  # clarabel, cvxopt
        return str(extras["status"])
    info = extras.get("info")
    if info is not None and hasattr(info, "status"):  # osqp, piqp, proxqp, qpalm
        return str(info.status)
    return ""


def _status_when_not_found(raw: str) -> Status:
    """Map a backend status text of a not-found solution to a :class:`Status`.

    Only what the backend says: primal infeasibility → infeasible, an iteration cap →
    max_iter (ECOS: "Maximum number of iterations reached"), "inaccurate"/"almost solved"/
    ECOS's "Close to optimal solution found" → inaccurate, anything else (including nothing)
    → error.
    """
    key = re.sub("[^a-z]", "", raw.lower())
    if "primalinfeasib" in key or key == "infeasible":
        return Status.INFEASIBLE
    if "maxiter" in key or "maximumiteration" in key or "maximumnumberofiteration" in key:
        return Status.MAX_ITER
    if "inaccurate" in key or "almostsolved" in key or "closetooptimal" in key:
        return Status.INACCURATE
    return Status.ERROR


def _iterations(extras: dict[str, Any]) -> int:
    """The iteration count if qpsolvers kept one (0 otherwise)."""
    info = extras.get("info")
    if info is not None and hasattr(info, "iter"):
        return int(info.iter)
    for key in ("iter", "iterations"):
        if key in extras:
            value = np.atleast_1d(np.asarray(extras[key]))
            return int(value[0])
    return 0


class QpsolversSolver(BaseSolver):
    """Base of the ``qpsolvers:<backend>`` adapters (one subclass per row of :data:`BACKENDS`).

    Not persistent: each call builds a ``qpsolvers.Problem`` and calls ``solve_problem``.  A
    ``warm_start`` result seeds the primal (``initvals``) for the backends whose qpsolvers
    interface uses it (``Backend.initvals``); for the others it is ignored.  Every setting is
    passed through to the backend by qpsolvers; the backends' defaults apply otherwise.

    Timing (the contract of :class:`~rr_toolkit.SolveResult`): ``solve_time_s`` is the whole
    call, the ``Problem`` built here and qpsolvers' conversion into the backend's format
    included; ``backend_time_s`` is the backend's own call as qpsolvers times it
    (``Solution.solve_time``, ``time.perf_counter`` around the backend function), so
    ``solve_time_s − backend_time_s`` is what the generic interface costs.  When the backend
    raises (CVXOPT's ``ArithmeticError`` on a QP it cannot factor), qpsolvers reports no time:
    ``backend_time_s`` is then the whole ``solve_problem`` call, which did run the backend.

    Backends that take a time limit get :data:`~rr_toolkit.solvers.osqp_.TIME_LIMIT_S` unless
    it is set (Clarabel, DAQP, HiGHS, OSQP, QPALM; SCS's ``time_limit_secs``); ProxQP, CVXOPT
    and ECOS, which have none, take ``time_limit`` here and get the iteration cap derived from
    it (``Backend.caps``; an explicit cap wins); PIQP (``max_iter`` 250), quadprog (a finite
    active-set method) and the others run under their own iteration caps.

    Status: ``Solution.found`` → optimal; otherwise the backend's status as qpsolvers kept it
    (``extras["raw_status"]``) decides: infeasible, max_iter or inaccurate when it says so,
    error otherwise.  Warnings the backend or qpsolvers emit go through Python's warning machinery
    (shown once per place by default); catching them on every call would cost more than a DAQP
    solve.
    """

    backend: Backend
    passthrough = True

    @classmethod
    def tolerance_settings(cls, tolerance: float) -> dict[str, Any] | None:
        """The backend's settings at ``tolerance`` (see :class:`Backend`), or ``None``."""
        make = cls.backend.tolerance
        return None if make is None else make(tolerance)

    def validate(self) -> None:
        """The backend is available to qpsolvers; the acceptance tolerance from its settings."""
        import qpsolvers

        if self.backend.solver not in qpsolvers.available_solvers:
            raise SolverUnavailableError(
                f"qpsolvers {qpsolvers.__version__} does not list {self.backend.solver!r} as "
                f"available although {self.backend.module!r} imports; qpsolvers found: "
                f"{', '.join(qpsolvers.available_solvers)}"
            )
        for key, value in self.settings.items():  # the backends' C interfaces take 32-bit ints
            check_numeric_name(self.name or type(self).__name__, key, value, int_max=INT32_MAX)
        self._qpsolvers = qpsolvers
        self._constant: dict[int, Any] = {}  # n -> the identity P (dense or sparse)
        # NumPy scalars as Python numbers: CVXOPT refuses maxiters=np.int64(3) on every solve.
        self._call_settings = {k: _plain(v) for k, v in self.settings.items()}
        self._caps: dict[tuple[int, int], dict[str, Any]] = {}  # (n, m) -> derived caps
        if self.backend.time_limit:
            self._call_settings.setdefault(self.backend.time_limit, TIME_LIMIT_S)
        elif self.backend.caps is not None:
            self._time_limit = float(self._call_settings.pop("time_limit", TIME_LIMIT_S))
        if self.backend.solver == "highs":
            self._call_settings.setdefault("output_flag", False)
            silence_highs_banner()
        # qpsolvers repeats the backend's failure status as a UserWarning; the status says it.
        warnings.filterwarnings(
            "ignore",
            message=r".*((terminated|exited) with status|returned exit flag|SCS returned)",
            module=r"qpsolvers\.",
        )
        tols = [float(v) for k, v in self.settings.items() if _is_tolerance(k) and _real(v)]
        self.check_tolerance = 10.0 * max(tols) if tols else self.backend.default_tol

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        """One ``qpsolvers.solve_problem`` call (see the class docstring)."""
        J: Any = qp.J
        P: Any
        if qp.W is None:  # P = I is the same every call: built once per size
            P = self._constant.get(qp.n)
            if P is None:
                P = np.eye(qp.n)
                if self.backend.sparse:
                    import scipy.sparse as spa

                    P = spa.csc_matrix(P)
                self._constant[qp.n] = P
        else:
            P = qp.P
        if not self.backend.sparse:
            J = writable(J)  # DAQP's Cython interface refuses a read-only A (a VelocityQP's J)
            P = writable(P)
        if self.backend.sparse:
            import scipy.sparse as spa

            J = spa.csc_matrix(J)
            if J.nnz == 0 and self.backend.no_empty_matrix:
                J = _stored_zeros(qp.m, qp.n)
            if qp.W is not None:
                P = spa.csc_matrix(P)
        problem = qp.qpsolvers_problem(P, J)
        initvals = None
        if warm_start is not None and self.backend.initvals:
            seed = np.asarray(warm_start.u, dtype=float)
            if seed.shape == (qp.n,) and np.all(np.isfinite(seed)):
                initvals = seed
        settings = self._call_settings
        if self.backend.caps is not None:
            settings = self._caps.get((qp.n, qp.m)) or self._capped(qp.n, qp.m)
        start = perf_counter()
        try:
            solution = self._qpsolvers.solve_problem(
                problem, solver=self.backend.solver, initvals=initvals, **settings
            )
        except Exception as exc:  # noqa: BLE001 - a backend failure is an outcome (status error)
            # The backend ran, but qpsolvers times nothing when it raises: the whole call it is.
            self._backend_s = perf_counter() - start
            raise BackendFailure(f"{type(exc).__name__}: {exc}") from exc
        self._backend_s = solution.solve_time or perf_counter() - start
        extras_in = solution.extras if isinstance(solution.extras, dict) else {}
        raw = "solved" if solution.found else _raw_status(self.backend.solver, extras_in)
        status = Status.OPTIMAL if solution.found else _status_when_not_found(raw)
        iterations = _iterations(extras_in)
        cap = settings.get(self.backend.max_iter) if self.backend.max_iter else None
        if status is Status.ERROR and isinstance(cap, (int, np.integer)) and 0 < cap <= iterations:
            status = Status.MAX_ITER  # CVXOPT's "unknown" after exactly maxiters iterations
        u = _vector(solution.x, qp.n)
        extras = {
            "raw_status": raw,
            "found": bool(solution.found),
            "warm_started": initvals is not None,
        }
        has_duals = status in (Status.OPTIMAL, Status.INACCURATE)
        return SolveResult(
            u=u,
            lam=_vector(solution.y, qp.m) if has_duals and solution.y is not None else None,
            status=status,
            iterations=iterations,
            z_box=_vector(solution.z_box, qp.n)
            if has_duals and solution.z_box is not None
            else None,
            extras=extras,
        )

    def _capped(self, n: int, m: int) -> dict[str, Any]:
        """The call settings with the caps the time limit implies (explicit settings win)."""
        assert self.backend.caps is not None
        caps = self.backend.caps(self._time_limit, n, m)
        settings = self._caps[(n, m)] = {**caps, **self._call_settings}
        return settings


_HIGHS_SILENCED: list[bool] = []


def silence_highs_banner() -> None:
    """Create HiGHS's first ``Highs`` object with stdout closed: its banner never reaches stdout.

    HiGHS prints a two-line banner on stdout (C-level, file descriptor 1) when the process
    creates its first ``highspy.Highs``, before any option can switch it off; the CLI's stdout
    carries JSON only.  Later objects print nothing.
    """
    if _HIGHS_SILENCED:
        return
    import highspy

    from .highs_ import quietly

    quietly(highspy.Highs)
    _HIGHS_SILENCED.append(True)


def raw_calls(backend: str, qps: Sequence[VelocityQP]) -> list[RawCall]:
    """The raw call of ``qpsolvers:<backend>``: ``qpsolvers.solve_qp`` on prepared matrices.

    CSC matrices for a sparse backend, prepared before timing; ``studies/bench_cycle.py`` times
    it interleaved with the adapter (the reference of its ratio).  Returns
    ``[(label, call(i))]``, ``call(i)`` solving ``qps[i]``.
    """
    import qpsolvers

    sparse = BACKENDS[backend].sparse
    inputs = []
    for qp in qps:
        # Writable copies, prepared before timing: a QP's arrays may be read-only (the bench's
        # recorded ones are), and some backends (DAQP) refuse a read-only buffer.
        P, J = np.eye(qp.n), qp.J.copy()
        if sparse:
            import scipy.sparse as spa

            P, J = spa.csc_matrix(P), spa.csc_matrix(J)
        inputs.append((P, np.zeros(qp.n), J, qp.b.copy(), qp.lb.copy(), qp.ub.copy()))

    def solve_qp(i: int) -> Any:
        P, q, J, b, lb, ub = inputs[i]
        return qpsolvers.solve_qp(P, q, A=J, b=b, lb=lb, ub=ub, solver=backend)

    return [("qpsolvers.solve_qp", solve_qp)]


def _stored_zeros(m: int, n: int) -> Any:
    """An m×n CSC matrix of zeros with every entry stored (no empty matrix for ECOS)."""
    import scipy.sparse as spa

    rows = np.tile(np.arange(m), n)
    return spa.csc_matrix((np.zeros(m * n), rows, np.arange(0, m * n + 1, m)), shape=(m, n))


def _plain(value: Any) -> Any:
    """A NumPy integer or float as the Python number it holds; anything else unchanged."""
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    return value


def _is_tolerance(key: str) -> bool:
    lowered = key.lower()
    return "tol" in lowered or "eps" in lowered


def _real(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _vector(value: Any, size: int) -> np.ndarray:
    """``value`` as a float vector of ``size``, NaN-filled when the backend gave nothing."""
    if value is None:
        return np.full(size, np.nan)
    array = np.array(value, dtype=float).reshape(-1)  # a copy, whatever the backend returned
    return array if array.size == size else np.full(size, np.nan)


@functools.cache
def _adapter(solver: str) -> type[QpsolversSolver]:
    """The ``qpsolvers:<solver>`` class for one row of :data:`BACKENDS` (made once)."""
    spec = BACKENDS[solver]
    return type(
        solver.upper(),
        (QpsolversSolver,),
        {
            "__doc__": f"qpsolvers backend {solver!r} ({spec.description}).",
            "__module__": __name__,
            "name": f"qpsolvers:{solver}",
            "description": f"{solver} through qpsolvers ({spec.description})",
            "requires": (spec.module,),
            "install": spec.install,
            "backend": spec,
        },
    )


def __getattr__(name: str) -> type[QpsolversSolver]:
    """``CLARABEL``, ``DAQP``, ...: the class of the :data:`BACKENDS` row ``name.lower()``.

    The entry points in ``pyproject.toml`` name these; a new row of the table is its class.
    """
    if name.isupper() and name.lower() in BACKENDS:
        return _adapter(name.lower())
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
