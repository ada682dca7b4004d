"""Small numerical kernels compiled with numba, each with its readable NumPy reference.

The control loop calls these on 3–7 dimensional data thousands of times per second, where a
NumPy call costs 0.3–1.3 µs whatever the size: a compiled loop does the whole kernel in about
the time of one NumPy call.  numba compiles each kernel on first use (``cache=True``: once per
install, the machine code is kept in ``__pycache__``); without numba the same kernels run as
plain Python (slower, same answers).  The tests hold every kernel equal to its reference.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["compiled", "residuals", "residuals_reference"]


def residuals_reference(
    J: np.ndarray, u: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray
) -> tuple[float, float]:
    """``(‖J u − b‖∞, max(0, max(lb − u), max(u − ub)))``: the QP's two primal checks."""
    eq = float(np.max(np.abs(J @ u - b)))
    box = float(max(0.0, np.max(lb - u), np.max(u - ub)))
    return eq, box


def _residuals_loop(
    J: np.ndarray, u: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray
) -> tuple[float, float]:
    m, n = J.shape
    eq = 0.0
    for i in range(m):
        s = -b[i]
        for j in range(n):
            s += J[i, j] * u[j]
        if not abs(s) <= eq:  # NaN propagates as NaN
            eq = abs(s)
    box = 0.0
    for j in range(n):
        below = lb[j] - u[j]
        above = u[j] - ub[j]
        if not below <= box:
            box = below
        if not above <= box:
            box = above
    return eq, box


_CACHE: dict[str, Callable[..., Any]] = {}


def compiled(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` compiled by numba (``njit(cache=True)``), or ``fn`` itself without numba."""
    kernel = _CACHE.get(name)
    if kernel is None:
        try:
            import numba
        except ImportError:  # pragma: no cover - numba is a dependency; plain Python otherwise
            kernel = fn
        else:
            kernel = numba.njit(cache=True, nogil=True)(fn)
        _CACHE[name] = kernel
    return kernel


def residuals(
    J: np.ndarray, u: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray
) -> tuple[float, float]:
    """:func:`residuals_reference`, compiled (float64 C- or F-ordered arrays)."""
    eq, box = compiled("residuals", _residuals_loop)(J, u, b, lb, ub)
    return float(eq), float(box)
