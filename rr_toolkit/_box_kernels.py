"""Box-QP kernels compiled with numba: twins of the NumPy code in solvers/exact.py and kernels.py.

Imported lazily (the first solve with ``kernel="compiled"``): importing numba costs ≈ 0.3 s,
which the CLI must not pay at start-up.  ``cache=True``: compiled once per install; without
numba the same functions run as plain Python (:func:`rr_toolkit.compiled.jit`).  Every function
works on caller-provided buffers and allocates nothing; each is held equal to its NumPy
reference by tests/test_compiled.py.

* :func:`pdas` — the ``exact`` solver's semismooth Newton on the box pattern
  (``_pdas3`` / ``_pdas_np`` of solvers/exact.py), any m;
* :func:`regularised_ls`, :func:`box_qp_active_set`, :func:`projected_gradient_ok` — the two
  active-set phases and the acceptance check of
  :func:`rr_toolkit.kernels.regularised_box_least_squares`;
* :func:`margin` — :func:`rr_toolkit.kernels.infeasibility_margin_arrays`.
"""

from __future__ import annotations

import math

import numpy as np

from rr_toolkit.compiled import jit

__all__ = [
    "PIVOT_RTOL",
    "box_qp_active_set",
    "margin",
    "pdas",
    "projected_gradient_ok",
    "regularised_ls",
]

#: Smallest Cholesky pivot, relative to its diagonal entry, accepted (as in solvers/exact.py).
PIVOT_RTOL = 1e-12


@jit
def _cholesky_solve(H: np.ndarray, r: np.ndarray, out: np.ndarray) -> bool:
    """``out = H⁻¹ r`` by Cholesky, H (m×m, lower triangle read) overwritten by L.

    False (nothing solved) when a pivot ``d_jj ≤ PIVOT_RTOL·H_jj`` (singular or nearly so).
    """
    m = r.size
    for j in range(m):
        d = H[j, j]
        for p in range(j):
            d -= H[j, p] * H[j, p]
        if not d > PIVOT_RTOL * H[j, j]:
            return False
        ljj = math.sqrt(d)
        H[j, j] = ljj
        for i in range(j + 1, m):
            t = H[i, j]
            for p in range(j):
                t -= H[i, p] * H[j, p]
            H[i, j] = t / ljj
    for i in range(m):  # L y = r
        t = r[i]
        for p in range(i):
            t -= H[i, p] * out[p]
        out[i] = t / H[i, i]
    for i in range(m - 1, -1, -1):  # Lᵀ x = y
        t = out[i]
        for p in range(i + 1, m):
            t -= H[p, i] * out[p]
        out[i] = t / H[i, i]
    return True


@jit
def pdas(
    J: np.ndarray,
    b: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    s: np.ndarray,
    max_iter: int,
    tol: float,
    H: np.ndarray,
    r: np.ndarray,
    u: np.ndarray,
    lam: np.ndarray,
) -> tuple[int, float]:
    """Semismooth Newton / primal-dual active set on the box pattern ``s`` (int, in place).

    Each iteration assembles ``J_F J_Fᵀ`` and ``J_A u_A − b``, solves for λ by Cholesky, and
    re-reads the pattern from ``u = P_Ω(−Jᵀλ)``.  Returns ``(iterations, ‖Ju − b‖∞)`` with u
    and λ written, or ``(0, nan)`` where the reference returns ``None`` (fewer free columns
    than rows, a (nearly) singular piece, the residual above ``tol`` on a repeated pattern, or
    no repeat within ``max_iter``).
    """
    m, n = J.shape
    for it in range(1, max_iter + 1):
        free = 0
        for i in range(m):
            r[i] = -b[i]
            for j in range(m):
                H[i, j] = 0.0
        for c in range(n):
            if s[c] == 0:
                free += 1
                for i in range(m):
                    for j in range(i + 1):
                        H[i, j] += J[i, c] * J[j, c]
            else:
                x = ub[c] if s[c] > 0 else lb[c]
                for i in range(m):
                    r[i] += J[i, c] * x
        if free < m or not _cholesky_solve(H, r, lam):
            return 0, math.nan
        same = True
        for c in range(n):
            v = 0.0
            for i in range(m):
                v -= J[i, c] * lam[i]
            if v >= ub[c]:
                v, side = ub[c], 1
            elif v <= lb[c]:
                v, side = lb[c], -1
            else:
                side = 0
            u[c] = v
            if side != s[c]:
                same = False
                s[c] = side
        if same:
            res = 0.0
            for i in range(m):
                e = -b[i]
                for c in range(n):
                    e += J[i, c] * u[c]
                if not abs(e) <= res:
                    res = abs(e)
            if res <= tol:
                return it, res
            return 0, math.nan
    return 0, math.nan


