"""DAQP through its own persistent API: one ``daqp.Model`` per size, warm-started every period.

The QP (2.10) is handed to DAQP as ``min ½ uᵀWu  s.t.  lower ≤ [u; J u] ≤ upper`` with the first
n rows simple bounds (``upper = [ub; b]``, ``lower = [lb; b]``) and the last m rows equalities
(``sense = 5``).  ``Model.setup`` runs once per (m, n); every later call is
``Model.update(A=J, bupper=upper, blower=lower)`` then ``Model.solve()``.  Without ``sense`` in
``update`` the model keeps the working set (active constraints) of its previous solve: that is
DAQP's warm start from the previous period (its primal/dual start).

Multipliers: DAQP's ``info["lam"]`` satisfies ``W u + [I; J]ᵀ lam = 0`` (positive at an upper
bound), the convention of :mod:`rr_toolkit.qp.problem`: ``z_box = lam[:n]``, ``lam = lam[n:]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from rr_toolkit.qp.contract import BackendFailure
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status

from ._backend import RawCall
from ._direct import (
    DirectSolver,
    check_backend_settings,
    copy_and_stack,
    result_of,
    seed_of,
    tier_settings,
    writable,
)
from .osqp_ import TIME_LIMIT_S

__all__ = ["DAQPSolver", "raw_calls"]

#: DAQP's constraint-sense flags (``daqp.h``): ACTIVE, ACTIVE | LOWER, ACTIVE | IMMUTABLE.
_AT_UPPER, _AT_LOWER, _EQUALITY = 1, 3, 5

#: DAQP exit flags (see its documentation) → Status; any other flag is an error.
_STATUS = {
    1: Status.OPTIMAL,
    2: Status.INACCURATE,  # soft optimal: a soft constraint was relaxed (none are used here)
    -1: Status.INFEASIBLE,
    -4: Status.MAX_ITER,
}


class _Slot:
    """The persistent DAQP model of one (m, n) and its reused update buffers."""

    __slots__ = ("model", "J", "upper", "lower", "cold", "carry", "identity")

    def __init__(self, model: Any, m: int, n: int) -> None:
        self.model = model
        self.J = np.empty((m, n))  # writable: DAQP's Cython call refuses a VelocityQP's J
        self.upper = np.empty(n + m)
        self.lower = np.empty(n + m)
        self.cold = np.zeros(n + m, dtype=np.intc)  # no active bound: a cold start
        self.cold[n:] = _EQUALITY
        self.carry = False  # the model's working set is worth carrying (last solve optimal)
        self.identity = True  # the model's H is the identity


def _update_and_solve(
    model: Any, J: np.ndarray, upper: np.ndarray, lower: np.ndarray, sense: np.ndarray | None
) -> Any:
    """DAQP's two calls of one period (timed together as the backend call)."""
    model.update(A=J, bupper=upper, blower=lower, sense=sense)
    return model.solve()


