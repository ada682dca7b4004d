"""PIQP through its own persistent API: ``piqp.DenseSolver`` set up once per size, updated after.

The QP (2.10) is PIQP's ``min ½ xᵀPx + cᵀx  s.t.  A x = b,  x_l ≤ x ≤ x_u`` directly (no
inequality rows): ``P = W``, ``c = 0``, ``A = J``, ``x_l = lb``, ``x_u = ub``.  ``setup`` runs
once per (m, n); every later call is ``update(A=J, b=b, x_l=lb, x_u=ub)`` then ``solve()``, which
reuses PIQP's allocations and factorisation structure.  PIQP (a proximal interior-point method)
takes no primal or dual start: there is no warm start, only the skipped set-up.

Multipliers: PIQP's stationarity is ``P x + c + Aᵀy + z_bu − z_bl = 0`` (z_bl, z_bu ≥ 0), the
convention of :mod:`rr_toolkit.qp.problem`: ``lam = y``, ``z_box = z_bu − z_bl``.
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
    result_of,
    tier_settings,
)

__all__ = ["PIQPSolver", "raw_calls"]


class _Slot:
    """The persistent PIQP solver of one (m, n) and its Fortran-ordered J buffer."""

    __slots__ = ("backend", "J", "identity")

    def __init__(self, backend: Any, m: int, n: int) -> None:
        self.backend = backend
        self.J = np.empty((m, n), order="F")  # PIQP takes column-major matrices without a copy
        self.identity = True


def _update_and_solve(
    backend: Any, J: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray
) -> Any:
    """PIQP's two calls of one period (timed together as the backend call)."""
    backend.update(A=J, b=b, x_l=lb, x_u=ub)
    return backend.solve()


class PIQPSolver(DirectSolver):
    """PIQP (proximal interior point), dense, one persistent ``DenseSolver`` per (m, n).

    Settings: every setting is PIQP's own (``eps_abs``, ``eps_rel``, ``max_iter``,
    ``check_duality_gap``, ...), checked against ``piqp.DenseSolver().settings`` when the solver
    is built; PIQP's defaults apply otherwise (``eps_abs = 1e-8``, ``eps_rel = 1e-9``).  PIQP has
    no time limit setting (``max_iter``, default 250, bounds a solve) and no warm start: a
    ``warm_start`` result passed to :meth:`solve` is ignored.

    Timing: ``backend_time_s`` is ``setup`` (first call of a size), or ``update`` + ``solve``.
    Acceptance of an OPTIMAL answer: 10 × (``eps_abs`` + ``eps_rel``·max(1, ‖b‖∞)).

    Status: solved → optimal, max iterations → max_iter, primal infeasible → infeasible,
    anything else (dual infeasible, numerics, unsolved, invalid settings) → error.
    """

    name = "piqp"
    description = "PIQP proximal interior point, persistent DenseSolver per size (update)"
    requires = ("piqp",)
    install = "pip install piqp"
    trusted_results = True  # results built well formed here (BaseSolver.solve)
    defaults: ClassVar[dict[str, Any]] = {}
    own = ()
    #: PIQP's ``Status`` members by the Status they mean (any other: error).
    statuses: ClassVar[StatusNames] = {
        Status.OPTIMAL: ("PIQP_SOLVED",),
        Status.MAX_ITER: ("PIQP_MAX_ITER_REACHED",),
        Status.INFEASIBLE: ("PIQP_PRIMAL_INFEASIBLE",),
    }

    def validate(self) -> None:
        """Every setting is a PIQP setting of the right type (tried on a solver object)."""
        import piqp

        super().validate()
        self._piqp = piqp
        reference = piqp.DenseSolver().settings
        names = settings_of(reference)
        self._backend = self.backend_settings()
        check_backend_settings("piqp", self._backend, names)
        apply_checked("piqp", lambda k, v: setattr(reference, k, v), self._backend)
        self.check_tolerance = 10.0 * float(self._backend.get("eps_abs", reference.eps_abs))
        self.rel_tolerance = 10.0 * float(self._backend.get("eps_rel", reference.eps_rel))
        self._status = StatusTable(piqp.Status, self.statuses)

    @classmethod
    def tolerance_settings(cls, tolerance: float) -> dict[str, Any] | None:
        """The qpbenchmark PIQP settings (``eps_abs``, ``eps_rel = 0``, duality-gap tolerances).

        The same table as ``qpsolvers:piqp`` (:data:`~rr_toolkit.solvers.qpsolvers_.BACKENDS`).
        """
        return tier_settings("piqp", tolerance)

    def _setup(self, qp: VelocityQP) -> tuple[_Slot, Any]:
        backend = self._piqp.DenseSolver()
        for key, value in self._backend.items():
            setattr(backend.settings, key, value)
        slot = self.slots[(qp.m, qp.n)] = _Slot(backend, qp.m, qp.n)
        slot.J[...] = qp.J
        slot.identity = qp.W is None
        self.backend_call(
            backend.setup,
            np.asfortranarray(qp.P),
            np.zeros(qp.n),
            A=slot.J,
            b=qp.b,
            x_l=qp.lb,
            x_u=qp.ub,
        )
        return slot, self.backend_call(backend.solve)

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        """Update the solver of this size and solve (see the class docstring)."""
        del warm_start  # PIQP takes no starting point
        slot = self.slots.get((qp.m, qp.n))
        if slot is None:
            slot, raw = self._setup(qp)
        else:
            slot.J[...] = qp.J
            if qp.W is not None or not slot.identity:
                self.backend_call(slot.backend.update, P=np.asfortranarray(qp.P))
                slot.identity = qp.W is None
            raw = self.backend_call(_update_and_solve, slot.backend, slot.J, qp.b, qp.lb, qp.ub)
        res = slot.backend.result
        status = self._status[raw]
        # x and y are views into PIQP's workspace (the next solve overwrites them): copied.
        x, y = res.x.copy(), res.y.copy()
        return result_of(x, y, status, res.info.iter, res.z_bu - res.z_bl, raw)


def raw_calls(qps: Sequence[VelocityQP]) -> list[RawCall]:
    """The adapter's raw backend call(s), timed beside it by ``studies/bench_cycle.py``.

    PIQP ``DenseSolver.update`` + ``solve`` on a persistent solver (Fortran-ordered J), on
    inputs already in the library's format (prepared before timing), reading the answer the
    adapter reads; ``raw+conv`` (where listed) adds the conversion a direct user would write
    inside the loop.  Returns ``[(label, call(i))]``, ``call(i)`` solving ``qps[i]``.
    """
    import piqp

    n = qps[0].n
    J_f = [np.asfortranarray(qp.J) for qp in qps]
    solver = piqp.DenseSolver()
    qp0 = qps[0]
    solver.setup(np.eye(n, order="F"), np.zeros(n), J_f[0], qp0.b, None, None, None, qp0.lb, qp0.ub)

    def read() -> Any:
        res = solver.result
        return res.x, res.y, res.z_bu - res.z_bl, res.info.iter

    def native(i: int) -> Any:
        qp = qps[i]
        solver.update(A=J_f[i], b=qp.b, x_l=qp.lb, x_u=qp.ub)
        return solver.solve(), read()

    def converted(i: int) -> Any:
        qp = qps[i]
        solver.update(A=qp.J, b=qp.b, x_l=qp.lb, x_u=qp.ub)  # PIQP converts C-ordered J
        return solver.solve(), read()

    return [("DenseSolver.update+solve", native), ("raw+conv", converted)]
