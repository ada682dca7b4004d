"""The JMPI/DLS baselines' kernels compiled with numba (:mod:`.jmpi`, :mod:`.dls`).

Imported lazily (the first baseline solve): importing numba costs ≈ 0.3 s, which the CLI must
not pay at start-up.  ``cache=True``: compiled once per install; without numba the same
functions run as plain Python (:func:`rr_toolkit.core.compiled.jit`).  Each is held equal to its
NumPy reference by ``tests/solvers/test_baseline_kernels.py``:

* :func:`baseline` — ``u_raw = Jᵀ(JJᵀ + μ²I)⁻¹b`` (Cholesky of the m×m matrix and one step of
  iterative refinement), then ``u = P_Ω(u_raw)``, the clip count and amount, both equality
  residuals, the optimality test and, only when it fails, the certificate search, in one
  call; references ``J.T @ np.linalg.solve(J @ J.T + mu2 * I, b)`` (μ = 0 and full row rank:
  ``np.linalg.pinv(J) @ b``), ``VelocityQP.project`` and ``VelocityQP.equality_residual``;
* :func:`certificate` — :func:`rr_toolkit.qp.kernels.infeasibility_certificate` on the
  candidates ``b − J u_raw``, ``b − J u``, ``b``, formed one at a time.
"""

from __future__ import annotations

import math

import numpy as np

from rr_toolkit.core.compiled import jit

__all__ = ["PIVOT_RTOL", "baseline", "certificate"]

#: Smallest Cholesky pivot of ``JJᵀ + μ²I``, relative to its largest diagonal entry, accepted
#: (smaller: ``κ(J)`` above about 1e5, and the caller takes the pinv / LU path instead).
PIVOT_RTOL = 1e-10


@jit
def _factor(J: np.ndarray, mu2: float, L: np.ndarray) -> bool:
    """``L Lᵀ = JJᵀ + μ²I`` (L lower, m×m); False when a pivot ≤ ``PIVOT_RTOL · max diag``."""
    m, n = J.shape
    big = 0.0
    for i in range(m):
        for k in range(i + 1):
            s = 0.0
            for j in range(n):
                s += J[i, j] * J[k, j]
            L[i, k] = s
        L[i, i] += mu2
        big = max(big, L[i, i])
    for i in range(m):
        for k in range(i + 1):
            s = L[i, k]
            for j in range(k):
                s -= L[i, j] * L[k, j]
            if k < i:
                L[i, k] = s / L[k, k]
            elif s > PIVOT_RTOL * big:  # NaN fails too
                L[i, i] = math.sqrt(s)
            else:
                return False
    return True


@jit
def _substitute(L: np.ndarray, r: np.ndarray, w: np.ndarray) -> None:
    """``w = (L Lᵀ)⁻¹ r`` by forward and back substitution."""
    m = r.size
    for i in range(m):
        s = r[i]
        for j in range(i):
            s -= L[i, j] * w[j]
        w[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):
        s = w[i]
        for j in range(i + 1, m):
            s -= L[j, i] * w[j]
        w[i] = s / L[i, i]


@jit
def _gram_solve(J: np.ndarray, b: np.ndarray, mu2: float, u: np.ndarray) -> bool:
    """``u = Jᵀ(JJᵀ + μ²I)⁻¹b``: the solve, then one refinement on ``b − J(Jᵀv) − μ²v``.

    The refinement's residual is taken through J, not the formed JJᵀ, which removes the
    error that squaring J's condition number adds.  False (u untouched) if :func:`_factor`
    refuses the matrix.
    """
    m, n = J.shape
    L = np.empty((m, m))
    if not _factor(J, mu2, L):
        return False
    v = np.zeros(m)
    w = np.empty(m)
    r = b.copy()
    for sweep in range(2):
        _substitute(L, r, w)
        for i in range(m):
            v[i] += w[i]
        for j in range(n):
            s = 0.0
            for i in range(m):
                s += J[i, j] * v[i]
            u[j] = s
        if sweep == 0:
            for i in range(m):
                s = b[i] - mu2 * v[i]
                for j in range(n):
                    s -= J[i, j] * u[j]
                r[i] = s
    return True


