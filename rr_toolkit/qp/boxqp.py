"""A compiled solver for small strictly convex box QPs: ``min ½xᵀHx + gᵀx  s.t.  lb ≤ x ≤ ub``.

The controller's default fallback, ``argmin_{u∈Ω} ½‖Ĵu − b₀‖² + ½δ‖u‖²``, is such a QP with
``H = ĴᵀĴ + δI`` (n ≤ 7), and it runs on every infeasible control cycle (the first ≈ 0.3 s of the
chapter's regulation).  Written with NumPy calls it costs ~100 µs per solve on 3×6 problems
(a dozen small-array calls per active-set iteration); this primal active-set method in plain
loops, compiled by numba (compiled on first use, ``cache=True``), costs a few µs.

Method: Nocedal & Wright, Alg. 16.3, specialised to bounds.  From the unconstrained minimiser
clipped onto the box (a feasible point), each iteration solves the free-variable system
``H_FF x_F = −(g + H_FA x_A)`` by Cholesky, steps towards it up to the first blocking bound
(adding it to the working set) or, at the working-set minimiser, releases the bound whose
multiplier has the wrong sign (the most wrongly signed one).  The objective decreases strictly
between working sets, so it terminates; ``max_iter`` caps it anyway.  The answer's projected
gradient residual ``‖x − P_Ω(x − (Hx + g))‖∞`` is returned with it, so callers accept it only at
round-off level (:func:`rr_toolkit.qp.kernels.regularised_box_least_squares` does).
"""

from __future__ import annotations

import numpy as np

__all__ = ["box_qp", "regularised_least_squares"]


def _cholesky_reference(
    A: np.ndarray, rhs: np.ndarray, k: int, L: np.ndarray, y: np.ndarray
) -> bool:
    """Solve ``A[:k, :k] y = rhs[:k]`` in place in ``y`` (L: work); False if not SPD."""
    for i in range(k):
        for j in range(i + 1):
            s = A[i, j]
            for p in range(j):
                s -= L[i, p] * L[j, p]
            if i == j:
                if s <= 0.0:
                    return False
                L[i, i] = np.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    for i in range(k):
        s = rhs[i]
        for p in range(i):
            s -= L[i, p] * y[p]
        y[i] = s / L[i, i]
    for i in range(k - 1, -1, -1):
        s = y[i]
        for p in range(i + 1, k):
            s -= L[p, i] * y[p]
        y[i] = s / L[i, i]
    return True


_cholesky_solve = _cholesky_reference


def _box_qp_loop(
    H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray, max_iter: int
) -> tuple[np.ndarray, float, int]:
    """The active-set iteration (see the module docstring); ``(x, residual, iterations)``."""
    n = g.shape[0]
    x = np.empty(n)
    at = np.zeros(n, dtype=np.int64)  # +1 at ub, -1 at lb, 0 free, 2 fixed (lb = ub)
    free = np.empty(n, dtype=np.int64)
    A = np.empty((n, n))
    L = np.zeros((n, n))
    rhs = np.empty(n)
    y = np.empty(n)
    # The unconstrained minimiser, clipped: a feasible start.
    for i in range(n):
        rhs[i] = -g[i]
        for j in range(n):
            A[i, j] = H[i, j]
    if not _cholesky_solve(A, rhs, n, L, y):
        return x * np.nan, np.inf, 0
    for i in range(n):
        v = y[i]
        if lb[i] == ub[i]:  # a fixed variable never leaves its value
            v = ub[i]
            at[i] = 2
        elif v >= ub[i]:
            v = ub[i]
            at[i] = 1
        elif v <= lb[i]:
            v = lb[i]
            at[i] = -1
        x[i] = v
    iterations = 0
    for _ in range(max_iter):
        iterations += 1
        k = 0
        for i in range(n):
            if at[i] == 0:
                free[k] = i
                k += 1
        # Minimiser on the working set: H_FF y = −(g_F + H_FA x_A).
        for a in range(k):
            i = free[a]
            s = -g[i]
            for j in range(n):
                if at[j] != 0:
                    s -= H[i, j] * x[j]
            rhs[a] = s
            for b in range(k):
                A[a, b] = H[i, free[b]]
        if k > 0 and not _cholesky_solve(A, rhs, k, L, y):
            return x * np.nan, np.inf, iterations
        step = 0.0
        for a in range(k):
            step = max(step, abs(y[a] - x[free[a]]))
        scale = 0.0
        for i in range(n):
            scale = max(scale, abs(x[i]))
        if step <= 1e-15 * (1.0 + scale):
            release = _wrongly_held_bound(H, g, x, at)
            if release < 0:
                break
            at[release] = 0
            continue
        _step_to_blocking_bound(x, y, free, k, lb, ub, at)
    return x, _projected_gradient_residual(H, g, x, lb, ub), iterations


def _wrongly_held_bound(H: np.ndarray, g: np.ndarray, x: np.ndarray, at: np.ndarray) -> int:
    """At a working-set minimiser: the bound with the most wrongly signed multiplier, or -1.

    The multiplier of a held bound is ``z = −(Hx + g)``: it must be ≥ 0 at ub and ≤ 0 at lb.
    """
    n = g.shape[0]
    worst, release = 0.0, -1
    for i in range(n):
        if at[i] == 1 or at[i] == -1:
            s = g[i]
            for j in range(n):
                s += H[i, j] * x[j]
            wrong = s if at[i] > 0 else -s
            if wrong > worst:
                worst, release = wrong, i
    return release