class DAQPSolver(DirectSolver):
    """DAQP (dual active set), one persistent ``daqp.Model`` per (m, n), warm-started.

    Settings:
        warm_start: ``True`` (default): each solve starts from the working set (active bounds)
            of the previous one of the same size, unless that one was not optimal.  ``False``:
            every solve starts with no active bound (the same model, updated; DAQP keeps no
            other state between solves).
        time_limit: DAQP's own time limit [s], :data:`~rr_toolkit.solvers.osqp_.TIME_LIMIT_S`
            by default (DAQP's default is none); 0 = none.
        Any other setting (``primal_tol``, ``dual_tol``, ``iter_limit``, ``eps_prox``, ...) is
        DAQP's own, checked against ``daqp.Model().settings`` when the solver is built.

    A ``warm_start`` result passed to :meth:`solve` seeds the working set: the bounds its ``u``
    sits on are marked active (DAQP's ``sense`` flags).

    Timing: ``backend_time_s`` is ``Model.setup`` (first call of a size) and
    ``Model.update`` + ``Model.solve``.  Acceptance of an OPTIMAL answer: 10 × ``primal_tol``
    (DAQP's own, absolute, feasibility tolerance; 1e-6 by default).

    Status: exit flag 1 → optimal, 2 (soft optimal) → inaccurate, -1 → infeasible, -4
    (iteration limit) → max_iter, anything else (cycling, unbounded, time limit, ...) → error;
    the flag is ``extras["raw_status"]``.
    """

    name = "daqp"
    description = "DAQP dual active set, persistent daqp.Model per size, warm-started"
    requires = ("daqp",)
    install = "pip install daqp"
    trusted_results = True  # results built well formed here (BaseSolver.solve)
    defaults = {"warm_start": True, "time_limit": TIME_LIMIT_S}

    def validate(self) -> None:
        """Every backend setting is one of ``daqp.Model().settings``, of its type."""
        import daqp

        super().validate()
        self._daqp = daqp
        reference = daqp.Model().settings
        self._backend = self.backend_settings()
        check_backend_settings("daqp", self._backend, reference)
        primal_tol = self._backend.get("primal_tol", reference["primal_tol"])
        self.check_tolerance = 10.0 * float(primal_tol)
        self._warm = bool(self.settings["warm_start"])

    @classmethod
    def tolerance_settings(cls, tolerance: float) -> dict[str, Any] | None:
        """``primal_tol`` and ``dual_tol`` (qpbenchmark's DAQP settings)."""
        return tier_settings("daqp", tolerance)

    def _setup(self, qp: VelocityQP) -> _Slot:
        model = self._daqp.Model()
        slot = _Slot(model, qp.m, qp.n)
        self._fill(slot, qp)
        self.backend_call(setattr, model, "settings", self._backend)
        flag, _ = self.backend_call(
            model.setup,
            writable(qp.P),
            np.zeros(qp.n),
            slot.J,
            slot.upper,
            slot.lower,
            slot.cold,
        )
        if flag < 0:
            raise BackendFailure(f"daqp.Model.setup returned exit flag {flag}")
        slot.identity = qp.W is None
        self.slots[(qp.m, qp.n)] = slot
        return slot

    @staticmethod
    def _fill(slot: _Slot, qp: VelocityQP) -> None:
        copy_and_stack(qp.J, slot.J, qp.ub, qp.lb, slot.upper, qp.b, slot.lower)

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        """Update the model of this size and solve (see the class docstring)."""
        slot = self.slots.get((qp.m, qp.n))
        if slot is None:
            slot = self._setup(qp)
            sense = None if warm_start is None else self._sense(qp, warm_start, slot)
            if sense is not None:
                self.backend_call(slot.model.update, sense=sense)
            x, _, flag, info = self.backend_call(slot.model.solve)
        else:
            self._fill(slot, qp)
            if qp.W is not None or not slot.identity:
                self.backend_call(slot.model.update, H=writable(qp.P))
                slot.identity = qp.W is None
            if warm_start is not None:
                sense = self._sense(qp, warm_start, slot)
            else:
                sense = None if slot.carry else slot.cold
            x, _, flag, info = self.backend_call(
                _update_and_solve, slot.model, slot.J, slot.upper, slot.lower, sense
            )
        status = _STATUS.get(flag, Status.ERROR)
        slot.carry = self._warm and status is Status.OPTIMAL
        lam = info["lam"]
        n = qp.n
        return result_of(x, lam[n:], status, info["iterations"], lam[:n], flag)

    @staticmethod
    def _sense(qp: VelocityQP, source: SolveResult, slot: _Slot) -> np.ndarray:
        """DAQP ``sense`` flags with the bounds ``source.u`` sits on marked active."""
        sense = slot.cold.copy()
        u = seed_of(qp, source)
        if u is not None:
            n = qp.n
            scale = 1e-9 * np.maximum(1.0, np.abs(u))
            sense[:n][u >= qp.ub - scale] = _AT_UPPER
            sense[:n][u <= qp.lb + scale] = _AT_LOWER
        return sense


def raw_calls(qps: Sequence[VelocityQP]) -> list[RawCall]:
    """The adapter's raw backend call(s), timed beside it by ``studies/bench_cycle.py``.

    DAQP ``Model.update`` + ``Model.solve`` on a persistent ``Model``, the adapter's
    ``time_limit``, on inputs already in the library's format (prepared before timing), reading
    the answer the adapter reads; ``raw+conv`` (where listed) adds the conversion a direct user
    would write inside the loop.  Returns ``[(label, call(i))]``, ``call(i)`` solving
    ``qps[i]``.
    """
    import daqp

    n, m = qps[0].n, qps[0].m
    sense = np.zeros(n + m, dtype=np.intc)
    sense[n:] = 5  # equality rows
    upper = [np.concatenate([qp.ub, qp.b]) for qp in qps]
    lower = [np.concatenate([qp.lb, qp.b]) for qp in qps]
    # DAQP's Cython interface refuses read-only buffers, and a VelocityQP's are read-only: a
    # direct user's J is their own writable array, so writable copies are prepared here.
    jacobians = [np.array(qp.J) for qp in qps]
    model = daqp.Model()
    model.setup(np.eye(n), np.zeros(n), jacobians[0], upper[0], lower[0], sense)
    model.settings = {"time_limit": DAQPSolver().settings["time_limit"]}
    H, f = np.eye(n), np.zeros(n)

    def native(i: int) -> Any:
        model.update(A=jacobians[i], bupper=upper[i], blower=lower[i])
        x, _, flag, info = model.solve()
        return x, info["lam"], flag

    def converted(i: int) -> Any:
        qp = qps[i]
        up, lo = np.concatenate([qp.ub, qp.b]), np.concatenate([qp.lb, qp.b])
        model.update(A=jacobians[i], bupper=up, blower=lo)
        x, _, flag, info = model.solve()
        return x, info["lam"], flag

    def one_shot(i: int) -> Any:
        qp = qps[i]
        up, lo = np.concatenate([qp.ub, qp.b]), np.concatenate([qp.lb, qp.b])
        x, _, flag, info = daqp.solve(H, f, jacobians[i], up, lo, sense)
        return x, info["lam"], flag

    return [
        ("Model.update+solve", native),
        ("raw+conv", converted),
        ("daqp.solve one-shot+conv", one_shot),
    ]
