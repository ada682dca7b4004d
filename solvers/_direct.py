"""What the direct adapters share (``daqp``, ``quadprog``, ``piqp``, ``clarabel``, ``highs``).

A *direct* adapter calls its backend library's own API, not qpsolvers, and keeps one backend
object per problem size (m, n) where the library has one, so a control loop pays for the set-up
once.  The per-call work is kept to what the library needs: reused buffers, one read of each
result field, dict look-ups for the status.  See ``studies/bench_cycle.py`` for the measured cost
of each adapter next to its raw backend call.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import numpy as np

from rr_toolkit.errors import InvalidInputError, UnknownNameError
from rr_toolkit.problem import VelocityQP
from rr_toolkit.result import SolveResult, Status
from rr_toolkit.solver import BaseSolver, check_setting

__all__ = [
    "DirectSolver",
    "apply_checked",
    "check_backend_settings",
    "inf_norm",
    "result_of",
    "seed_of",
    "tier_settings",
]


def inf_norm(v: np.ndarray) -> float:
    """``‖v‖∞`` of a short vector; for m ≤ 6 cheaper than ``np.abs(v).max()`` (one NumPy call)."""
    return max(map(abs, v.tolist()))


def check_backend_settings(
    solver: str, settings: Mapping[str, Any], reference: Mapping[str, Any]
) -> None:
    """Every key is a backend setting; numbers/flags/strings have the type of its default.

    ``reference`` maps the backend's setting names to their default values (read from the
    library itself, so the list cannot drift from the installed version).
    """
    for key, value in settings.items():
        if key not in reference:
            raise UnknownNameError(f"{solver} setting", key, sorted(reference))
        default = reference[key]
        if isinstance(default, (bool, int, float, str)):
            check_setting(solver, key, value, default)


def apply_checked(
    solver: str, apply: Callable[[str, Any], None], settings: Mapping[str, Any]
) -> None:
    """``apply(key, value)`` for each setting; a value the library refuses is InvalidInputError."""
    for key, value in settings.items():
        try:
            apply(key, value)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(
                f"setting {key!r} of solver {solver!r}: the backend refuses {value!r} ({exc})"
            ) from exc


def tier_settings(backend: str, tolerance: float) -> dict[str, Any]:
    """A backend's settings at a tolerance tier, from the one table of them.

    The table is :data:`~rr_toolkit.solvers.qpsolvers_.BACKENDS` (qpbenchmark's names), shared
    with the ``qpsolvers:<backend>`` adapters so a backend's tier settings are declared once.
    """
    from .qpsolvers_ import BACKENDS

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

    def acceptance_tolerance(self, qp: VelocityQP) -> float:
        """``check_tolerance + rel_tolerance · max(1, ‖b‖∞)`` (see the class docstring)."""
        if self.rel_tolerance == 0.0:
            return self.check_tolerance
        return self.check_tolerance + self.rel_tolerance * max(1.0, inf_norm(qp.b))

    def reset(self) -> None:
        """Drop every persistent backend object (and the state carried for warm starts)."""
        self.slots.clear()

    def validate(self) -> None:
        """Start with no backend object; adapters check their backend's settings here."""
        self.slots: dict[tuple[int, int], Any] = {}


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
