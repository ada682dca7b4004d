"""The fallback policies: what replaces u when a discrete solver returns no usable answer.

One policy for every discrete solver (SPEC §1), chosen by ``ControllerConfig.fallback``:
``least_squares`` (the default; damped near singularities, :func:`fallback_damping`),
``box_least_squares``, ``task_scaling`` and ``zero``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from rr_toolkit.qp.kernels import box_least_squares, regularised_box_least_squares
from rr_toolkit.qp.problem import VelocityQP

__all__ = [
    "FALLBACK_POINT",
    "FALLBACK_POLICIES",
    "damped_box_least_squares",
    "fallback_damping",
]

#: ``extras`` key of a solver result holding a box least-squares point the solver computed
#: anyway (the ``exact`` solver's infeasibility test): the ``least_squares`` fallback reuses it
#: instead of solving again, so an infeasible cycle costs about what a feasible one does.
FALLBACK_POINT = "least_squares_u"


def _fallback_box_least_squares(qp: VelocityQP, hint: np.ndarray | None = None) -> np.ndarray:
    """Lexicographic: u ∈ Ω minimising ‖Ĵu − b₀‖, then the least ‖u‖ among those (exact, slow)."""
    del hint
    return box_least_squares(qp)


def _fallback_least_squares(qp: VelocityQP, hint: np.ndarray | None = None) -> np.ndarray:
    """Box least squares on the task, lightly regularised: ``min ‖Ĵu − b₀‖² + δ‖u‖²`` over Ω.

    δ = 1e-8‖Ĵ‖²_F/m (:func:`~rr_toolkit.qp.kernels.regularised_box_least_squares`); the
    exact lexicographic :func:`~rr_toolkit.qp.kernels.box_least_squares` if its check fails.
    ``hint`` is that same point when the solver computed it already (``FALLBACK_POINT``).
    """
    if hint is not None:
        return hint
    u = regularised_box_least_squares(qp.J, qp.b, qp.lb, qp.ub)
    return box_least_squares(qp) if u is None else u


def fallback_damping(J: np.ndarray, sigma_min_m: float, damping_max: float) -> float:
    """λ² of the damped fallback: ``λ_max² (1 − (σ_min/ε)²)`` if σ_min(Ĵ) < ε, else 0.

    The classic rule (Nakamura & Hanafusa; Chiaverini): damping grows smoothly from 0 at
    σ_min = ε to λ_max² at a singularity; a well-conditioned Ĵ (σ_min ≥ ε) is left
    undamped, so the fallback there is exactly :func:`_fallback_least_squares`.  ε and λ_max
    are in Ĵ's units (m/rad for the position rows).
    """
    if damping_max <= 0.0 or sigma_min_m <= 0.0:
        return 0.0
    sigma = float(np.linalg.svd(J, compute_uv=False)[-1])
    if sigma >= sigma_min_m:
        return 0.0
    return damping_max**2 * (1.0 - (sigma / sigma_min_m) ** 2)


def damped_box_least_squares(qp: VelocityQP, damping: float) -> np.ndarray | None:
    """``argmin_{u∈Ω} ‖Ĵu − b₀‖² + λ²‖u‖²`` (λ² = ``damping`` > 0), or ``None`` if not solved.

    A strictly convex box QP (Hessian ĴᵀĴ + λ²I) by the compiled active set of
    :func:`rr_toolkit.qp.boxqp.box_qp`; finite bounds only (else ``None``).
    """
    from rr_toolkit.qp.boxqp import box_qp

    if not (np.isfinite(qp.lb).all() and np.isfinite(qp.ub).all()):
        return None
    H = qp.J.T @ qp.J + damping * np.eye(qp.n)
    u, residual, _ = box_qp(H, -(qp.J.T @ qp.b), qp.lb, qp.ub)
    if not math.isfinite(residual) or residual > 1e-9 * (1.0 + float(np.max(np.abs(H)))):
        return None
    return np.minimum(np.maximum(u, qp.lb), qp.ub)


def _fallback_task_scaling(qp: VelocityQP, hint: np.ndarray | None = None) -> np.ndarray:
    """Largest s in [0, 1] with s·b₀ reachable in Ω (bisection), then the QP's optimum at s·b₀.

    Reachability of s·b₀ is decided by the regularised box least-squares residual (a point
    with ‖Ĵu − s b₀‖ at round-off level exists); the optimum at the largest such s is
    :func:`~rr_toolkit.qp.kernels.box_least_squares`, which is the optimum of (2.10) for a
    feasible right-hand side.  Needs 0 ∈ Ω (else: the lexicographic box least squares).
    """
    del hint
    if not (np.all(qp.lb <= 0) and np.all(qp.ub >= 0)):
        return box_least_squares(qp)
    low, high = 0.0, 1.0
    scale = 1e-9 * (1.0 + float(np.max(np.abs(qp.b))))
    for _ in range(30):
        mid = 0.5 * (low + high)
        u = regularised_box_least_squares(qp.J, mid * qp.b, qp.lb, qp.ub)
        if u is not None and float(np.max(np.abs(qp.J @ u - mid * qp.b))) <= scale:
            low = mid
        else:
            high = mid
    return box_least_squares(VelocityQP.trusted(qp.J, low * qp.b, qp.lb, qp.ub, qp.W))


def _fallback_zero(qp: VelocityQP, hint: np.ndarray | None = None) -> np.ndarray:
    """Stop: u = P_Ω(0)."""
    del hint
    return qp.project(np.zeros(qp.n))


#: Fallback policies for cycles a discrete solver cannot solve (name -> function of the QP and
#: of the solver's least-squares point if it has one).
FALLBACK_POLICIES: dict[str, Callable[[VelocityQP, np.ndarray | None], np.ndarray]] = {
    "least_squares": _fallback_least_squares,
    "box_least_squares": _fallback_box_least_squares,
    "task_scaling": _fallback_task_scaling,
    "zero": _fallback_zero,
}
