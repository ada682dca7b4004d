"""The RNN's integration loops (2.12a,b) compiled with numba: the twin of ``rnn._Stepper``.

Imported lazily by :mod:`rr_toolkit.solvers.rnn` on the first solve with ``kernel="compiled"``
(importing numba costs ≈ 0.3 s, which the CLI must not pay at start-up).  ``cache=True``: the
machine code is compiled once per install and kept in ``__pycache__``.  Without numba the same
functions run as plain Python (slow, same answers).

The arithmetic is the reference's, operation for operation, with k = h/ε folded into the
matrices as ``_Stepper.load`` does: ``A = −k W⁻¹Jᵀ`` (n×m), ``B = k J`` (m×n), ``kb = k b``,
``klb = k lb``, ``kub = k ub``, and per unit of time ε

* ``k f_u(ξ) = P_{kΩ}(A λ) − k u``   (2.12a)
* ``k f_λ(ξ) = B u − kb``            (2.12b)

on the stacked state ``ξ = [u; λ]``.  Nothing is allocated: A, B, vec and the stage buffers
(``work``, shape (5, n + m): X, F0, F1, F2, F3) are views of one flat buffer passed in (one
argument to unbox instead of four: numba's call overhead is ≈ 0.1 µs per array argument).
"""

from __future__ import annotations

import numpy as np

from rr_toolkit.core.compiled import jit

__all__ = ["EULER", "HEUN", "RK4", "run"]

EULER, HEUN, RK4 = 0, 1, 2  # integrator codes (the order of rnn.INTEGRATORS)


@jit
def _load(
    J: np.ndarray,
    b: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    w: np.ndarray,
    k: float,
    A: np.ndarray,
    B: np.ndarray,
    vec: np.ndarray,
) -> None:
    """Fill ``A = −k W⁻¹Jᵀ``, ``B = kJ`` and ``vec = [k lb; k ub; k b]`` (``_Stepper.load``)."""
    m, n = J.shape
    for i in range(n):
        for j in range(m):
            A[i, j] = J[j, i] * (-k / w[i])
        vec[i] = lb[i] * k
        vec[n + i] = ub[i] * k
    for i in range(m):
        for j in range(n):
            B[i, j] = J[i, j] * k
        vec[2 * n + i] = b[i] * k


@jit
def _field(
    A: np.ndarray, B: np.ndarray, vec: np.ndarray, k: float, X: np.ndarray, F: np.ndarray
) -> None:
    """``F = k·f(X)``: ``[P_{kΩ}(A λ) − k u;  B u − k b]``."""
    n, m = A.shape
    for i in range(n):
        s = 0.0
        for j in range(m):
            s += A[i, j] * X[n + j]
        lo = vec[i]
        hi = vec[n + i]
        if s < lo:  # np.maximum then np.minimum, NaN kept
            s = lo
        if s > hi:
            s = hi
        F[i] = s - k * X[i]
    for i in range(m):
        s = 0.0
        for j in range(n):
            s += B[i, j] * X[j]
        F[n + i] = s - vec[2 * n + i]


@jit
def _integrate(
    A: np.ndarray,
    B: np.ndarray,
    vec: np.ndarray,
    k: float,
    x: np.ndarray,
    work: np.ndarray,
    integrator: int,
    steps: int,
) -> None:
    """``steps`` steps of Euler, Heun (SSP-RK2) or classical RK4 on ``x``, in place."""
    N = x.size
    X, F0, F1, F2, F3 = work[0], work[1], work[2], work[3], work[4]
    sixth = 1.0 / 6.0
    for _ in range(steps):
        _field(A, B, vec, k, x, F0)
        if integrator == EULER:
            for i in range(N):
                x[i] = x[i] + F0[i]
        elif integrator == HEUN:
            for i in range(N):
                X[i] = x[i] + F0[i]
            _field(A, B, vec, k, X, F1)
            for i in range(N):
                x[i] = x[i] + (F0[i] + F1[i]) * 0.5
        else:
            for i in range(N):
                X[i] = F0[i] * 0.5 + x[i]
            _field(A, B, vec, k, X, F1)
            for i in range(N):
                X[i] = F1[i] * 0.5 + x[i]
            _field(A, B, vec, k, X, F2)
            for i in range(N):
                X[i] = F2[i] + x[i]
            _field(A, B, vec, k, X, F3)
            for i in range(N):
                x[i] = x[i] + (((F1[i] + F2[i]) * 2.0 + F0[i]) + F3[i]) * sixth


@jit
def _kkt(
    J: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray, w: np.ndarray, x: np.ndarray
) -> float:
    """:meth:`VelocityQP.kkt_residual` at ``x = [u; λ]`` for ``W = diag(w)`` (NaN propagates)."""
    m, n = J.shape
    r = 0.0
    for i in range(m):
        s = 0.0
        for j in range(n):
            s += J[i, j] * x[j]
        s = abs(s - b[i])
        if not s <= r:
            r = s
    for j in range(n):
        g = w[j] * x[j]
        t = 0.0
        for i in range(m):
            t += J[i, j] * x[n + i]
        v = x[j] - (g + t)
        if v < lb[j]:
            v = lb[j]
        if v > ub[j]:
            v = ub[j]
        s = abs(x[j] - v)
        if not s <= r:
            r = s
    return r


@jit
def _box_violation(u: np.ndarray, lb: np.ndarray, ub: np.ndarray, n: int) -> float:
    """``max(0, max(lb − u), max(u − ub))`` over the first n entries of u."""
    worst = 0.0
    for i in range(n):
        worst = max(worst, lb[i] - u[i], u[i] - ub[i])
    return worst


@jit
def run(
    J: np.ndarray,
    b: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    w: np.ndarray,
    buf: np.ndarray,
    x: np.ndarray,
    k: float,
    integrator: int,
    converge: bool,
    steps: int,
    check_every: int,
    tol: float,
) -> tuple[int, float, float]:
    """One call of the solver on ``x = [u; λ]`` (in place): ``(steps, kkt_residual, box)``.

    ``buf`` (length 2nm + 2n + m + 5(n + m)) holds A, B, vec and the five stage rows; ``box`` is
    the box violation of the final u.  Track use (``converge`` false): ``steps`` steps, then
    ``max|k f(x)|/k`` (the KKT residual for W = I, as ``_Stepper.kkt``).  Converge use:
    integrate until :meth:`VelocityQP.kkt_residual` ≤ ``tol``, checked every ``check_every``
    steps, for at most ``steps`` steps.
    """
    m, n = J.shape
    nm = n * m
    A = buf[:nm].reshape((n, m))
    B = buf[nm : 2 * nm].reshape((m, n))
    vec = buf[2 * nm : 2 * nm + 2 * n + m]
    work = buf[2 * nm + 2 * n + m :].reshape((5, n + m))
    _load(J, b, lb, ub, w, k, A, B, vec)
    if not converge:
        _integrate(A, B, vec, k, x, work, integrator, steps)
        F = work[1]
        _field(A, B, vec, k, x, F)
        r = 0.0
        for i in range(F.size):
            if not abs(F[i]) <= r:
                r = abs(F[i])
        return steps, r / k, _box_violation(x, lb, ub, n)
    done = 0
    kkt = _kkt(J, b, lb, ub, w, x)
    while kkt > tol and done < steps:
        chunk = min(check_every, steps - done)
        _integrate(A, B, vec, k, x, work, integrator, chunk)
        done += chunk
        kkt = _kkt(J, b, lb, ub, w, x)
    return done, kkt, _box_violation(x, lb, ub, n)
