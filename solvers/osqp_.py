"""OSQP 1.x through its own persistent, warm-startable API.

The QP (2.10) is handed to OSQP as ``min ½ uᵀWu  s.t.  l ≤ A u ≤ u_``, with ``A = [J; I]``,
``l = [b; lb]``, ``u_ = [b; ub]``.  One ``osqp.OSQP`` object is kept per problem size (m, n); its
matrices have a FIXED sparsity pattern (all m·n entries of J and the full upper triangle of W are
stored, explicit zeros included), so every later call is ``update(l, u, Ax, Px)`` on the same
object, never a new set-up, even when J has exact zeros.

Multipliers: OSQP's Lagrangian is ``½uᵀWu + yᵀ(A u − z)``, so ``W u + Jᵀ y[:m] + y[m:] = 0`` —
the convention of :mod:`rr_toolkit.qp.problem`: ``lam = y[:m]``, ``z_box = y[m:]`` (positive at ub).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from rr_toolkit.core.compiled import compiled
from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status
from rr_toolkit.qp.solver_settings import INT32_MAX, check_setting

from ._backend import RawCall, StatusNames, StatusTable, settings_of
from ._persistent import reusable_slot, seed_multipliers, seed_u

__all__ = ["TIME_LIMIT_S", "OSQPSolver", "raw_calls"]

#: Default time limit of one solve [s]: 200 periods at 1 kHz.  A cycle that takes longer
#: is lost anyway; without it a hard QP could hold the loop for seconds.
TIME_LIMIT_S = 0.2


class _Slot:
    """The persistent OSQP object of one problem size and the last result it produced."""

    __slots__ = ("backend", "last", "identity_p", "lower", "upper", "a_data", "a_flat")

    def __init__(self, backend: Any, identity_p: bool, m: int, n: int) -> None:
        self.backend = backend
        self.last: SolveResult | None = None
        self.identity_p = identity_p  # P holds the identity (W = I)
        # Reused update buffers: l = [b; lb], u = [b; ub], and A's CSC data as an (n, m + 1)
        # array whose row j is column j of [J; I] (its last entry, the 1, never changes).
        self.lower = np.empty(m + n)
        self.upper = np.empty(m + n)
        self.a_data = np.ones((n, m + 1))
        self.a_flat = self.a_data.reshape(-1)  # the same memory, as OSQP's Ax vector


def _fill_loop(
    J: np.ndarray,
    b: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    a_data: np.ndarray,
) -> None:
    m, n = J.shape
    for i in range(m):
        lower[i] = b[i]
        upper[i] = b[i]
    for j in range(n):
        lower[m + j] = lb[j]
        upper[m + j] = ub[j]
        for i in range(m):
            a_data[j, i] = J[i, j]


def _fill_update(qp: VelocityQP, slot: _Slot) -> None:
    """``l = [b; lb]``, ``u = [b; ub]`` and ``a_data[:, :m] = Jᵀ`` in the slot (compiled).

    Reference: ``lower[:m] = b; lower[m:] = lb; upper[:m] = b; upper[m:] = ub;
    a_data[:, :m] = J.T``.
    """
    kernel = compiled("osqp_fill", _fill_loop)
    kernel(qp.J, qp.b, qp.lb, qp.ub, slot.lower, slot.upper, slot.a_data)


def _pattern(m: int, n: int) -> tuple[Any, Any]:
    """Fixed-pattern CSC templates: P = full upper triangle (n×n), A = [J; I] ((m+n)×n)."""
    import scipy.sparse as spa

    p_indices = np.concatenate([np.arange(j + 1) for j in range(n)]).astype(np.int64)
    p_indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))]).astype(np.int64)
    P = spa.csc_matrix((np.ones(p_indices.size), p_indices, p_indptr), shape=(n, n))
    a_indices = np.concatenate([np.r_[np.arange(m), m + j] for j in range(n)]).astype(np.int64)
    a_indptr = np.arange(0, (m + 1) * (n + 1), m + 1, dtype=np.int64)
    A = spa.csc_matrix((np.ones(a_indices.size), a_indices, a_indptr), shape=(m + n, n))
    return P, A


def _p_data(qp: VelocityQP) -> np.ndarray:
    """Upper triangle of W in CSC (column-major) order, explicit zeros kept."""
    W = qp.P
    return np.concatenate([W[: j + 1, j] for j in range(qp.n)])


def _a_data(qp: VelocityQP) -> np.ndarray:
    """``[J; I]`` data in CSC order: column j is ``J[:, j]`` then the 1 of the identity."""
    return np.vstack([qp.J, np.ones((1, qp.n))]).T.ravel()


class OSQPSolver(BaseSolver):
    """OSQP 1.x (ADMM) with one persistent object per (m, n), ``update`` + warm start every call.

    Settings:
        warm_start: ``True`` (default) seeds every solve with the previous result of the same
            size (``warm_start(x, y)`` after ``update``).  ``False`` makes every solve cold: a
            freshly set-up OSQP object, so no iterate, ρ or scaling carries over.  A previous
            result that is not optimal/inaccurate (after an infeasible QP the ADMM iterate
            diverges) is not carried: that one call starts cold on a fresh object.
        verbose: OSQP's printing, ``False`` by default (a comparison runs thousands of solves).
        Any other setting (``eps_abs``, ``eps_rel``, ``max_iter``, ``polishing``, ``rho``, ...)
        is passed through to OSQP unchanged; OSQP's own defaults apply otherwise (notably
        ``eps_abs = eps_rel = 1e-3`` and no polishing).

        time_limit: OSQP's own time limit [s], :data:`TIME_LIMIT_S` by default here (OSQP's own
            default is none: a hard QP could hold a control cycle for seconds); 0 = none.

    Timing (the contract of :class:`~rr_toolkit.SolveResult`): ``solve_time_s`` is the whole
    call; ``backend_time_s`` OSQP's ``setup``/``update``/``warm_start``/``solve`` calls; OSQP's
    own ``info.solve_time`` [s] is ``extras["osqp_solve_time_s"]``.  An exception raised by
    OSQP (e.g. ``OSQPException`` on a J scaled by 1e80) becomes status error.

    Acceptance of an OPTIMAL answer: OSQP's own criterion ``eps_abs + eps_rel·scale`` on the
    unscaled residuals, times 10 (``acceptance_tolerance``).

    Status: solved → optimal, solved inaccurate → inaccurate, primal infeasible (also its
    inaccurate variant) → infeasible, max iterations or time limit → max_iter, anything else
    (dual infeasible, non-convex, interrupted, unsolved) → error.  The raw status string is
    ``extras["raw_status"]``.
    """

    name = "osqp"
    description = "OSQP 1.x, persistent object per size, update + warm start (ADMM)"
    requires = ("osqp",)
    install = "pip install osqp"
    trusted_results = True  # results built well formed here (BaseSolver.solve)
    defaults = {"warm_start": True, "verbose": False, "time_limit": TIME_LIMIT_S}
    passthrough = True
    #: OSQP's ``SolverStatus`` members by the Status they mean (any other: error).
    statuses: ClassVar[StatusNames] = {
        Status.OPTIMAL: ("OSQP_SOLVED",),
        Status.INACCURATE: ("OSQP_SOLVED_INACCURATE",),
        Status.INFEASIBLE: ("OSQP_PRIMAL_INFEASIBLE", "OSQP_PRIMAL_INFEASIBLE_INACCURATE"),
        Status.MAX_ITER: ("OSQP_MAX_ITER_REACHED", "OSQP_TIME_LIMIT_REACHED"),
    }

    def validate(self) -> None:
        """Every backend setting is an OSQP setting of the right type (ints/flags, floats)."""
        import osqp

        self._osqp = osqp
        self._backend_settings = {k: v for k, v in self.settings.items() if k != "warm_start"}
        struct = osqp.OSQP().ext.OSQPSettings()
        kinds = {k: type(v) for k, v in settings_of(struct).items()}
        aliases = {"solver_type", "cg_preconditioner", "polish"}  # names OSQP's setup() maps
        for key, value in self._backend_settings.items():
            if key not in kinds and key not in aliases:
                raise UnknownNameError("OSQP setting", key, sorted(kinds.keys() | aliases))
            kind = kinds.get(key)
            if kind is float:
                check_setting("osqp", key, value, 0.0)
            elif kind is int and not isinstance(value, bool):
                if not isinstance(value, (int, np.integer)):
                    raise InvalidInputError(
                        f"setting {key!r} of solver 'osqp' must be an integer or a bool, "
                        f"got {value!r}"
                    )
                check_setting("osqp", key, value, 0, int_max=INT32_MAX)  # OSQPInt: a C int
        self.check_tolerance = 10.0 * float(self.settings.get("eps_abs", 1e-3))
        self._eps_rel = 10.0 * float(self.settings.get("eps_rel", 1e-3))
        self._slots: dict[tuple[int, int], _Slot] = {}
        self._status = StatusTable(osqp.SolverStatus, self.statuses)
        self._warm = bool(self.settings["warm_start"])

    @classmethod
    def tolerance_settings(cls, tolerance: float) -> dict[str, Any] | None:
        """``eps_abs``, ``eps_rel``: qpbenchmark's ``set_eps_abs(tol)``, ``set_eps_rel(0)``."""
        return {"eps_abs": tolerance, "eps_rel": 0.0}

    def acceptance_terms(self) -> tuple[float, float, float]:
        """10 × OSQP's criterion ``eps_abs + eps_rel·max(1, ‖b‖∞)``."""
        return self.check_tolerance, self._eps_rel, 1.0

    def reset(self) -> None:
        """Drop every persistent OSQP object and the results carried for warm starts."""
        self._slots.clear()

    # ------------------------------------------------------------------------------ set-up
    def _setup(self, qp: VelocityQP) -> Any:
        P, A = _pattern(qp.m, qp.n)
        P.data = _p_data(qp)
        A.data = _a_data(qp)
        solver = self._osqp.OSQP()
        self.backend_call(
            solver.setup,
            P=P,
            q=np.zeros(qp.n),
            A=A,
            l=np.concatenate([qp.b, qp.lb]),
            u=np.concatenate([qp.b, qp.ub]),
            **self._backend_settings,
        )
        return solver

    def _seed(
        self, qp: VelocityQP, source: SolveResult | None
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """``(x, y)`` for ``warm_start`` from a previous result, or ``None`` if it has none."""
        if source is None:
            return None
        x = seed_u(qp, source)
        if not np.all(np.isfinite(x)):
            return np.zeros(qp.n), np.zeros(qp.m + qp.n)
        return x, np.concatenate(seed_multipliers(qp, source, x))

    # ------------------------------------------------------------------------------- solve
    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        """Solve ``qp`` with the persistent object of its size (see the class docstring)."""
        slot = reusable_slot(self._slots, qp, self._warm)
        call = self.backend_call
        set_up = slot is None
        if slot is None:
            slot = _Slot(self._setup(qp), qp.W is None, qp.m, qp.n)
            if self._warm:
                self._slots[(qp.m, qp.n)] = slot
            seed = self._seed(qp, warm_start)
        else:
            if qp.W is None and slot.identity_p:  # P = I already: update only what changed
                _fill_update(qp, slot)
                call(slot.backend.update, l=slot.lower, u=slot.upper, Ax=slot.a_flat)
            else:
                call(
                    slot.backend.update,
                    l=np.concatenate([qp.b, qp.lb]),
                    u=np.concatenate([qp.b, qp.ub]),
                    Px=_p_data(qp),
                    Ax=_a_data(qp),
                )
            slot.identity_p = qp.W is None
            # OSQP warm-starts from its own previous (x, y) by itself (``warm_starting`` is on
            # by default), so only an explicitly passed result is handed over.
            seed = self._seed(qp, warm_start)
        if seed is not None:
            call(slot.backend.warm_start, x=seed[0], y=seed[1])
        res = call(slot.backend.solve, raise_error=False)
        info = res.info
        y = res.y  # the result arrays are views into OSQP's workspace: copied
        result = SolveResult(
            u=res.x.copy(),
            lam=y[: qp.m].copy(),
            status=self._status[info.status_val],
            iterations=int(info.iter),
            z_box=y[qp.m :].copy(),
            extras={
                "raw_status": info.status,
                "warm_started": seed is not None,
                "set_up": set_up,
                "osqp_solve_time_s": info.solve_time,
            },
        )
        slot.last = result
        return result


def _osqp_matrices(qp: VelocityQP) -> tuple[Any, Any]:
    """OSQP's P (upper triangle of I) and A = [J; I] as CSC with every entry of J stored."""
    import scipy.sparse as spa

    m, n = qp.m, qp.n
    P = spa.csc_matrix(np.eye(n))
    data = np.vstack([qp.J, np.ones((1, n))]).T.ravel()
    indices = np.concatenate([np.r_[np.arange(m), m + j] for j in range(n)])
    A = spa.csc_matrix((data, indices, np.arange(0, (m + 1) * n + 1, m + 1)), shape=(m + n, n))
    return P, A


def raw_calls(qps: Sequence[VelocityQP]) -> list[RawCall]:
    """The adapter's raw backend call(s), timed beside it by ``studies/bench_cycle.py``.

    OSQP ``update`` + ``solve`` on a persistent ``OSQP`` object, the adapter's ``time_limit``,
    on inputs already in the library's format (prepared before timing), reading the answer the
    adapter reads; ``raw+conv`` (where listed) adds the conversion a direct user would write
    inside the loop.  Returns ``[(label, call(i))]``, ``call(i)`` solving ``qps[i]``.
    """
    import osqp

    qp0 = qps[0]
    n = qp0.n
    P, A = _osqp_matrices(qp0)
    solver = osqp.OSQP()
    solver.setup(
        P=P,
        q=np.zeros(n),
        A=A,
        l=np.concatenate([qp0.b, qp0.lb]),
        u=np.concatenate([qp0.b, qp0.ub]),
        verbose=False,
        time_limit=OSQPSolver().settings["time_limit"],
    )
    ones = np.ones((1, n))
    prepared = [
        (
            np.concatenate([qp.b, qp.lb]),
            np.concatenate([qp.b, qp.ub]),
            np.vstack([qp.J, ones]).T.ravel(),
        )
        for qp in qps
    ]

    def native(i: int) -> Any:
        lo, hi, ax = prepared[i]
        solver.update(l=lo, u=hi, Ax=ax)
        res = solver.solve(raise_error=False)
        return res.x, res.y, res.info.status_val

    def converted(i: int) -> Any:
        qp = qps[i]
        solver.update(
            l=np.concatenate([qp.b, qp.lb]),
            u=np.concatenate([qp.b, qp.ub]),
            Ax=np.vstack([qp.J, ones]).T.ravel(),
        )
        res = solver.solve(raise_error=False)
        return res.x, res.y, res.info.status_val

    return [("OSQP update+solve", native), ("raw+conv", converted)]