@jit
def margin(J: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray, d: np.ndarray) -> float:
    """``dᵀb − max_{u∈Ω} dᵀJu`` (positive iff d proves that ``J u = b`` has no solution in Ω)."""
    m, n = J.shape
    reach = 0.0
    for i in range(m):
        reach += d[i] * b[i]
    total = 0.0
    for j in range(n):
        c = 0.0
        for i in range(m):
            c += J[i, j] * d[i]
        if c > 0:
            total += c * ub[j]
        elif c < 0:
            total += c * lb[j]
    return reach - total


@jit
def _free_solve(
    H: np.ndarray,
    g: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    side: np.ndarray,
    u: np.ndarray,
    K: np.ndarray,
    rhs: np.ndarray,
    sol: np.ndarray,
) -> bool:
    """``u`` on the pattern ``side``: bounds where held, ``H_FF u_F = −g_F − H_FA u_A`` free."""
    n = u.size
    k = 0
    for i in range(n):
        u[i] = ub[i] if side[i] > 0 else (lb[i] if side[i] < 0 else 0.0)
    for i in range(n):
        if side[i] != 0:
            continue
        t = -g[i]
        for j in range(n):
            if side[j] != 0:
                t -= H[i, j] * u[j]
        rhs[k] = t
        q = 0
        for j in range(n):
            if side[j] == 0:
                K[k, q] = H[i, j]
                q += 1
        k += 1
    if k == 0:
        return True
    if not _cholesky_solve(K[:k, :k], rhs[:k], sol[:k]):
        return False
    k = 0
    for i in range(n):
        if side[i] == 0:
            u[i] = sol[k]
            k += 1
    return True


@jit
def regularised_ls(
    J: np.ndarray,
    b: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    delta_rel: float,
    max_iter: int,
    H: np.ndarray,
    g: np.ndarray,
    K: np.ndarray,
    rhs: np.ndarray,
    sol: np.ndarray,
    side: np.ndarray,
    new_side: np.ndarray,
    u: np.ndarray,
) -> int:
    """The primal-dual active set of ``regularised_box_least_squares``, Cholesky solves.

    Fills ``H = JᵀJ + δI`` (δ = delta_rel·‖J‖²_F/m), ``g = −Jᵀb`` and u.  Returns 1 when the
    pattern repeated (u is the answer, clipped onto Ω), 0 when it did not within ``max_iter``
    (u is the clipped last iterate: the caller finishes with the primal active set), −1 when a
    Cholesky pivot was refused (the caller uses the NumPy reference instead).
    """
    m, n = J.shape
    total = 0.0
    for i in range(m):
        for j in range(n):
            total += J[i, j] * J[i, j]
    delta = delta_rel * max(total / m, 1e-300)
    for i in range(n):
        t = 0.0
        for p in range(m):
            t -= J[p, i] * b[p]
        g[i] = t
        for j in range(n):
            h = 0.0
            for p in range(m):
                h += J[p, i] * J[p, j]
            H[i, j] = h
        H[i, i] += delta
        side[i] = 0
    if not _free_solve(H, g, lb, ub, side, u, K, rhs, sol):
        return -1
    for i in range(n):  # the pattern of the clipped unconstrained minimiser
        side[i] = 1 if u[i] >= ub[i] else (-1 if u[i] <= lb[i] else 0)
    converged = 0
    for _ in range(max_iter):
        if not _free_solve(H, g, lb, ub, side, u, K, rhs, sol):
            return -1
        same = True
        for i in range(n):
            z = -g[i]
            for j in range(n):
                z -= H[i, j] * u[j]
            if z + (u[i] - ub[i]) > 0 and math.isfinite(ub[i]):
                new = 1
            elif z + (u[i] - lb[i]) < 0 and math.isfinite(lb[i]):
                new = -1
            else:
                new = 0
            if new != side[i]:
                same = False
            new_side[i] = new  # applied after the whole pass (z reads the current u)
        if same:
            converged = 1
            break
        for i in range(n):
            side[i] = new_side[i]
    for i in range(n):
        u[i] = min(max(u[i], lb[i]), ub[i])
    return converged