def _step_to_blocking_bound(
    x: np.ndarray,
    y: np.ndarray,
    free: np.ndarray,
    k: int,
    lb: np.ndarray,
    ub: np.ndarray,
    at: np.ndarray,
) -> None:
    """Move the free variables toward ``y`` up to the first bound they meet (held from then)."""
    alpha, block, upper = 1.0, -1, False
    for a in range(k):
        i = free[a]
        d = y[a] - x[i]
        if d > 0.0 and (ub[i] - x[i]) < alpha * d:
            alpha, block, upper = (ub[i] - x[i]) / d, i, True
        elif d < 0.0 and (lb[i] - x[i]) > alpha * d:
            alpha, block, upper = (lb[i] - x[i]) / d, i, False
    alpha = max(alpha, 0.0)
    for a in range(k):
        i = free[a]
        x[i] += alpha * (y[a] - x[i])
    if block >= 0:
        at[block] = 1 if upper else -1
        x[block] = ub[block] if upper else lb[block]


def _projected_gradient_residual(
    H: np.ndarray, g: np.ndarray, x: np.ndarray, lb: np.ndarray, ub: np.ndarray
) -> float:
    """``‖x − P_Ω(x − (Hx + g))‖∞``: zero exactly at the box QP's minimiser."""
    n = g.shape[0]
    residual = 0.0
    for i in range(n):
        s = g[i]
        for j in range(n):
            s += H[i, j] * x[j]
        v = min(max(x[i] - s, lb[i]), ub[i])
        residual = max(residual, abs(x[i] - v))
    return residual


def _least_squares_loop(
    J: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray, max_iter: int, reg: float
) -> tuple[np.ndarray, float, float]:
    """``(u, residual, scale)`` of ``argmin_{u∈Ω} ½‖Ju − b‖² + ½δ‖u‖²``, ``δ = reg·‖J‖²_F/m``.

    Forms ``H = JᵀJ + δI`` and ``g = −Jᵀb`` in loops, runs the active set on them and returns
    the round-off scale ``1e-10 (1 + ‖g‖∞)(1 + ‖H‖∞)`` its residual is to be held to.
    """
    m, n = J.shape
    frobenius = 0.0
    for i in range(m):
        for j in range(n):
            frobenius += J[i, j] * J[i, j]
    delta = reg * max(frobenius / m, 1e-300)
    H = np.empty((n, n))
    g = np.empty(n)
    g_max = h_max = 0.0
    for p in range(n):
        s = 0.0
        for i in range(m):
            s += J[i, p] * b[i]
        g[p] = -s
        g_max = max(g_max, abs(s))
        for q in range(p, n):
            s = 0.0
            for i in range(m):
                s += J[i, p] * J[i, q]
            if p == q:
                s += delta
            H[p, q] = H[q, p] = s
            h_max = max(h_max, abs(s))
    x, residual, _ = _box_qp_compiled(H, g, lb, ub, max_iter)
    return x, residual, 1e-10 * (1.0 + g_max) * (1.0 + h_max)


_box_qp_compiled = _box_qp_loop
#: The compiled (active set, regularised least squares), built once by :func:`_kernels`.
_KERNELS: list[tuple[object, object]] = []


def _kernels() -> tuple[object, object]:
    """The compiled active set and least-squares loops (numba), or plain Python without numba.

    numba types a global function called from a compiled one at compile time, so the helpers
    are compiled first and bound in this module's namespace before the loops that call them.
    """
    if not _KERNELS:
        try:
            import numba
        except ImportError:  # pragma: no cover - numba is a dependency
            _KERNELS.append((_box_qp_loop, _least_squares_loop))
        else:
            names = globals()
            names["_cholesky_solve"] = numba.njit(cache=True)(_cholesky_reference)
            for helper in (
                "_wrongly_held_bound",
                "_step_to_blocking_bound",
                "_projected_gradient_residual",
            ):
                names[helper] = numba.njit(cache=True)(names[helper])
            names["_box_qp_compiled"] = numba.njit(cache=True)(_box_qp_loop)
            least_squares = numba.njit(cache=True)(_least_squares_loop)
            _KERNELS.append((names["_box_qp_compiled"], least_squares))
    return _KERNELS[0]


def regularised_least_squares(
    J: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray, reg: float
) -> tuple[np.ndarray, float, float]:
    """``argmin_{u∈Ω} ½‖Ju − b‖² + ½δ‖u‖²`` (``δ = reg·‖J‖²_F/m``, finite bounds), compiled.

    One call: H, g, the active set and the acceptance scale; ``(u, residual, scale)``.  The
    caller accepts ``u`` when ``residual <= scale``
    (:func:`rr_toolkit.qp.kernels.regularised_box_least_squares`).
    """
    kernel = _kernels()[1]
    n = J.shape[1]
    u, residual, scale = kernel(J, b, lb, ub, 8 * n + 16, float(reg))  # type: ignore[operator]
    return u, float(residual), float(scale)


def box_qp(
    H: np.ndarray, g: np.ndarray, lb: np.ndarray, ub: np.ndarray, max_iter: int = 64
) -> tuple[np.ndarray, float, int]:
    """``argmin ½xᵀHx + gᵀx`` over ``lb ≤ x ≤ ub`` for SPD ``H`` (finite bounds), compiled.

    Returns ``(x, projected-gradient residual, iterations)``; x is NaN (residual inf) when H is
    not numerically positive definite.  The caller decides whether the residual is small enough.
    """
    kernel = _kernels()[0]
    x, residual, iterations = kernel(  # type: ignore[operator]
        np.ascontiguousarray(H, dtype=np.float64),
        np.ascontiguousarray(g, dtype=np.float64),
        np.ascontiguousarray(lb, dtype=np.float64),
        np.ascontiguousarray(ub, dtype=np.float64),
        max_iter,
    )
    return x, float(residual), int(iterations)
