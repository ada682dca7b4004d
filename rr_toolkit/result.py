"""What a solver returns: :class:`SolveResult` and its :class:`Status`."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["SolveResult", "Status"]


class Status(str, enum.Enum):
    """Outcome of one solve, as the backend reported it (mapped to a common vocabulary)."""

    OPTIMAL = "optimal"  #: solved to the solver's tolerance
    INACCURATE = "inaccurate"  #: the backend says solved, but to a looser tolerance
    INFEASIBLE = "infeasible"  #: the backend proved (or reports) J u = b has no solution in Ω
    MAX_ITER = "max_iter"  #: iteration or step cap reached before the tolerance
    ERROR = "error"  #: the backend failed or returned garbage (NaN, no solution)

    def __str__(self) -> str:
        return self.value


@dataclass
class SolveResult:
    """One solve of a :class:`~rr_toolkit.VelocityQP`.

    **The timing contract** (the same for every solver, plugins included; held by
    ``tests/test_contract.py``):

    * ``solve_time_s`` is the whole ``solver.solve(qp)`` call as a control cycle pays for it,
      from the :class:`~rr_toolkit.VelocityQP` to this returned result: data conversion, set-up
      or update of the backend, the backend's solve, reading its answer, deciding the status
      (the QP's own checks of an optimal answer included).  :class:`~rr_toolkit.BaseSolver`
      measures it around the adapter's ``_solve``, so no adapter can time a different boundary.
    * ``backend_time_s`` is the part of it spent in the backend library's own calls (set-up,
      update and solve), timed the same way in every adapter with
      :meth:`~rr_toolkit.BaseSolver.backend_call`; for the toolkit's own solvers (``exact``,
      ``rnn``, the JMPI/DLS baselines) it is their numerical kernel.
      ``0 < backend_time_s <= solve_time_s`` always; the difference is interface cost.

    Attributes:
        u: joint velocities [rad/s], shape (n,); NaN-filled when the backend returned nothing.
        lam: equality multiplier, shape (m,), with the convention of :mod:`rr_toolkit.problem`
            (``W u + Jᵀ lam + z_box = 0``; for W = I, ``u = P_Ω(−Jᵀ lam)``, the RNN's λ).
            ``None`` when the method has no multiplier (the JMPI/DLS baselines).
        status: :class:`Status`.  ``OPTIMAL`` only when the answer also passes the QP's own
            checks (equality residual and box violation within the solver's acceptance
            tolerance); a backend that says "solved" to an answer failing them gets ``ERROR``
            with the reason in ``extras["check_failed"]``.
        iterations: the backend's iteration count (RNN: integration steps); 0 if not reported.
        solve_time_s: the whole call [s] (see above).
        backend_time_s: the backend library's own calls within it [s] (see above).
        z_box: box multipliers if the backend gives them (positive at the upper bound).
        extras: backend-specific outputs (raw status string, fallback flags, ...).
        residuals: ``(equality residual, box violation)`` of ``u`` [m/s, rad/s] when
            :meth:`~rr_toolkit.BaseSolver.solve` checked an optimal answer (``None``
            otherwise): computed once, reused by the controller.
    """

    u: np.ndarray
    lam: np.ndarray | None
    status: Status
    iterations: int = 0
    solve_time_s: float = 0.0
    z_box: np.ndarray | None = None
    extras: dict[str, Any] = field(default_factory=dict)
    backend_time_s: float = 0.0
    residuals: tuple[float, float] | None = None

    @property
    def ok(self) -> bool:
        """True when the solver reports an optimal solution."""
        return self.status is Status.OPTIMAL

    @property
    def solve_time_us(self) -> float:
        """:attr:`solve_time_s` in microseconds."""
        return self.solve_time_s * 1e6

    @property
    def backend_time_us(self) -> float:
        """:attr:`backend_time_s` in microseconds."""
        return self.backend_time_s * 1e6

    @classmethod
    def failed(cls, n: int, status: Status, **extras: Any) -> SolveResult:
        """A result with no solution (NaN u, shape (n,)) and the given status."""
        return cls(np.full(n, np.nan), None, status, extras=dict(extras))
