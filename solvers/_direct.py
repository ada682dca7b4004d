"""What the direct adapters share (``daqp``, ``quadprog``, ``piqp``, ``clarabel``, ``highs``).

A *direct* adapter calls its backend library's own API, not qpsolvers, and keeps one backend
object per problem size (m, n) where the library has one, so a control loop pays for the set-up
once.  The per-call work is kept to what the library needs: reused buffers, one read of each
result field, dict look-ups for the status.  See ``studies/bench_cycle.py`` for the measured cost
of each adapter next to its raw backend call.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, ClassVar, TypeVar

import numpy as np

from rr_toolkit.core.compiled import compiled
from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status
from rr_toolkit.qp.solver_settings import INT32_MAX, check_numeric_name, check_setting

from ._qpsolvers_table import BACKENDS

__all__ = [
    "DirectSolver",
    "apply_checked",
    "check_backend_settings",
    "columns_and_rhs",
    "copy_and_stack",
    "inf_norm",
    "result_of",
    "seed_of",
    "split_multipliers",
    "stack_bounds",
    "tier_settings",
    "writable",
]

_SlotT = TypeVar("_SlotT")

# ------------------------------------------------------------------ compiled buffer kernels
# One compiled call instead of three to six NumPy calls (0.3-1.3 µs each here) per solve:
# the inputs of a backend written into an adapter's reused buffers.  Each has the NumPy
# reference it equals (tests/solvers/test_direct_adapters.py).


def _stack_loop(
    first: np.ndarray, second: np.ndarray, out_a: np.ndarray, tail: np.ndarray, out_b: np.ndarray
) -> bool:
    """``out_a = [first; tail]``, ``out_b = [second; tail]``; True if every entry is finite."""
    n = first.shape[0]
    finite = True
    for j in range(n):
        out_a[j] = first[j]
        out_b[j] = second[j]
        if not (abs(first[j]) < np.inf and abs(second[j]) < np.inf):
            finite = False
    for i in range(tail.shape[0]):
        out_a[n + i] = tail[i]
        out_b[n + i] = tail[i]
    return finite


def stack_bounds(
    ub: np.ndarray, lb: np.ndarray, upper: np.ndarray, b: np.ndarray, lower: np.ndarray
) -> bool:
    """``upper = [ub; b]``, ``lower = [lb; b]`` in place (compiled); True if the bounds are finite.

    Reference: ``upper[:n] = ub; upper[n:] = b; lower[:n] = lb; lower[n:] = b``.
    """
    return bool(compiled("direct_stack_bounds", _stack_loop)(ub, lb, upper, b, lower))


def _copy_stack_loop(
    J: np.ndarray,
    J_out: np.ndarray,
    first: np.ndarray,
    second: np.ndarray,
    out_a: np.ndarray,
    tail: np.ndarray,
    out_b: np.ndarray,
) -> bool:
    m, n = J.shape
    for i in range(m):
        for j in range(n):
            J_out[i, j] = J[i, j]
    n = first.shape[0]
    finite = True
    for j in range(n):
        out_a[j] = first[j]
        out_b[j] = second[j]
        if not (abs(first[j]) < np.inf and abs(second[j]) < np.inf):
            finite = False
    for i in range(tail.shape[0]):
        out_a[n + i] = tail[i]
        out_b[n + i] = tail[i]
    return finite


def copy_and_stack(
    J: np.ndarray,
    J_out: np.ndarray,
    ub: np.ndarray,
    lb: np.ndarray,
    upper: np.ndarray,
    b: np.ndarray,
    lower: np.ndarray,
) -> bool:
    """``J_out[...] = J`` and :func:`stack_bounds` in one compiled call; True if bounds finite.

    For DAQP, whose Cython interface refuses a read-only J (a VelocityQP's): one writable
    buffer per size instead of a copy per call.  Reference: ``J_out[...] = J`` then
    :func:`stack_bounds`.
    """
    kernel = compiled("direct_copy_stack", _copy_stack_loop)
    return bool(kernel(J, J_out, ub, lb, upper, b, lower))


def _columns_rhs_loop(
    J: np.ndarray,
    b: np.ndarray,
    ub: np.ndarray,
    lb: np.ndarray,
    columns: np.ndarray,
    rhs: np.ndarray,
    sign: float,
) -> bool:
    m, n = J.shape
    finite = True
    for j in range(n):
        for i in range(m):
            columns[j, i] = J[i, j]
    for i in range(m):
        rhs[i] = b[i]
    for j in range(n):
        rhs[m + j] = sign * ub[j]
        rhs[m + n + j] = -sign * lb[j]
        if not (abs(ub[j]) < np.inf and abs(lb[j]) < np.inf):
            finite = False
    return finite


def columns_and_rhs(
    qp: VelocityQP, columns: np.ndarray, rhs: np.ndarray, upper_sign: float
) -> bool:
    """``columns[:, :m] = Jᵀ`` and ``rhs = [b; s·ub; −s·lb]`` in place (compiled).

    ``s = upper_sign`` (+1: Clarabel's ``[b; ub; −lb]``, −1: quadprog's ``[b; −ub; lb]``).
    ``columns`` is an (n, ≥ m) view whose first m columns receive Jᵀ.  True if the bounds
    are finite.  Reference: ``columns[...] = J.T; rhs[:m] = b; rhs[m:m+n] = s·ub;
    rhs[m+n:] = −s·lb``.
    """
    kernel = compiled("direct_columns_rhs", _columns_rhs_loop)
    return bool(kernel(qp.J, qp.b, qp.ub, qp.lb, columns, rhs, upper_sign))


def _split_loop(z: np.ndarray, m: int, n: int, sign: float) -> tuple[np.ndarray, np.ndarray]:
    lam = np.empty(m)
    box = np.empty(n)
    for i in range(m):
        lam[i] = sign * z[i]
    for j in range(n):
        box[j] = z[m + j] - z[m + n + j]
    return lam, box


def split_multipliers(z: np.ndarray, m: int, n: int, sign: float) -> tuple[np.ndarray, np.ndarray]:
    """``(sign·z[:m], z[m:m+n] − z[m+n:m+2n])``: equality and box multipliers (compiled).

    For backends whose constraint rows are ``[J; upper bounds; lower bounds]``.
    """
    return compiled("direct_split", _split_loop)(z, m, n, sign)


def writable(array: np.ndarray) -> np.ndarray:
    """``array`` itself if writable, else a copy (for DAQP's and quadprog's Cython calls).

    Their typed memoryviews refuse read-only buffers; a VelocityQP's arrays are frozen, the
    controller's per-cycle J is not (its hot path pays one flag test, no copy).
    """
    return array if array.flags.writeable else array.copy()


def inf_norm(v: np.ndarray) -> float:
    """``‖v‖∞`` of a short vector; for m ≤ 6 cheaper than ``np.abs(v).max()`` (one NumPy call)."""
    return max(map(abs, v.tolist()))


def check_backend_settings(
    solver: str,
    settings: Mapping[str, Any],
    reference: Mapping[str, Any],
    *,
    int_max: int = INT32_MAX,
) -> None:
    """Every key is a backend setting; numbers/flags/strings have the type of its default.

    ``reference`` maps the backend's setting names to their default values (read from the
    library itself, so the list cannot drift from the installed version).  Ranges are the
    shared rules of :func:`~rr_toolkit.qp.solver_settings.check_numeric_name`; integers up to
    ``int_max`` (a C ``int`` by default).
    """
    for key, value in settings.items():
        if key not in reference:
            raise UnknownNameError(f"{solver} setting", key, sorted(reference))
        default = reference[key]
        if isinstance(default, (bool, int, float, str)):
            check_setting(solver, key, value, default, int_max=int_max)
        else:
            check_numeric_name(solver, key, value, int_max=int_max)


def apply_checked(
    solver: str, apply: Callable[[str, Any], None], settings: Mapping[str, Any]
) -> None:
    """``apply(key, value)`` for each setting; a value the library refuses is InvalidInputError."""
    for key, value in settings.items():
        try:
            apply(key, value)
        except (TypeError, ValueError, OverflowError) as exc:
            raise InvalidInputError(
                f"setting {key!r} of solver {solver!r}: the backend refuses {value!r} ({exc})"
            ) from exc


def tier_settings(backend: str, tolerance: float) -> dict[str, Any]:
    """A backend's settings at a tolerance tier, from the one table of them.

    The table is :data:`~rr_toolkit.solvers._qpsolvers_table.BACKENDS` (qpbenchmark's names),
    shared with the ``qpsolvers:<backend>`` adapters so a backend's tier settings are declared once.
    """
    make = BACKENDS[backend].tolerance
    if make is None:
        raise InvalidInputError(f"backend {backend!r} has no tolerance setting")
    return make(tolerance)


def seed_of(qp: VelocityQP, source: SolveResult) -> np.ndarray | None:
    """The primal ``u`` of an explicit warm-start result, or ``None`` if it has no usable one."""
    u = np.asarray(source.u, dtype=float)
    if u.shape != (qp.n,):
        raise InvalidInputError(
            f"warm_start result has u of shape {u.shape}, the QP needs ({qp.n},)"
        )
    return u if bool(np.isfinite(u).all()) else None


class DirectSolver(BaseSolver):
    """Base of the direct adapters: per-size backend objects, passthrough settings, tolerance.

    ``own`` lists the settings the adapter itself reads (the others go to the backend).  The
    acceptance tolerance of an OPTIMAL answer is ``check_tolerance + rel_tolerance · max(1,
    ‖b‖∞)``; each adapter sets both from its backend's tolerance settings in ``validate``.
    """

    passthrough = True
    own: ClassVar[tuple[str, ...]] = ("warm_start",)
    #: Part of the acceptance tolerance relative to ``max(1, ‖b‖∞)`` (0: absolute only).
    rel_tolerance: float = 0.0

    def backend_settings(self) -> dict[str, Any]:
        """The settings handed to the backend (every setting not in ``own``)."""
        return {k: v for k, v in self.settings.items() if k not in self.own}

    def acceptance_terms(self) -> tuple[float, float, float]:
        """``check_tolerance + rel_tolerance · max(1, ‖b‖∞)`` (see the class docstring)."""
        return self.check_tolerance, self.rel_tolerance, 1.0

    def reset(self) -> None:
        """Drop every persistent backend object (and the state carried for warm starts)."""
        self.slots.clear()

    def validate(self) -> None:
        """Start with no backend object; adapters check their backend's settings here."""
        self.slots: dict[tuple[int, int], Any] = {}

    def buffer_slot(self, qp: VelocityQP, make: Callable[[int, int], _SlotT]) -> _SlotT:
        """The slot of ``qp``'s size (m, n), made by ``make(m, n)`` when first asked for."""
        key = (qp.m, qp.n)
        slot: _SlotT | None = self.slots.get(key)
        if slot is None:
            slot = self.slots[key] = make(qp.m, qp.n)
        return slot


def result_of(
    u: np.ndarray,
    lam: np.ndarray | None,
    status: Status,
    iterations: int,
    z_box: np.ndarray | None,
    raw_status: Any,
) -> SolveResult:
    """A :class:`SolveResult` with the backend's raw status in ``extras["raw_status"]``."""
    return SolveResult(u, lam, status, iterations, z_box=z_box, extras={"raw_status": raw_status})
