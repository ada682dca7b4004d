"""Shared numerical kernels of the box-constrained QP class (2.10), used by solvers and the core.

``min ½ uᵀWu  s.t.  J u = b,  lb ≤ u ≤ ub`` with small m, n.  What lives here is what more than
one part of the toolkit needs, written once:

* :func:`support` — the support function ``max_{u∈Ω} dᵀJu`` of the box image JΩ, and
  :func:`infeasibility_margin` / :func:`infeasibility_certificate`: a direction d with
  ``dᵀb > max_{u∈Ω} dᵀJu`` proves that no u ∈ Ω solves ``J u = b`` (the certificates of the
  ``exact`` solver, of the JMPI/DLS baselines and of the seeded infeasible QP family);
* :func:`regularised_box_least_squares` — ``argmin_{u∈Ω} ½‖Ju − b‖² + ½δ‖u‖²``, the
  controller's default fallback point and the ``exact`` solver's cheap infeasibility test;
* :func:`box_least_squares` — the lexicographic box least squares (minimal residual, then least
  norm), exact, slower; the reference fallback, and the optimum of (2.10) when it is feasible;
* the globalised dual Newton and primal active-set methods these are built from.

The functions on raw arrays take them as a :class:`~rr_toolkit.VelocityQP` holds them (J of
shape (m, n), b and d of m entries, lb and ub of n) and do not check their shapes: the compiled
ones index by them.  Build a :class:`~rr_toolkit.VelocityQP` (which checks) to be safe.
"""

from __future__ import annotations

import numpy as np

from rr_toolkit.qp.boxqp import regularised_least_squares
from rr_toolkit.qp.problem import VelocityQP

__all__ = [
    "LS_REGULARISATION",
    "box_least_squares",
    "dual_newton",
    "infeasibility_certificate",
    "infeasibility_margin",
    "infeasibility_margin_arrays",
    "infeasibility_margin_compiled",
    "primal_active_set",
    "regularised_box_least_squares",
    "regularised_box_least_squares_reference",
    "support",
]

_PIVOT_RTOL = 1e-12  # smallest Cholesky pivot (relative to its diagonal) accepted


def support(J: np.ndarray, lb: np.ndarray, ub: np.ndarray, d: np.ndarray) -> float:
    """``max_{u∈Ω} dᵀJu`` (the support function of the box image JΩ), +inf if unbounded."""
    c = J.T @ d
    with np.errstate(invalid="ignore"):
        terms = np.where(c > 0, c * ub, np.where(c < 0, c * lb, 0.0))
    return float(np.sum(terms))


def infeasibility_margin(qp: VelocityQP, d: np.ndarray) -> float:
    """``dᵀb − max_{u∈Ω} dᵀJu``: positive iff d proves that no u ∈ Ω satisfies J u = b.

    (For every u ∈ Ω, ``dᵀJu ≤ max_{u∈Ω} dᵀJu < dᵀb``, so ``Ju ≠ b``.)
    """
    return infeasibility_margin_arrays(qp.J, qp.b, qp.lb, qp.ub, d)


def infeasibility_margin_arrays(
    J: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray, d: np.ndarray
) -> float:
    """:func:`infeasibility_margin` on raw arrays."""
    return float(d @ b) - support(J, lb, ub, d)


def infeasibility_margin_compiled(
    J: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray, d: np.ndarray
) -> float:
    """:func:`infeasibility_margin_arrays`, compiled (:mod:`~rr_toolkit.qp._box_kernels`)."""
    from rr_toolkit.qp import _box_kernels  # lazy: numba is imported on first use

    return float(_box_kernels.margin(J, b, lb, ub, d))


