"""Every QP backend that qpsolvers reaches, one solver name each: ``qpsolvers:<backend>``.

Each backend is one row of :data:`BACKENDS` and one class (``CLARABEL``, ``DAQP``, ...) made from
it; the class names are the entry points listed in ``pyproject.toml``.  All go through
``qpsolvers.solve_problem(Problem(P, q, None, None, A=J, b=b, lb=lb, ub=ub), solver=backend)``,
so the multiplier convention is qpsolvers' — the same as :mod:`rr_toolkit.problem`
(``W u + Jᵀ y + z_box = 0``, z_box positive at the upper bound): ``lam = solution.y``,
``z_box = solution.z_box``.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from rr_toolkit.errors import SolverUnavailableError
from rr_toolkit.problem import VelocityQP
from rr_toolkit.result import SolveResult, Status
from rr_toolkit.solver import BaseSolver

__all__ = [
    "BACKENDS",
    "CLARABEL",
    "CVXOPT",
    "DAQP",
    "ECOS",
    "HIGHS",
    "HPIPM",
    "OSQP",
    "PIQP",
    "PROXQP",
    "QPALM",
    "QUADPROG",
    "SCS",
    "QpsolversSolver",
]


@dataclass(frozen=True)
class Backend:
    """One qpsolvers backend: its qpsolvers name, import module, install command and traits.

    ``initvals``: qpsolvers' interface uses a primal warm start for it.  ``sparse``: the
    backend wants CSC matrices (passed as such, so qpsolvers does not convert and warn).
    """

    solver: str
    module: str
    install: str
    initvals: bool
    sparse: bool
    description: str


#: The one table of qpsolvers backends (``solver`` is qpsolvers' name for it).
BACKENDS: dict[str, Backend] = {
    b.solver: b
    for b in (
        Backend("clarabel", "clarabel", "pip install clarabel", False, True, "interior point"),
        Backend("cvxopt", "cvxopt", "pip install cvxopt", True, False, "interior point"),
        Backend("daqp", "daqp", "pip install daqp", True, False, "dual active set"),
        Backend("ecos", "ecos", "pip install ecos", False, True, "conic interior point"),
        Backend("highs", "highspy", "pip install highspy", False, True, "active set"),
        Backend(
            "hpipm",
            "hpipm_python",
            "not on PyPI: build HPIPM and hpipm_python from source",
            True,
            False,
            "interior point",
        ),
        Backend("osqp", "osqp", "pip install osqp", True, True, "ADMM, one-shot set-up"),
        Backend("piqp", "piqp", "pip install piqp", False, False, "proximal interior point"),
        Backend("proxqp", "proxsuite", "pip install proxsuite", True, False, "ProxQP, one-shot"),
        Backend("qpalm", "qpalm", "pip install qpalm", True, True, "proximal augmented Lagrangian"),
        Backend("quadprog", "quadprog", "pip install quadprog", False, False, "Goldfarb-Idnani"),
        Backend("scs", "scs", "pip install scs", True, True, "conic ADMM"),
    )
}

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
    max_iter, "inaccurate"/"almost solved" → inaccurate, anything else (including nothing) →
    error.
    """
    key = re.sub("[^a-z]", "", raw.lower())
    if "primalinfeasib" in key or key == "infeasible":
        return Status.INFEASIBLE
    if "maxiter" in key or "maximumiteration" in key:
        return Status.MAX_ITER
    if "inaccurate" in key or "almostsolved" in key:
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

    ``solve_time_s`` is ``time.perf_counter()`` around ``solve_problem``: it includes qpsolvers'
    conversion of the problem into the backend's format (stacking the box, building its
    matrices) and the backend's set-up, not only its iterations.  qpsolvers' own split is kept in
    ``extras["build_time_s"]``/``extras["backend_solve_time_s"]``.

    Status: ``Solution.found`` → optimal; otherwise the backend's status as qpsolvers kept it
    (``extras["raw_status"]``) decides: infeasible, max_iter or inaccurate when it says so,
    error otherwise.  Warnings the backend or qpsolvers emit go through Python's warning machinery
    (shown once per place by default); catching them on every call would cost more than a DAQP
    solve.
    """

    backend: Backend
    passthrough = True

    def __init__(self, **settings: Any) -> None:
        super().__init__(**settings)
        import qpsolvers

        if self.backend.solver not in qpsolvers.available_solvers:
            raise SolverUnavailableError(
                f"qpsolvers {qpsolvers.__version__} does not list {self.backend.solver!r} as "
                f"available although {self.backend.module!r} imports; qpsolvers found: "
                f"{', '.join(qpsolvers.available_solvers)}"
            )
        self._qpsolvers = qpsolvers
        self._constant: dict[int, tuple[Any, np.ndarray]] = {}

    def solve(self, qp: VelocityQP, warm_start: SolveResult | None = None) -> SolveResult:
        """One ``qpsolvers.solve_problem`` call (see the class docstring)."""
        J: Any = qp.J
        if qp.W is None:  # P = I and q = 0 are the same every call: built once per size
            cached = self._constant.get(qp.n)
            if cached is None:
                eye: Any = np.eye(qp.n)
                if self.backend.sparse:
                    import scipy.sparse as spa

                    eye = spa.csc_matrix(eye)
                cached = self._constant[qp.n] = (eye, np.zeros(qp.n))
            P, q = cached
        else:
            P, q = qp.P, np.zeros(qp.n)
        if self.backend.sparse:
            import scipy.sparse as spa

            J = spa.csc_matrix(J)
            if qp.W is not None:
                P = spa.csc_matrix(P)
        problem = self._qpsolvers.Problem(P, q, None, None, J, qp.b, qp.lb, qp.ub)
        initvals = None
        if warm_start is not None and self.backend.initvals:
            seed = np.asarray(warm_start.u, dtype=float)
            if seed.shape == (qp.n,) and np.all(np.isfinite(seed)):
                initvals = seed
        t0 = time.perf_counter()
        solution = self._qpsolvers.solve_problem(
            problem, solver=self.backend.solver, initvals=initvals, **self.settings
        )
        solve_time_s = time.perf_counter() - t0
        extras_in = solution.extras if isinstance(solution.extras, dict) else {}
        raw = "solved" if solution.found else _raw_status(self.backend.solver, extras_in)
        status = Status.OPTIMAL if solution.found else _status_when_not_found(raw)
        u = _vector(solution.x, qp.n)
        extras = {
            "raw_status": raw,
            "found": bool(solution.found),
            "build_time_s": solution.build_time,
            "backend_solve_time_s": solution.solve_time,
            "warm_started": initvals is not None,
        }
        has_duals = status in (Status.OPTIMAL, Status.INACCURATE)
        return SolveResult(
            u=u,
            lam=_vector(solution.y, qp.m) if has_duals and solution.y is not None else None,
            status=status,
            iterations=_iterations(extras_in),
            solve_time_s=solve_time_s,
            z_box=_vector(solution.z_box, qp.n)
            if has_duals and solution.z_box is not None
            else None,
            extras=extras,
        )


def _vector(value: Any, size: int) -> np.ndarray:
    """``value`` as a float vector of ``size``, NaN-filled when the backend gave nothing."""
    if value is None:
        return np.full(size, np.nan)
    array = np.array(value, dtype=float).reshape(-1)  # a copy, whatever the backend returned
    return array if array.size == size else np.full(size, np.nan)


def _adapter(solver: str) -> type[QpsolversSolver]:
    """The ``qpsolvers:<solver>`` class for one row of :data:`BACKENDS`."""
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


CLARABEL = _adapter("clarabel")
CVXOPT = _adapter("cvxopt")
DAQP = _adapter("daqp")
ECOS = _adapter("ecos")
HIGHS = _adapter("highs")
HPIPM = _adapter("hpipm")
OSQP = _adapter("osqp")
PIQP = _adapter("piqp")
PROXQP = _adapter("proxqp")
QPALM = _adapter("qpalm")
QUADPROG = _adapter("quadprog")
SCS = _adapter("scs")
