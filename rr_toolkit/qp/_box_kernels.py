"""Box-QP kernels compiled with numba: twins of the NumPy code in solvers/exact.py and kernels.py.

Imported lazily (the first solve with ``kernel="compiled"``): importing numba costs ≈ 0.3 s,
which the CLI must not pay at start-up.  ``cache=True``: compiled once per install; without
numba the same functions run as plain Python (:func:`rr_toolkit.core.compiled.jit`).  Every function
works on caller-provided buffers and allocates nothing; each is held equal to its NumPy
reference by tests/core/test_compiled.py.

* :func:`pdas` — the ``exact`` solver's semismooth Newton on the box pattern
  (``_pdas3`` / ``_pdas_np`` of solvers/exact.py), any m;
* :func:`margin` — :func:`rr_toolkit.qp.kernels.infeasibility_margin_arrays`.

(The regularised box least squares of the infeasibility test is compiled in
:mod:`rr_toolkit.qp.boxqp`.)
"""

from __future__ import annotations

import math

import numpy as np

from rr_toolkit.core.compiled import jit

__all__ = ["PIVOT_RTOL", "margin", "pdas"]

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