def dual_newton(
    J: np.ndarray,
    b: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    lam: np.ndarray,
    delta: float = 0.0,
    max_iter: int = 100,
    tol: float = 1e-12,
) -> tuple[np.ndarray, str, int]:
    """Globalised semismooth Newton on the dual, with Tikhonov weight ``delta`` ≥ 0.

    Minimises the convex, C¹, piecewise quadratic
    ``ψ(λ) = max_{u∈Ω}[−½‖u‖² − λᵀ(Ju − b)] + (δ/2)‖λ‖²`` (attained at ``u(λ) = P_Ω(−Jᵀλ)``;
    for δ = 0 it is minus the Lagrange dual of (2.10); for δ > 0 its minimiser gives the
    solution of ``min_{u∈Ω} ½‖Ju − b‖² + (δ/2)‖u‖²``).  Gradient ``b − J u(λ) + δλ``,
    generalised Hessian ``J_F J_Fᵀ + δI`` (F: the free components), regularised by a tiny
    multiple of its trace when singular; Armijo backtracking makes every step a descent step.

    Returns ``(λ, outcome, iterations)``, outcome one of ``"converged"`` (‖∇ψ‖∞ ≤ tol·scale),
    ``"infeasible"`` (δ = 0 only: ``d = −λ/‖λ‖`` certifies it, see :func:`infeasibility_margin`)
    or ``"stalled"``.
    """
    m = J.shape[0]
    eye = np.eye(m)
    JT = J.T
    jscale = float(np.sum(J * J)) / m or 1.0
    scale = tol * (1.0 + float(np.max(np.abs(b))))

    def psi(mu: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        v = -(JT @ mu)
        u = np.minimum(np.maximum(v, lb), ub)
        val = -0.5 * float(u @ u) - float(mu @ (J @ u - b)) + 0.5 * delta * float(mu @ mu)
        return val, u, v

    val, u, v = psi(lam)
    for it in range(1, max_iter + 1):
        g = b - J @ u + delta * lam
        if float(np.max(np.abs(g))) <= scale:
            return lam, "converged", it
        if delta == 0.0:
            norm = float(np.linalg.norm(lam))
            if norm > 0.0 and infeasibility_margin_arrays(J, b, lb, ub, -lam / norm) > scale:
                return lam, "infeasible", it
        free = (v > lb) & (v < ub)
        JF = J[:, free]
        H = JF @ JF.T + delta * eye
        try:
            L = np.linalg.cholesky(H)
            if np.min(np.diag(L)) ** 2 <= _PIVOT_RTOL * jscale:
                raise np.linalg.LinAlgError
        except np.linalg.LinAlgError:
            L = np.linalg.cholesky(H + 1e-10 * jscale * eye)
        p = -np.linalg.solve(L.T, np.linalg.solve(L, g))
        slope = float(g @ p)
        if slope >= 0.0:
            return lam, "stalled", it
        t = 1.0
        while True:
            new_val, new_u, new_v = psi(lam + t * p)
            if new_val <= val + 1e-4 * t * slope:
                break
            t *= 0.5
            if t < 1e-14:
                return lam, "stalled", it
        lam = lam + t * p
        val, u, v = new_val, new_u, new_v
    return lam, "stalled", max_iter


def _row_reduce(J: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Replace ``J u = b`` by an equivalent system with independent rows ``U_rᵀJ u = U_rᵀb``.

    Returns (J_r, b_r, U_r); a multiplier λ_r of the reduced system is ``U_r λ_r`` for J.
    """
    U, sv, _ = np.linalg.svd(J, full_matrices=False)
    rank = int(np.sum(sv > 1e-12 * sv[0])) if sv.size and sv[0] > 0 else 0
    Ur = U[:, :rank]
    return Ur.T @ J, Ur.T @ b, Ur


def _independent_free_set(J: np.ndarray, side: np.ndarray) -> None:
    """Free bounds (side → 0) until the free columns of J span its row space (in place)."""
    rank_needed = J.shape[0]
    while True:
        free = side == 0
        JF = J[:, free]
        if JF.shape[1] and np.linalg.matrix_rank(JF) >= rank_needed:
            return
        candidates = np.flatnonzero(~free)
        if candidates.size == 0:
            return
        if JF.shape[1]:
            Q, _ = np.linalg.qr(JF)
            resid = J[:, candidates] - Q @ (Q.T @ J[:, candidates])
        else:
            resid = J[:, candidates]
        side[candidates[int(np.argmax(np.linalg.norm(resid, axis=0)))]] = 0


def _onto_near_bounds(u: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """The answer ``u`` with every entry within round-off of a bound put onto it.

    A variable kept free only so that the free columns span J's rows can end a few ulp off
    the bound it sits on (its value comes from a linear solve).  The answer of an active-set
    method puts active variables exactly on their bounds; moving them by ≤ 1e-12 changes
    ``J u`` by at most ``1e-12·‖J‖``, inside the method's own stopping tolerance.
    """
    near_ub = ub - u <= 1e-12 * np.maximum(1.0, np.abs(ub))
    near_lb = u - lb <= 1e-12 * np.maximum(1.0, np.abs(lb))
    return np.where(near_ub, ub, np.where(near_lb, lb, u))


def primal_active_set(
    W: np.ndarray | None,
    J: np.ndarray,
    b: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    u: np.ndarray,
    max_iter: int = 200,
) -> tuple[np.ndarray, np.ndarray, int, bool]:
    """Primal active set (Nocedal & Wright Alg. 16.3) from a feasible ``u`` (J u = b, u ∈ Ω).

    Keeps J u = b and the working set independent; Bland's rule (smallest index) against
    cycling.  Returns ``(u, λ, iterations, converged)`` with λ in the convention
    ``W u + Jᵀλ + z = 0``.
    """
    n = u.size
    P = np.eye(n) if W is None else W
    Jr, _, Ur = _row_reduce(J, b)
    r = Jr.shape[0]
    u = u.copy()
    span = np.maximum(1.0, np.abs(u))
    side = np.where(u >= ub - 1e-12 * span, 1, np.where(u <= lb + 1e-12 * span, -1, 0))
    u = np.where(side > 0, ub, np.where(side < 0, lb, u))
    _independent_free_set(Jr, side)
    lam_r = np.zeros(r)
    for it in range(1, max_iter + 1):
        F = np.flatnonzero(side == 0)
        k = F.size
        g = P @ u
        K = np.zeros((k + r, k + r))
        K[:k, :k] = P[np.ix_(F, F)]
        K[:k, k:] = Jr[:, F].T
        K[k:, :k] = Jr[:, F]
        rhs = np.concatenate([-g[F], np.zeros(r)])
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
        p = np.zeros(n)
        p[F] = sol[:k]
        if float(np.max(np.abs(p), initial=0.0)) <= 1e-11 * (1.0 + float(np.max(np.abs(u)))):
            # multipliers at u: W u + Jrᵀ λ_r + z = 0 on the free set fixes λ_r
            lam_r = sol[k:] if k else np.linalg.lstsq(Jr.T, -g, rcond=None)[0]
            z = -(g + Jr.T @ lam_r)
            bad = np.flatnonzero((side != 0) & (side * z < -1e-12 * (1.0 + np.abs(z).max())))
            if bad.size == 0:
                return _onto_near_bounds(u, lb, ub), Ur @ lam_r, it, True
            side[bad[0]] = 0
            continue
        alpha = 1.0
        block = -1
        for i in F:
            if p[i] > 0 and np.isfinite(ub[i]):
                a = (ub[i] - u[i]) / p[i]
            elif p[i] < 0 and np.isfinite(lb[i]):
                a = (lb[i] - u[i]) / p[i]
            else:
                continue
            if a < alpha:
                alpha, block = max(a, 0.0), int(i)
        u = u + alpha * p
        if block >= 0:
            side[block] = 1 if p[block] > 0 else -1
            u[block] = ub[block] if p[block] > 0 else lb[block]
        u = np.minimum(np.maximum(u, lb), ub)
    return u, Ur @ lam_r, max_iter, False


def _ls_point_identity(
    qp_J: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray
) -> np.ndarray:
    """A minimiser of ‖Ju − b‖² over Ω: Tikhonov continuation, then an exact polish."""
    m, n = qp_J.shape
    scale = float(np.sum(qp_J * qp_J)) / m or 1.0
    mu = np.zeros(m)
    pattern = None
    best = None
    for k in range(1, 7):  # δ = 1e-2 … 1e-12 (relative to ‖J‖²)
        delta = scale * 10.0 ** (-2 * k)
        mu, _, _ = dual_newton(qp_J, b, lb, ub, mu, delta=delta, tol=1e-15)
        v = -(qp_J.T @ mu)
        u = np.minimum(np.maximum(v, lb), ub)
        new_pattern = np.where(v >= ub, 1, np.where(v <= lb, -1, 0))
        best = u
        polished = _polish_ls(qp_J, b, lb, ub, new_pattern)
        if polished is not None:
            return polished
        if pattern is not None and np.array_equal(pattern, new_pattern) and k >= 4:
            break
        pattern = new_pattern
    assert best is not None
    return best


def _ls_kkt(J: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray, u: np.ndarray) -> float:
    """Projected-gradient residual of ``min_{u∈Ω} ½‖Ju − b‖²``: ``‖u − P_Ω(u − Jᵀ(Ju − b))‖∞``."""
    g = J.T @ (J @ u - b)
    return float(np.max(np.abs(u - np.minimum(np.maximum(u - g, lb), ub))))


def _polish_ls(
    J: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray, pattern: np.ndarray
) -> np.ndarray | None:
    """The exact least-squares point on a fixed box pattern, if it is optimal; else None."""
    free = pattern == 0
    u = np.where(pattern > 0, ub, np.where(pattern < 0, lb, 0.0))
    if free.any():
        u[free] = np.linalg.lstsq(J[:, free], b - J @ u, rcond=None)[0]
    span = 1e-12 * np.maximum(1.0, np.abs(u))
    if np.any(u < lb - span) or np.any(u > ub + span):
        return None
    u = np.minimum(np.maximum(u, lb), ub)
    scale = 1e-10 * (1.0 + float(np.max(np.abs(b)))) * (1.0 + float(np.max(np.abs(J))) ** 2)
    return u if _ls_kkt(J, b, lb, ub, u) <= scale else None


#: Tikhonov weight of :func:`regularised_box_least_squares`, relative to ‖J‖²_F / m.
LS_REGULARISATION = 1e-8


def _box_qp_active_set(
    H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray, u: np.ndarray, max_iter: int
) -> np.ndarray:
    """``min ½uᵀHu + gᵀu`` over the box (H SPD) by a primal active set from a feasible ``u``.

    Nocedal & Wright Alg. 16.3 specialised to bounds: the working set is the bounds u sits on;
    each iteration solves the free-variable system, steps to the first blocking bound (adding
    it) or, at the working-set optimum, releases the bound with the most wrongly signed
    multiplier.  Finite termination (the objective strictly decreases between working sets).
    """
    n = u.size
    at = np.where(u >= ub, 1, np.where(u <= lb, -1, 0))
    for _ in range(max_iter):
        free = at == 0
        target = u.copy()
        if free.any():
            rhs = -g[free] - H[np.ix_(free, ~free)] @ u[~free]
            target[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
        step = target - u
        if np.max(np.abs(step)) <= 1e-15 * (1.0 + np.max(np.abs(u))):
            z = -(H @ u + g)  # the multiplier of each held bound: ≥ 0 at ub, ≤ 0 at lb
            wrong = np.where(at > 0, -z, np.where(at < 0, z, 0.0))
            k = int(np.argmax(wrong))
            if wrong[k] <= 0.0:
                return u
            at[k] = 0
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(step > 0, (ub - u) / step, np.where(step < 0, (lb - u) / step, np.inf))
        ratio[~free] = np.inf
        k = int(np.argmin(ratio))
        alpha = min(1.0, float(ratio[k]))
        u = u + alpha * step
        if alpha < 1.0:
            u[k] = ub[k] if step[k] > 0 else lb[k]
            at[k] = 1 if step[k] > 0 else -1
    del n
    return u


def regularised_box_least_squares(
    J: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray, max_iter: int = 8
) -> np.ndarray | None:
    """``argmin_{u∈Ω} ½‖Ju − b‖² + ½δ‖u‖²`` with ``δ = 1e-8‖J‖²_F/m``, or ``None``.

    A strictly convex box QP (Hessian ``JᵀJ + δI``), solved by the compiled primal active set
    of :func:`rr_toolkit.qp.boxqp.box_qp` (H, g and the check formed in the same compiled call:
    :func:`rr_toolkit.qp.boxqp.regularised_least_squares`) when every bound is finite,
    else by :func:`regularised_box_least_squares_reference`.  The answer is returned only if
    its projected-gradient residual is at round-off level (else ``None``: use
    :func:`box_least_squares`).  As δ → 0 this is box least squares with the least-norm
    tie-break; with δ = 1e-8‖J‖² the task residual differs from the exact minimum by O(δ‖u‖²).
    """
    if not (np.isfinite(lb).all() and np.isfinite(ub).all()):
        return regularised_box_least_squares_reference(J, b, lb, ub, max_iter)
    u, residual, scale = regularised_least_squares(J, b, lb, ub, LS_REGULARISATION)
    return u if residual <= scale else None


def regularised_box_least_squares_reference(
    J: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray, max_iter: int = 8
) -> np.ndarray | None:
    """:func:`regularised_box_least_squares` in NumPy (the readable reference; any bounds).

    First a primal-dual active set (Hintermüller–Ito–Kunisch), one n×n solve per iteration,
    usually done in 1–5; if it cycles (it can when the Hessian is not an M-matrix) a primal
    active set with finite termination takes over from its clipped point.
    """
    m, n = J.shape
    delta = LS_REGULARISATION * max(float(np.sum(J * J)) / m, 1e-300)
    H = J.T @ J + delta * np.eye(n)
    g = -(J.T @ b)
    u = np.clip(np.linalg.solve(H, -g), lb, ub)
    upper = u >= ub
    lower = u <= lb
    converged = False
    for _ in range(max_iter):
        free = ~(upper | lower)
        u = np.where(upper, ub, np.where(lower, lb, 0.0))
        if free.any():
            rhs = -g[free] - H[np.ix_(free, ~free)] @ u[~free]
            u[free] = np.linalg.solve(H[np.ix_(free, free)], rhs)
        z = -(H @ u + g)  # box multiplier: > 0 where the upper bound holds u back
        new_upper = (z + (u - ub) > 0) & np.isfinite(ub)
        new_lower = (z + (u - lb) < 0) & np.isfinite(lb) & ~new_upper
        if np.array_equal(new_upper, upper) and np.array_equal(new_lower, lower):
            converged = True
            break
        upper, lower = new_upper, new_lower
    u = np.minimum(np.maximum(u, lb), ub)
    if not converged:
        u = _box_qp_active_set(H, g, lb, ub, u, max_iter=8 * n + 8)
    grad = H @ u + g
    residual = float(np.max(np.abs(u - np.minimum(np.maximum(u - grad, lb), ub))))
    scale = 1e-10 * (1.0 + float(np.max(np.abs(g)))) * (1.0 + float(np.max(np.abs(H))))
    return u if residual <= scale else None


def box_least_squares(qp: VelocityQP) -> np.ndarray:
    """A point of Ω that minimises ‖J u − b‖², the least-‖u‖_W one among the minimisers.

    The infeasibility fallback policy of the controller.  What is guaranteed:

    * ``u ∈ Ω`` exactly (every entry is clipped onto the box);
    * ``‖J u − b‖²`` is minimal over Ω: the point comes from an exact solve of the
      least-squares problem on the box pattern found by Tikhonov continuation (δ from
      1e-2 down to 1e-12 times ‖J‖²_F/m), accepted only if its projected-gradient residual
      ``‖u − P_Ω(u − Jᵀ(Ju − b))‖∞`` is ≤ 1e-10·(1+‖b‖∞)(1+‖J‖max)²; if no pattern passes, the
      Tikhonov point at the smallest δ is used (least squares to O(δ));
    * among the u ∈ Ω with the same task velocity ``p = J u`` (that set is exactly the set of
      least-squares minimisers, since p is unique), it returns the least ‖u‖_W one: a primal
      active-set solve of ``min ½uᵀWu s.t. Ju = p, u ∈ Ω`` from that point, which keeps
      ``Ju = p``.  For a feasible problem the result is therefore the optimum of (2.10).
    """
    J, b, lb, ub = qp.J, qp.b, qp.lb, qp.ub
    u0 = _ls_point_identity(J, b, lb, ub)
    p = J @ u0
    u, _, _, _ = primal_active_set(qp.W, J, p, lb, ub, u0)
    return np.minimum(np.maximum(u, lb), ub)


def infeasibility_certificate(qp: VelocityQP, candidates: list[np.ndarray]) -> np.ndarray | None:
    """The first candidate direction d (normalised) proving ``J u = b`` has no solution in Ω.

    d proves it when ``dᵀb > max_{u∈Ω} dᵀJu`` (:func:`support`) with a margin of
    ``1e-9 · max(1, |dᵀb|)``; each candidate is checked, nothing is assumed.  ``None`` if none.
    """
    for d in candidates:
        norm = float(np.linalg.norm(d))
        if not np.isfinite(norm) or norm == 0.0:
            continue
        d = d / norm
        reach = float(d @ qp.b)
        if reach - support(qp.J, qp.lb, qp.ub, d) > 1e-9 * max(1.0, abs(reach)):
            return d
    return None
