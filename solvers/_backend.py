"""What the adapters read from a backend library's own objects: status codes and settings.

Each adapter of a library with a status enum (OSQP, ProxSuite, Clarabel, HiGHS, PIQP)
declares, as a class constant, which members of that enum mean which
:class:`~rr_toolkit.qp.result.Status`, by name (so the class does not import the backend);
:class:`StatusTable` resolves the names when the solver is built.  Adapters that check their
settings against the library's settings object read its defaults with :func:`settings_of`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from rr_toolkit.qp.result import Status

__all__ = [
    "ITERATION_BOUND_S",
    "RawCall",
    "StatusNames",
    "StatusTable",
    "iteration_budget",
    "proxqp_caps",
    "settings_of",
]

#: One raw backend call of an adapter's ``raw_calls``: (its label, ``call(i)`` solving QP i).
#: ``studies/bench_cycle.py`` times them beside the adapter, the reference of its ratio.
RawCall = tuple[str, Callable[[int], Any]]

#: Status -> the names of the backend's status-enum members that mean it.
StatusNames = Mapping[Status, tuple[str, ...]]


class StatusTable(dict[Any, Status]):
    """``table[code]``: the :class:`Status` of a backend status code; an unlisted code is ERROR.

    Built from the backend's enum and the adapter's :data:`StatusNames` (a member the
    installed library lacks is an AttributeError when the solver is built, not a silent
    error status).  A plain dict look-up per solve.
    """

    def __init__(self, enum: Any, names: StatusNames) -> None:
        super().__init__(
            (getattr(enum, member), status)
            for status, members in names.items()
            for member in members
        )

    def __missing__(self, code: Any) -> Status:
        """Any code the table does not list: the backend failed (:attr:`Status.ERROR`)."""
        return Status.ERROR


def settings_of(reference: Any) -> dict[str, Any]:
    """The public attributes of a backend's settings object: setting name -> default value."""
    return {k: getattr(reference, k) for k in dir(reference) if not k.startswith("_")}


#: A generous bound on one iteration of an iterative backend on the small dense QPs here
#: (n + m <= 9) [s]: ProxQP's inner iterations measured 4-9 µs on a 2-core x86-64 (ProxSuite
#: 0.7, infeasible lb = ub QPs), 20 µs leaves room for a loaded machine.  It grows with the
#: square of n + m (the dense KKT solves of one iteration).
ITERATION_BOUND_S = 20e-6


def iteration_budget(
    time_limit_s: float, n: int, m: int, per_iteration_s: float = ITERATION_BOUND_S
) -> int:
    """Iterations that fit in ``time_limit_s`` at ``per_iteration_s`` each (>= 1).

    For a backend without a time limit of its own: its iteration caps are derived from this
    budget so that a solve that never converges (an infeasible or degenerate QP) still ends
    within the time limit.  ``per_iteration_s`` bounds one iteration at n + m <= 9
    (:data:`ITERATION_BOUND_S` by default; a backend whose iterations cost more passes its own).
    """
    per_iteration = per_iteration_s * max(1.0, ((n + m) / 9.0) ** 2)
    return max(1, int(time_limit_s / per_iteration))


def proxqp_caps(time_limit_s: float, n: int, m: int) -> tuple[int, int]:
    """ProxQP's ``(max_iter, max_iter_in)`` for ``time_limit_s``: at most ProxQP's defaults.

    ProxQP nests up to ``max_iter_in`` inner iterations in each of ``max_iter`` outer ones, so
    a solve that never converges costs up to ``max_iter·(max_iter_in + 1)`` iterations; with
    its defaults (10 000, 1 500) an infeasible lb = ub QP took 7.1 M iterations (20 s).  Both
    caps are cut so that the product fits :func:`iteration_budget`: 0.2 s at n + m = 9 gives
    (99, 100); the QP family's solves take at most 22 iterations.
    """
    budget = iteration_budget(time_limit_s, n, m)
    inner = min(1500, max(10, budget // 100))
    return min(10_000, max(1, budget // (inner + 1))), inner