@jit
def _residual(J: np.ndarray, b: np.ndarray, x: np.ndarray) -> float:
    """``‖J x − b‖∞`` (NaN propagates)."""
    m, n = J.shape
    worst = 0.0
    for i in range(m):
        s = -b[i]
        for j in range(n):
            s += J[i, j] * x[j]
        if not abs(s) <= worst:
            worst = abs(s)
    return worst


@jit
def baseline(
    J: np.ndarray,
    b: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    mu2: float,
    solve: bool,
    exact_tol: float,
    u_raw: np.ndarray,
    u: np.ndarray,
    d: np.ndarray,
) -> tuple[bool, int, float, float, float, int]:
    """A baseline's whole answer; u_raw, u and d are written in place.

    Returns ``(solved, clipped, max |u − u_raw|, ‖Ju − b‖∞, ‖Ju_raw − b‖∞, proof)``.

    ``solve``: compute u_raw by :func:`_gram_solve` first (``solved`` False, nothing else
    done, when it refuses); otherwise u_raw is the caller's.  Then ``u = P_Ω(u_raw)``.  The
    answer is optimal when ``exact_tol ≥ 0``, nothing was clipped and ``‖Ju − b‖∞ ≤
    exact_tol`` (``proof`` = −2, d untouched); otherwise ``proof`` is :func:`certificate`'s.
    """
    if solve and not _gram_solve(J, b, mu2, u_raw):
        return False, 0, 0.0, 0.0, 0.0, -1
    clipped = 0
    amount = 0.0
    for j in range(u.size):
        value = min(max(u_raw[j], lb[j]), ub[j])
        if value != u_raw[j]:
            clipped += 1
        u[j] = value
        if not abs(value - u_raw[j]) <= amount:
            amount = abs(value - u_raw[j])
    eq = _residual(J, b, u)
    eq_raw = _residual(J, b, u_raw)
    if exact_tol >= 0.0 and clipped == 0 and eq <= exact_tol:
        return True, 0, amount, eq, eq_raw, -2
    return True, clipped, amount, eq, eq_raw, certificate(J, b, lb, ub, u_raw, u, d)


@jit
def certificate(
    J: np.ndarray,
    b: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    u_raw: np.ndarray,
    u: np.ndarray,
    d: np.ndarray,
) -> int:
    """Index (0, 1, 2) of the first of ``b − J u_raw``, ``b − J u``, ``b`` proving infeasibility.

    The winner, normalised, is left in ``d``; −1 if none.  The test is
    :func:`rr_toolkit.qp.kernels.infeasibility_certificate`'s: ``dᵀb − max_{u∈Ω} dᵀJu >
    1e-9 · max(1, |dᵀb|)`` for the normalised d.
    """
    m, n = J.shape
    for candidate in range(3):
        norm = 0.0
        for i in range(m):
            s = b[i]
            if candidate == 0:
                for j in range(n):
                    s -= J[i, j] * u_raw[j]
            elif candidate == 1:
                for j in range(n):
                    s -= J[i, j] * u[j]
            d[i] = s
            norm += s * s
        norm = math.sqrt(norm)
        if not (norm > 0.0 and norm < math.inf):
            continue
        reach = 0.0
        for i in range(m):
            d[i] /= norm
            reach += d[i] * b[i]
        support = 0.0
        for j in range(n):
            c = 0.0
            for i in range(m):
                c += J[i, j] * d[i]
            if c > 0:
                support += c * ub[j]
            elif c < 0:
                support += c * lb[j]
        if reach - support > 1e-9 * max(1.0, abs(reach)):
            return candidate
    return -1
