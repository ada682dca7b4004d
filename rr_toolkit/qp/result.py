"""What a solver returns: :class:`SolveResult` and its :class:`Status`."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rr_toolkit.core._validation import FLOAT64
from rr_toolkit.core.errors import InvalidInputError

__all__ = ["MalformedResultError", "SolveResult", "Status", "malformed"]


class MalformedResultError(InvalidInputError):
    """A :class:`SolveResult` built with a status or a u of the wrong type.

    The status is not a :class:`Status` member, or u is not an array of real numbers; raised
    inside a solve, :meth:`~rr_toolkit.BaseSolver.solve` turns it into status ``ERROR``.
    """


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
    ``tests/qp/test_contract.py``):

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
        lam: equality multiplier, shape (m,), with the convention of :mod:`rr_toolkit.qp.problem`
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

    **Strict types**: ``status`` must be a :class:`Status` member (not the int 1, not the
    string ``"optimal"``, which compares equal to ``Status.OPTIMAL``) and ``u`` a NumPy array
    of real numbers (integer or float arrays are converted to float64; complex, boolean,
    string or object arrays, lists and ``None`` are refused): anything else is a
    :class:`MalformedResultError` (an :class:`~rr_toolkit.core.errors.InvalidInputError`) at
    construction, which :meth:`~rr_toolkit.BaseSolver.solve` turns into status ``ERROR``.
    Fields assigned later are checked where a result crosses a boundary (:func:`malformed`,
    called by :meth:`~rr_toolkit.BaseSolver.solve` and the controller): a malformed result
    becomes status ``ERROR`` with the reason, its answer is never applied.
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

    def __post_init__(self) -> None:
        if type(self.status) is not Status:
            raise MalformedResultError(_status_defect(self.status))
        u = self.u
        if type(u) is not np.ndarray or u.dtype is not FLOAT64:
            if not (isinstance(u, np.ndarray) and u.dtype.kind in "iuf"):
                raise MalformedResultError(_vector_defect("u", u))
            self.u = np.asarray(u, dtype=FLOAT64)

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


def _status_defect(status: Any) -> str:
    valid = ", ".join(f"Status.{member.name}" for member in Status)
    return f"status must be a Status member ({valid}), got {status!r}"


def _vector_defect(name: str, value: Any) -> str:
    if isinstance(value, np.ndarray):
        what = f"an array of dtype {value.dtype}"
    else:
        what = f"{type(value).__name__} {value!r}"[:120]
    return f"{name} must be a NumPy array of real floats, got {what}"


def malformed(result: Any, n: int, m: int | None = None) -> str | None:
    """Why ``result`` is not a well-formed answer to a QP with n variables (m rows), or None.

    Well formed: a :class:`SolveResult` whose ``status`` is a :class:`Status` member, whose
    ``u`` is a float64 vector of shape (n,), and whose ``lam`` / ``z_box`` are ``None`` or
    real float vectors (of shape (m,) / (n,)).  Cheap (type and shape tests only): called on
    every result at the solver boundary.
    """
    if not isinstance(result, SolveResult):
        return f"solve() returned {type(result).__name__}, not a SolveResult"
    u, lam, z_box = result.u, result.lam, result.z_box
    if (  # the common case in one expression: a few type tests, no allocation but a tuple
        type(result.status) is Status
        and type(u) is np.ndarray
        and u.dtype is FLOAT64
        and u.shape == (n,)
        and (lam is None or (type(lam) is np.ndarray and lam.dtype.kind == "f" and lam.ndim == 1))
        and (z_box is None or (type(z_box) is np.ndarray and z_box.shape == (n,)))
        and (m is None or lam is None or lam.shape[0] == m)
    ):
        return None
    return _defect(result, n, m)


def _defect(result: SolveResult, n: int, m: int | None) -> str:
    """The reason :func:`malformed` found (its slow side, for a result that fails)."""
    if type(result.status) is not Status:
        return _status_defect(result.status)
    u = result.u
    if type(u) is not np.ndarray or u.dtype is not FLOAT64:
        return _vector_defect("u", u)
    if u.shape != (n,):
        return f"u has shape {u.shape}, the QP has n = {n}"
    for name, value, size in (("lam", result.lam, m), ("z_box", result.z_box, n)):
        if value is None:
            continue
        if not (isinstance(value, np.ndarray) and value.dtype.kind == "f"):
            return _vector_defect(name, value)
        if value.ndim != 1 or (size is not None and value.shape[0] != size):
            return f"{name} has shape {value.shape}, expected ({size},)"
    return "lam or z_box is not a real float vector"
