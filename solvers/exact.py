"""``exact``: the reference optimum u* of (2.10), by exploiting the structure of the QP class.

Problem: ``min ½ uᵀWu  s.t.  J u = b,  lb ≤ u ≤ ub`` with m ≤ 6 rows and n ≤ 7 columns.

**Hot path (W = I, or W diagonal after the change of variables w = W^½ u).**  With the box
pattern ``s ∈ {−1, 0, +1}ⁿ`` (at lb / free / at ub) fixed, the optimum of the equality-
constrained piece is ``u_F = −J_Fᵀλ`` with ``(J_F J_Fᵀ) λ = J_A u_A − b``, an m×m SPD system
solved by Cholesky.  The pattern is then re-read from ``u = P_Ω(−Jᵀλ)`` (the RNN's equilibrium
map of (2.12a)) and the step repeated: this is the semismooth Newton method on the m-dimensional
dual equation ``J P_Ω(−Jᵀλ) = b`` (equivalently a primal-dual active set method on the box).
On the correct pattern it terminates exactly: the next λ reproduces the pattern.  Because
``u = P_Ω(−Jᵀλ)`` holds by construction, stationarity is exact and the KKT residual is
``‖Ju − b‖∞``, which is checked before OPTIMAL is reported.  It starts from the previous call's
pattern (``warm_start=True``), or from "all free" (the minimum-norm solution J⁺b).  For m = 3
(position tasks) the kernel is plain Python on floats: for a 3×7 problem that is cheaper than
the dozen NumPy calls per iteration a vectorised version needs.

**Robust path** (singular or ill-conditioned J_F J_Fᵀ, no convergence within ``max_iter``
Newton steps, a full SPD W, or an infeasible problem): :func:`box_least_squares` gives a point
of Ω minimising ‖Ju − b‖; if its residual is not zero the problem is infeasible and
``d = b − J u_ls`` is the certificate (``dᵀb − max_{u∈Ω} dᵀJu = ‖d‖² > 0`` in exact
arithmetic; the margin is recomputed and must be positive).  Otherwise a primal active-set
method (Nocedal & Wright, Alg. 16.3) started from that feasible point finds the optimum, with
dependent rows of J removed first (rank-deficient J).

On an infeasible problem :meth:`ExactSolver.solve` returns status INFEASIBLE with a NaN ``u``
(honest: no solution exists); the controller's fallback policy calls :func:`box_least_squares`
itself.  ``extras`` then hold ``certificate`` (d) and ``certificate_margin``
(``dᵀb − max_{u∈Ω} dᵀJu``, > 0).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from rr_toolkit.problem import VelocityQP
from rr_toolkit.result import SolveResult, Status
from rr_toolkit.solver import BaseSolver

__all__ = [
    "ExactSolver",
    "box_least_squares",
    "infeasibility_margin",
    "regularised_box_least_squares",
]

_PIVOT_RTOL = 1e-12  # smallest Cholesky pivot (relative to its diagonal) the hot path accepts


# ------------------------------------------------------------------------------- hot path
def _pdas3(
    cols: list[list[float]],
    b: list[float],
    lo: list[float],
    hi: list[float],
    s: list[int],
    max_iter: int,
    tol: float,
) -> tuple[list[float], tuple[float, float, float], int, float] | None:
    """Semismooth Newton / primal-dual active set for m = 3 in plain Python floats.

    ``cols`` are the columns of J, ``s`` the starting pattern (mutated in place).  Each
    iteration assembles ``J_F J_Fᵀ`` and ``J_A u_A − b`` for the pattern, solves for λ by
    Cholesky, then reads the new pattern from ``u = P_Ω(−Jᵀλ)`` while accumulating ``Ju − b``.
    Returns ``(u, λ, iterations, ‖Ju − b‖∞)``, or ``None`` (singular piece, no convergence).
    """
    b0, b1, b2 = b
    sqrt = math.sqrt
    for it in range(1, max_iter + 1):
        h00 = h01 = h02 = h11 = h12 = h22 = 0.0
        r0, r1, r2 = -b0, -b1, -b2
        for (c0, c1, c2), si, x_lo, x_hi in zip(cols, s, lo, hi, strict=True):
            if si == 0:
                h00 += c0 * c0
                h01 += c0 * c1
                h02 += c0 * c2
                h11 += c1 * c1
                h12 += c1 * c2
                h22 += c2 * c2
            else:
                x = x_hi if si > 0 else x_lo
                r0 += c0 * x
                r1 += c1 * x
                r2 += c2 * x
        # λ = (J_F J_Fᵀ)⁻¹ (J_A u_A − b) by Cholesky; refuse (near-)singular pieces.
        if h00 <= 0.0:
            return None
        l00 = sqrt(h00)
        l10 = h01 / l00
        l20 = h02 / l00
        d11 = h11 - l10 * l10
        if d11 <= _PIVOT_RTOL * h11:
            return None
        l11 = sqrt(d11)
        l21 = (h12 - l20 * l10) / l11
        d22 = h22 - l20 * l20 - l21 * l21
        if d22 <= _PIVOT_RTOL * h22:
            return None
        y0 = r0 / l00
        y1 = (r1 - l10 * y0) / l11
        a2 = (r2 - l20 * y0 - l21 * y1) / d22
        a1 = (y1 - l21 * a2) / l11
        a0 = (y0 - l10 * a1 - l20 * a2) / l00
        # u = P_Ω(−Jᵀλ), its pattern and J u − b in one pass.
        new = []
        u = []
        e0, e1, e2 = -b0, -b1, -b2
        for (c0, c1, c2), x_lo, x_hi in zip(cols, lo, hi, strict=True):
            v = -(c0 * a0 + c1 * a1 + c2 * a2)
            if v >= x_hi:
                v = x_hi
                new.append(1)
            elif v <= x_lo:
                v = x_lo
                new.append(-1)
            else:
                new.append(0)
            e0 += c0 * v
            e1 += c1 * v
            e2 += c2 * v
            u.append(v)
        if new == s:
            res = max(abs(e0), abs(e1), abs(e2))
            if res <= tol:
                return u, (a0, a1, a2), it, res
            return None
        s[:] = new
    return None


def _pdas_np(
    J: np.ndarray,
    b: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    s: np.ndarray,
    max_iter: int,
    tol: float,
) -> tuple[np.ndarray, np.ndarray, int, float] | None:
    """The same iteration as :func:`_pdas3` for any m, vectorised with NumPy."""
    m = J.shape[0]
    for it in range(1, max_iter + 1):
        free = s == 0
        JF = J[:, free]
        H = JF @ JF.T
        uA = np.where(s > 0, ub, np.where(s < 0, lb, 0.0))
        rhs = J @ uA - b
        try:
            L = np.linalg.cholesky(H)
        except np.linalg.LinAlgError:
            return None
        if np.min(np.diag(L) ** 2 / np.maximum(np.diag(H), 1e-300)) <= _PIVOT_RTOL or (
            JF.shape[1] < m
        ):
            return None
        lam = np.linalg.solve(L.T, np.linalg.solve(L, rhs))
        v = -(J.T @ lam)
        ns = np.where(v >= ub, 1, np.where(v <= lb, -1, 0))
        if np.array_equal(ns, s):
            u = np.minimum(np.maximum(v, lb), ub)
            res = float(np.max(np.abs(J @ u - b)))
            if res <= tol:
                return u, lam, it, res
            return None
        s[:] = ns
    return None


# ----------------------------------------------------------------------------- robust path
def _support(J: np.ndarray, lb: np.ndarray, ub: np.ndarray, d: np.ndarray) -> float:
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
    return float(d @ b) - _support(J, lb, ub, d)


def _dual_newton(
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


def _primal_active_set(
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
                return u, Ur @ lam_r, it, True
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
        mu, _, _ = _dual_newton(qp_J, b, lb, ub, mu, delta=delta, tol=1e-15)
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


def _box_qp_primal_active_set(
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

    A strictly convex box QP (Hessian ``JᵀJ + δI``).  First a primal-dual active set
    (Hintermüller–Ito–Kunisch), one n×n solve per iteration, usually done in 1–5; if it cycles
    (it can when the Hessian is not an M-matrix) a primal active set with finite termination
    takes over from its clipped point.  The answer is returned only if its projected-gradient
    residual is at round-off level (else ``None``: use :func:`box_least_squares`).  As δ → 0
    this is box least squares with the least-norm tie-break; with δ = 1e-8‖J‖² the task
    residual differs from the exact minimum by O(δ‖u‖²).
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
        u = _box_qp_primal_active_set(H, g, lb, ub, u, max_iter=8 * n + 8)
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
    u, _, _, _ = _primal_active_set(qp.W, J, p, lb, ub, u0)
    return np.minimum(np.maximum(u, lb), ub)


# -------------------------------------------------------------------------------- solver
class ExactSolver(BaseSolver):
    """Reference optimum of (2.10) (see the module docstring for the method).

    Settings:
        warm_start: start from the previous call's box pattern (same m, n) [default True].
        tol: acceptance threshold on ‖Ju − b‖∞ for the Newton hot path [default 1e-12]; the
            reported KKT residual is always ≤ 1e-10 when the status is OPTIMAL.
        max_iter: Newton steps on the hot path before the robust path takes over.
    """

    name = "exact"
    description = "structured exact solver: dual semismooth Newton on the box, KKT-verified"
    defaults = {"warm_start": True, "tol": 1e-12, "max_iter": 20}

    def __init__(self, **settings: Any) -> None:
        super().__init__(**settings)
        self.reset()

    def reset(self) -> None:
        """Forget the previous call's box pattern."""
        self._pattern: list[int] | None = None
        self._shape: tuple[int, int] = (0, 0)

    def _start_pattern(self, qp: VelocityQP, warm_start: SolveResult | None) -> list[int]:
        m, n = qp.m, qp.n
        if warm_start is not None and warm_start.u.shape == (n,):
            u = warm_start.u
            if np.all(np.isfinite(u)):
                return [
                    1 if x >= h else (-1 if x <= lo else 0)
                    for x, lo, h in zip(u.tolist(), qp.lb.tolist(), qp.ub.tolist(), strict=True)
                ]
        if self.settings["warm_start"] and self._pattern is not None and self._shape == (m, n):
            return list(self._pattern)
        return [0] * n

    def solve(self, qp: VelocityQP, warm_start: SolveResult | None = None) -> SolveResult:
        """Solve ``qp`` exactly; INFEASIBLE (NaN u, certificate in extras) if it has none."""
        start = time.perf_counter()
        m, n = qp.m, qp.n
        s = self._start_pattern(qp, warm_start)
        J, lb, ub, W = qp.J, qp.lb, qp.ub, qp.W
        sqrt_w = None
        if W is not None and np.count_nonzero(W - np.diag(np.diagonal(W))) == 0:
            sqrt_w = np.sqrt(np.diagonal(W))  # w = W^½ u: J → J W^-½, box scaled
            J, lb, ub = J / sqrt_w, lb * sqrt_w, ub * sqrt_w
        tol = self.settings["tol"]
        max_iter = self.settings["max_iter"]
        found: tuple[Any, Any, int, float] | None = None
        if W is None or sqrt_w is not None:
            if m == 3:
                found = _pdas3(
                    J.T.tolist(), qp.b.tolist(), lb.tolist(), ub.tolist(), s, max_iter, tol
                )
            else:
                s_arr = np.array(s)
                found = _pdas_np(J, qp.b, lb, ub, s_arr, max_iter, tol)
                s = s_arr.tolist()
        if found is not None:
            u_list, lam_list, iterations, res = found
            u = np.array(u_list)
            if sqrt_w is not None:
                u /= sqrt_w
            elapsed = time.perf_counter() - start
            self._pattern, self._shape = s, (m, n)
            return SolveResult(
                u,
                np.array(lam_list),
                Status.OPTIMAL,
                iterations,
                elapsed,
                extras={"path": "newton", "equality_residual": res},
            )
        if W is None or sqrt_w is not None:
            quick = self._quick_certificate(qp, J, lb, ub, start)
            if quick is not None:
                return quick
            return self._globalised(qp, J, lb, ub, sqrt_w, start)
        return self._robust(qp, start)

    def _quick_certificate(
        self, qp: VelocityQP, J: np.ndarray, lb: np.ndarray, ub: np.ndarray, start: float
    ) -> SolveResult | None:
        """INFEASIBLE at once, with a checked proof, when one cheap least-squares solve shows it.

        If the regularised box least-squares point leaves a residual ``d = b − J u_ls`` whose
        margin ``dᵀb − max_{u∈Ω} dᵀJu`` is positive, no u ∈ Ω solves ``Ju = b`` (the margin is
        recomputed here and does not depend on how u_ls was found); ``None`` to go on otherwise.
        """
        if not (np.isfinite(lb).all() and np.isfinite(ub).all()):
            return None
        u_ls = regularised_box_least_squares(J, qp.b, lb, ub)
        if u_ls is None:
            return None
        d = qp.b - J @ u_ls
        if float(np.max(np.abs(d))) <= 1e-9 * (1.0 + float(np.max(np.abs(qp.b)))):
            return None
        margin = infeasibility_margin_arrays(J, qp.b, lb, ub, d)
        if not margin > 0.0:
            return None
        self.reset()
        result = SolveResult.failed(
            qp.n, qp.m, Status.INFEASIBLE, certificate=d, certificate_margin=margin, path="ls"
        )
        result.solve_time_s = time.perf_counter() - start
        return result

    def _globalised(
        self,
        qp: VelocityQP,
        J: np.ndarray,
        lb: np.ndarray,
        ub: np.ndarray,
        sqrt_w: np.ndarray | None,
        start: float,
    ) -> SolveResult:
        """Damped Newton on the dual (W = I or diagonal) when the plain iteration failed."""
        m, n, b = qp.m, qp.n, qp.b
        lam, outcome, iterations = _dual_newton(
            J, b, lb, ub, np.zeros(m), 0.0, max_iter=60, tol=self.settings["tol"]
        )
        if outcome == "infeasible":
            d = -lam / np.linalg.norm(lam)
            result = SolveResult.failed(
                n,
                m,
                Status.INFEASIBLE,
                certificate=d,
                certificate_margin=infeasibility_margin(qp, d),
                path="dual-newton",
            )
            result.iterations = iterations
            result.solve_time_s = time.perf_counter() - start
            self.reset()
            return result
        if outcome == "converged":
            w = np.minimum(np.maximum(-(J.T @ lam), lb), ub)
            u = w if sqrt_w is None else w / sqrt_w
            kkt = qp.kkt_residual(u, lam)
            if kkt <= 1e-10:
                elapsed = time.perf_counter() - start
                self._pattern = np.where(w >= ub, 1, np.where(w <= lb, -1, 0)).tolist()
                self._shape = (m, n)
                return SolveResult(
                    u,
                    lam,
                    Status.OPTIMAL,
                    iterations,
                    elapsed,
                    extras={"path": "dual-newton", "kkt_residual": kkt},
                )
        return self._robust(qp, start)

    def _robust(self, qp: VelocityQP, start: float) -> SolveResult:
        m, n = qp.m, qp.n
        J, b, lb, ub = qp.J, qp.b, qp.lb, qp.ub
        u_ls = box_least_squares(qp)
        d = b - J @ u_ls
        scale = 1.0 + float(np.max(np.abs(b)))
        if float(np.max(np.abs(d))) > 1e-9 * scale:
            margin = infeasibility_margin(qp, d)
            elapsed = time.perf_counter() - start
            self._pattern = None
            if margin > 0.0:
                result = SolveResult.failed(
                    n,
                    m,
                    Status.INFEASIBLE,
                    certificate=d,
                    certificate_margin=margin,
                    path="robust",
                )
            else:  # neither solved nor proven infeasible: say so
                result = SolveResult.failed(n, m, Status.ERROR, path="robust", ls_residual=d)
            result.solve_time_s = elapsed
            return result
        u, lam, iterations, converged = _primal_active_set(qp.W, J, b, lb, ub, u_ls)
        elapsed = time.perf_counter() - start
        kkt = qp.kkt_residual(u, lam)
        status = Status.OPTIMAL if converged and kkt <= 1e-10 else Status.INACCURATE
        span = np.maximum(1.0, np.abs(u))
        self._pattern = np.where(
            u >= ub - 1e-12 * span, 1, np.where(u <= lb + 1e-12 * span, -1, 0)
        ).tolist()
        self._shape = (m, n)
        return SolveResult(
            u, lam, status, iterations, elapsed, extras={"path": "robust", "kkt_residual": kkt}
        )