@jit
def projected_gradient_ok(
    H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray, u: np.ndarray
) -> bool:
    """``‖u − P_Ω(u − (Hu + g))‖∞ ≤ 1e-10(1 + ‖g‖∞)(1 + ‖H‖max)``: the acceptance check."""
    n = u.size
    residual = 0.0
    gmax = 0.0
    hmax = 0.0
    for i in range(n):
        grad = g[i]
        for j in range(n):
            grad += H[i, j] * u[j]
            hmax = max(hmax, abs(H[i, j]))
        gmax = max(gmax, abs(g[i]))
        v = min(max(u[i] - grad, lb[i]), ub[i])
        if not abs(u[i] - v) <= residual:
            residual = abs(u[i] - v)
    return residual <= 1e-10 * (1.0 + gmax) * (1.0 + hmax)


@jit
def box_qp_active_set(
    H: np.ndarray,
    g: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    u: np.ndarray,
    max_iter: int,
    side: np.ndarray,
    K: np.ndarray,
    rhs: np.ndarray,
    sol: np.ndarray,
    target: np.ndarray,
) -> bool:
    """``kernels._box_qp_active_set`` on buffers: ``min ½uᵀHu + gᵀu`` over the box, u in place.

    From a feasible u: solve on the free set, step to the first blocking bound (first index on
    ties, as ``np.argmin``) or, at the working-set optimum, release the bound with the most
    wrongly signed multiplier (first index, as ``np.argmax``).  False if a Cholesky pivot was
    refused (the caller falls back to the reference).
    """
    n = u.size
    for i in range(n):
        side[i] = 1 if u[i] >= ub[i] else (-1 if u[i] <= lb[i] else 0)
    for _ in range(max_iter):
        if not _free_solve(H, g, lb, ub, side, target, K, rhs, sol):
            return False
        big = 0.0
        scale = 0.0
        for i in range(n):
            if side[i] != 0:
                target[i] = u[i]  # held components stay where they are
            big = max(big, abs(target[i] - u[i]))
            scale = max(scale, abs(u[i]))
        if big <= 1e-15 * (1.0 + scale):
            worst, k = -math.inf, 0
            for i in range(n):
                z = -g[i]
                for j in range(n):
                    z -= H[i, j] * u[j]
                wrong = -z if side[i] > 0 else (z if side[i] < 0 else 0.0)
                if wrong > worst:
                    worst, k = wrong, i
            if worst <= 0.0:
                return True
            side[k] = 0
            continue
        alpha, k = math.inf, 0
        for i in range(n):
            step = target[i] - u[i]
            ratio = math.inf
            if side[i] == 0 and step > 0:
                ratio = (ub[i] - u[i]) / step
            elif side[i] == 0 and step < 0:
                ratio = (lb[i] - u[i]) / step
            if ratio < alpha:
                alpha, k = ratio, i
        alpha = min(1.0, alpha)
        step_k = target[k] - u[k]
        for i in range(n):
            u[i] = u[i] + alpha * (target[i] - u[i])
        if alpha < 1.0:
            u[k] = ub[k] if step_k > 0 else lb[k]
            side[k] = 1 if step_k > 0 else -1
    return True
