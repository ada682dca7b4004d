"""What the adapters that keep one persistent backend object per problem size share.

The OSQP and ProxSuite adapters (:mod:`rr_toolkit.solvers.osqp_`,
:mod:`rr_toolkit.solvers.proxsuite_`) keep a slot (the backend object and the last result it
produced) per ``(m, n)`` and accept an explicit ``warm_start`` result: both look a slot up the
same way and take the seed's ``u``, ``lam`` and ``z_box`` apart the same way.
"""

from __future__ import annotations

from typing import Protocol, TypeVar

import numpy as np

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status

__all__ = ["reusable_slot", "seed_multipliers", "seed_u", "usable"]


class _HasLast(Protocol):
    last: SolveResult | None


SlotT = TypeVar("SlotT", bound=_HasLast)


def usable(result: SolveResult | None) -> bool:
    """A previous result worth carrying: the backend said it solved (even if loosely)."""
    return result is not None and result.status in (Status.OPTIMAL, Status.INACCURATE)


def reusable_slot(
    slots: dict[tuple[int, int], SlotT], qp: VelocityQP, warm_start: bool
) -> SlotT | None:
    """The slot of ``qp``'s size to solve on, or ``None`` for a fresh set-up.

    ``None`` when warm starts are off, when no slot of that size exists yet, or when its last
    result is not :func:`usable` (a diverged iterate, e.g. after infeasibility, is no seed).
    """
    slot = slots.get((qp.m, qp.n)) if warm_start else None
    if slot is not None and not usable(slot.last):
        return None
    return slot


def seed_u(qp: VelocityQP, source: SolveResult) -> np.ndarray:
    """``source.u`` as a float array checked against ``qp``'s size.

    Raises:
        InvalidInputError: ``source.u`` is not of shape ``(qp.n,)``.
    """
    x = np.asarray(source.u, dtype=float)
    if x.shape != (qp.n,):
        raise InvalidInputError(
            f"warm_start result has u of shape {x.shape}, the QP needs ({qp.n},)"
        )
    return x


def seed_multipliers(
    qp: VelocityQP, source: SolveResult, x: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(lam, z_box)`` of ``source`` for the primal seed ``x``; zeros where not finite.

    A missing ``lam`` is zeros; a missing ``z_box`` is derived from ``lam`` at ``x``
    (:meth:`VelocityQP.box_multiplier`), or zeros when ``lam`` is missing too.
    """
    lam = np.zeros(qp.m) if source.lam is None else np.asarray(source.lam, dtype=float)
    if source.z_box is not None:
        z = np.asarray(source.z_box, dtype=float)
    elif source.lam is not None:
        z = qp.box_multiplier(x, lam)
    else:
        z = np.zeros(qp.n)
    if not (np.all(np.isfinite(lam)) and np.all(np.isfinite(z))):
        return np.zeros(qp.m), np.zeros(qp.n)
    return lam, z
