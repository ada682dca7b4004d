"""Small numerical kernels compiled with numba, each with its readable NumPy reference.

The control loop calls these on 3–7 dimensional data thousands of times per second, where a
NumPy call costs 0.3–1.3 µs whatever the size: a compiled loop does the whole kernel in about
the time of one NumPy call.  numba compiles each kernel on first use (``cache=True``: once per
install, the machine code is kept in ``__pycache__``); without numba the same kernels run as
plain Python (slower, same answers).  The tests hold every kernel equal to its reference.

The kernels index their arrays by the arrays' lengths without bounds checks: the toolkit's
public entry points (the controller's step, a model's kinematics, a QP's residuals, a plant's
step) check lengths before calling them, and a direct caller must pass matching lengths.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, TypeVar, cast

import numpy as np

__all__ = [
    "KERNELS",
    "LazyKernel",
    "Refusals",
    "adaptation_step",
    "adaptation_step_reference",
    "columns_times",
    "columns_times_reference",
    "compiled",
    "cos_sin_reference",
    "euler_step_reference",
    "finite_reference",
    "in_range_reference",
    "jit",
    "kernel",
    "residuals",
    "residuals_and_scale",
    "residuals_reference",
    "scatter_reference",
    "strict",
    "task_velocity",
    "task_velocity_reference",
    "velocity_box",
]


def residuals_reference(
    J: np.ndarray, u: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray
) -> tuple[float, float]:
    """``(‖J u − b‖∞, max(0, max(lb − u), max(u − ub)))``: the QP's two primal checks."""
    eq = float(np.max(np.abs(J @ u - b)))
    box = float(max(0.0, np.max(lb - u), np.max(u - ub)))
    return eq, box


def _residuals_loop(
    J: np.ndarray, u: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray
) -> tuple[float, float, float]:
    m, n = J.shape
    eq = b_inf = 0.0
    for i in range(m):
        s = -b[i]
        for j in range(n):
            s += J[i, j] * u[j]
        if not abs(s) <= eq:  # NaN propagates as NaN
            eq = abs(s)
        if not abs(b[i]) <= b_inf:
            b_inf = abs(b[i])
    box = 0.0
    for j in range(n):
        below = lb[j] - u[j]
        above = u[j] - ub[j]
        if not below <= box:
            box = below
        if not above <= box:
            box = above
    return eq, box, b_inf


_F = TypeVar("_F", bound=Callable[..., Any])


def jit(fn: _F) -> _F:
    """``fn`` compiled by numba (``njit(cache=True, nogil=True)``), or ``fn`` without numba.

    Imports numba: call it (or import a module of ``@jit`` kernels) only when a compiled
    kernel is about to run, so that importing the toolkit does not pay numba's import.
    ``error_model="numpy"``: a division by zero gives inf/NaN as in NumPy, not an exception.
    """
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency; plain Python otherwise
        return fn
    return cast(_F, numba.njit(cache=True, nogil=True, error_model="numpy")(fn))


def strict(kernel: Any, example: tuple[Any, ...]) -> Any:
    """``kernel`` (a numba dispatcher) compiled for ``example``'s types and for no others.

    After this its dispatcher refuses (``TypeError``) arguments of any other type — an integer,
    strided or read-only array, a list — instead of compiling the kernel for them: a hot path
    lets the dispatcher's own type test be its check, and takes its checked path on the
    ``TypeError``.  (A refusal costs the dispatcher's search, about 0.7 ms here: callers back
    off, :class:`Refusals`.)  Idempotent: a kernel already strict is returned as it is.
    """
    if getattr(kernel, "_can_compile", False):
        import numba

        kernel.compile(tuple(numba.typeof(value) for value in example))
        kernel.disable_compile()
    return kernel


class Refusals:
    """The back-off of a strict kernel's caller: after a refused call, skip 16, 64, ... 4096.

    ``waiting`` is the number of calls still to take the checked path without trying the
    kernel (a per-call hot path reads it, and calls ``skip()`` only when it is not 0);
    ``refused()`` records a ``TypeError`` from the kernel.  (A caller whose inputs are always
    of another type then pays the refusal once per 4096 calls.)
    """

    __slots__ = ("_backoff", "waiting")

    #: The longest wait, in calls.
    LONGEST = 4096

    def __init__(self) -> None:
        self._backoff = self.waiting = 0

    def skip(self) -> bool:
        """Whether to skip the kernel this call (counting the call)."""
        if self.waiting:
            self.waiting -= 1
            return True
        return False

    def refused(self) -> None:
        """The kernel refused this call's types: wait longer before the next try."""
        self._backoff = self.waiting = min(4 * self._backoff or 16, self.LONGEST)


_CACHE: dict[str, Callable[..., Any]] = {}


def compiled(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` compiled by :func:`jit` on first use (kept under ``name``)."""
    kernel = _CACHE.get(name)
    if kernel is None:
        kernel = _CACHE[name] = jit(fn)
    return kernel


def kernel(name: str) -> Callable[..., Any]:
    """The compiled kernel ``name`` (a key of :data:`KERNELS`), for a hot loop to keep.

    Calling the returned function skips this module's wrappers (their dictionary look-up and
    float conversions): the caller passes float64 arrays and Python floats itself.
    """
    return compiled(name, KERNELS[name])


class LazyKernel:
    """A class attribute holding :func:`kernel` ``name``, compiled on first access.

    ``_cos_sin = LazyKernel("cos_sin")`` in a class body: the first access through the class
    or an instance compiles the kernel (importing numba then, not when the class is used for
    anything else) and puts it on the class as a plain static attribute, so every later call is
    the kernel's own dispatch, with no wrapper; nothing of it is in an instance's state (pickles
    and copies carry none).
    """

    def __init__(self, name: str) -> None:
        if name not in KERNELS:  # a wrong name fails where the class is defined
            raise KeyError(f"no compiled kernel {name!r}; the kernels are {sorted(KERNELS)}")
        self.name = name
        self.attribute = ""

    def __set_name__(self, owner: type, attribute: str) -> None:
        self.attribute = attribute

    def __get__(self, instance: object, owner: type) -> Callable[..., Any]:
        fn = kernel(self.name)
        setattr(owner, self.attribute, staticmethod(fn))
        return fn


def residuals(
    J: np.ndarray, u: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray
) -> tuple[float, float]:
    """:func:`residuals_reference`, compiled (float64 C- or F-ordered arrays)."""
    eq, box, _ = compiled("residuals", _residuals_loop)(J, u, b, lb, ub)
    return float(eq), float(box)


def residuals_and_scale(
    J: np.ndarray, u: np.ndarray, b: np.ndarray, lb: np.ndarray, ub: np.ndarray
) -> tuple[float, float, float]:
    """:func:`residuals` and ``‖b‖∞`` (the scale of the acceptance tolerance), one pass."""
    eq, box, b_inf = compiled("residuals", _residuals_loop)(J, u, b, lb, ub)
    return float(eq), float(box), float(b_inf)


# ------------------------------------------------------------ the controller's arithmetic
def task_velocity_reference(
    x_d: np.ndarray, x: np.ndarray, xd_dot: np.ndarray, k: float, rho: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(e, b₀)``: ``e = x_d − x`` [m] and ``b₀ = ẋ_d + k|e|^ρ sgn(e)`` [m/s] (2.6)."""
    e = x_d - x
    if rho == 1.0:
        return e, xd_dot + k * e
    return e, xd_dot + k * np.abs(e) ** rho * np.sign(e)


def _task_velocity_loop(
    x_d: np.ndarray,
    x: np.ndarray,
    xd_dot: np.ndarray,
    k: float,
    rho: float,
    e: np.ndarray,
    b0: np.ndarray,
) -> None:
    for i in range(x.size):
        ei = x_d[i] - x[i]
        e[i] = ei
        if rho == 1.0:
            b0[i] = xd_dot[i] + k * ei
        else:
            sign = 1.0 if ei > 0.0 else (-1.0 if ei < 0.0 else ei)  # np.sign: 0 → 0, NaN → NaN
            b0[i] = xd_dot[i] + k * abs(ei) ** rho * sign


def task_velocity(
    x_d: np.ndarray, x: np.ndarray, xd_dot: np.ndarray, k: float, rho: float
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`task_velocity_reference` in one compiled call (two fresh arrays, float64).

    The kernel itself (``kernel("task_velocity")``) writes into ``e`` and ``b0`` passed as
    its last two arguments: returning arrays from compiled code costs more than the loop.
    """
    e, b0 = np.empty(x.size), np.empty(x.size)
    compiled("task_velocity", _task_velocity_loop)(x_d, x, xd_dot, float(k), float(rho), e, b0)
    return e, b0


def adaptation_step_reference(
    a_hat: np.ndarray, dt_gamma: np.ndarray, dJ: np.ndarray, columns: np.ndarray, e: np.ndarray
) -> None:
    """The adaptation law (2.9) over one period, in place: ``â ← â − dt Γ Y(θ, u)ᵀ e``.

    ``dJ`` is the regressor model's Jacobian time variation (its first ``len(e)`` rows, the
    positions, at velocity u), ``columns`` the indices of the parameters' columns in it, so
    ``Y = dJ[:m, columns]``; ``dt_gamma`` is ``dt·diag(Γ)`` [s].
    """
    a_hat -= dt_gamma * (e @ dJ[: e.size])[columns]


def _adaptation_step_loop(
    a_hat: np.ndarray, dt_gamma: np.ndarray, dJ: np.ndarray, columns: np.ndarray, e: np.ndarray
) -> None:
    for c in range(a_hat.size):
        col = columns[c]
        s = 0.0
        for i in range(e.size):
            s += e[i] * dJ[i, col]
        a_hat[c] -= dt_gamma[c] * s


def adaptation_step(
    a_hat: np.ndarray, dt_gamma: np.ndarray, dJ: np.ndarray, columns: np.ndarray, e: np.ndarray
) -> None:
    """:func:`adaptation_step_reference` compiled: ``a_hat`` updated in place, nothing built."""
    compiled("adaptation_step", _adaptation_step_loop)(a_hat, dt_gamma, dJ, columns, e)


def columns_times_reference(dJ: np.ndarray, columns: np.ndarray, e: np.ndarray) -> np.ndarray:
    """``Y(θ, u)ᵀ e = (eᵀ dJ[:m])[columns]``: the regressor's transpose times the error.

    ``dJ`` is the regressor model's Jacobian time variation at velocity u, ``columns`` the
    parameters' columns in it, ``e`` the position error (its first ``m = len(e)`` rows).
    """
    return (e @ dJ[: e.size])[columns]


def _columns_times_loop(
    dJ: np.ndarray, columns: np.ndarray, e: np.ndarray, out: np.ndarray
) -> np.ndarray:
    for c in range(columns.size):
        col = columns[c]
        s = 0.0
        for i in range(e.size):
            s += e[i] * dJ[i, col]
        out[c] = s
    return out


def columns_times(dJ: np.ndarray, columns: np.ndarray, e: np.ndarray) -> np.ndarray:
    """:func:`columns_times_reference` in one compiled call (a fresh array).

    The kernel (``kernel("columns_times")``) writes into its last argument and returns it.
    """
    out = np.empty(columns.size)
    compiled("columns_times", _columns_times_loop)(dJ, columns, e, out)
    return out


def scatter_reference(
    values: np.ndarray, blocks: Sequence[tuple[np.ndarray, np.ndarray]], copy: np.ndarray
) -> None:
    """``block[at[0]] = values[at[1]]`` for each ``(block, at)``, then ``copy[:] = values``.

    ``at`` is a (2, k) integer array: row 0 the places written, row 1 the values written
    there.  A parameter vector written into the blocks of Pinocchio's placements it lives in
    (:class:`rr_toolkit.model.kinematics.KinematicModel`), and kept.  The kernel
    (``kernel("scatter")``) takes two blocks, spelled out:
    ``(values, first, first_at, second, second_at, copy)``.
    """
    for block, at in blocks:
        block[at[0]] = values[at[1]]
    copy[:] = values


def _scatter_loop(
    values: np.ndarray,
    first: np.ndarray,
    first_at: np.ndarray,
    second: np.ndarray,
    second_at: np.ndarray,
    copy: np.ndarray,
) -> None:
    for k in range(first_at.shape[1]):
        first[first_at[0, k]] = values[first_at[1, k]]
    for k in range(second_at.shape[1]):
        second[second_at[0, k]] = values[second_at[1, k]]
    for k in range(values.size):
        copy[k] = values[k]


def euler_step_reference(
    theta: np.ndarray, u: np.ndarray, dt_s: float, velocity: np.ndarray
) -> None:
    """The kinematic plant's period, in place: ``θ ← θ + u·dt_s``, ``velocity[:] = u``."""
    velocity[:] = u
    theta += u * dt_s


def _euler_step_loop(theta: np.ndarray, u: np.ndarray, dt_s: float, velocity: np.ndarray) -> None:
    for i in range(theta.size):
        velocity[i] = u[i]
        theta[i] += u[i] * dt_s


def _cos_sin_loop(theta: np.ndarray, q: np.ndarray, start: int, stride: int) -> None:
    for i in range(theta.size):
        q[start + stride * i] = math.cos(theta[i])
        q[start + stride * i + 1] = math.sin(theta[i])


def cos_sin_reference(theta: np.ndarray, q: np.ndarray, start: int, stride: int) -> None:
    """``q[start + stride·i] = cos θᵢ``, ``q[start + stride·i + 1] = sin θᵢ``, in place.

    The angles of continuous joints in Pinocchio's ``(cos, sin)`` configuration layout.
    """
    stop = start + stride * theta.size
    q[start:stop:stride] = np.cos(theta)
    q[start + 1 : stop + 1 : stride] = np.sin(theta)


def finite_reference(theta: np.ndarray, x: np.ndarray, x_d: np.ndarray, xd_dot: np.ndarray) -> bool:
    """Every entry of the four vectors finite (a controller step's measurements)."""
    return bool(
        np.isfinite(theta).all()
        and np.isfinite(x).all()
        and np.isfinite(x_d).all()
        and np.isfinite(xd_dot).all()
    )


def in_range_reference(
    theta: np.ndarray, u: np.ndarray, a_hat: np.ndarray, a0: np.ndarray, limits: np.ndarray
) -> bool:
    """``|â − a⁰|∞ ≤ limits[0]``, ``|θ|∞ ≤ limits[1]`` and ``|u|∞ ≤ limits[2]`` (NaN: False)."""
    return bool(
        np.abs(a_hat - a0).max() <= limits[0]
        and np.abs(theta).max() <= limits[1]
        and np.abs(u).max() <= limits[2]
    )


def _in_range_loop(
    theta: np.ndarray, u: np.ndarray, a_hat: np.ndarray, a0: np.ndarray, limits: np.ndarray
) -> bool:
    for i in range(a_hat.size):
        if not abs(a_hat[i] - a0[i]) <= limits[0]:  # NaN fails every comparison
            return False
    for i in range(theta.size):
        if not abs(theta[i]) <= limits[1]:
            return False
    for i in range(u.size):
        if not abs(u[i]) <= limits[2]:
            return False
    return True


def _finite_loop(theta: np.ndarray, x: np.ndarray, x_d: np.ndarray, xd_dot: np.ndarray) -> bool:
    for vector in (theta, x, x_d, xd_dot):
        for value in vector:
            if not abs(value) < math.inf:  # NaN fails the comparison, ±inf is not below inf
                return False
    return True


def _velocity_box_loop(
    theta: np.ndarray,
    lo_s: np.ndarray,
    hi_s: np.ndarray,
    lo_j: np.ndarray,
    hi_j: np.ndarray,
    a: float,
    rows: np.ndarray,
) -> None:
    n = theta.size  # speed limits [lo_s, hi_s], angle limits [lo_j, hi_j], gain a = α
    lb = rows[0]  # Ω written into rows (2, n): lb, then ub
    ub = rows[1]
    for i in range(n):
        lo, hi = lo_s[i], hi_s[i]
        v = a * (lo_j[i] - theta[i])
        if v > lo or v != v:  # np.maximum: NaN propagates
            lo = v
        v = a * (hi_j[i] - theta[i])
        if v < hi or v != v:
            hi = v
        if lo > hi:  # empty: collapse onto the nearest feasible speed
            mid = lo if lo > hi_s[i] else hi
            mid = min(max(mid, lo_s[i]), hi_s[i])
            lo = hi = mid
        lb[i] = lo
        ub[i] = hi


def velocity_box(
    theta: np.ndarray,
    speed_lower: np.ndarray,
    speed_upper: np.ndarray,
    joint_lower: np.ndarray,
    joint_upper: np.ndarray,
    alpha: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Ω of (2.10c) with the angle limits, compiled: ``(lb, ub)`` [rad/s].

    They are the two rows of one fresh (2, n) array (the kernel writes into the one it is given).

    The reference is :func:`rr_toolkit.qp.problem.velocity_box` (with ``joint_limits`` and
    ``alpha`` given; ``alpha > 0`` is checked where the controller is configured).
    """
    kernel = compiled("velocity_box", _velocity_box_loop)
    rows = np.empty((2, theta.size))
    kernel(theta, speed_lower, speed_upper, joint_lower, joint_upper, float(alpha), rows)
    return rows[0], rows[1]


#: Name -> the loop that :func:`kernel` compiles (each has a ``*_reference`` above).
KERNELS: dict[str, Callable[..., Any]] = {
    "residuals": _residuals_loop,
    "task_velocity": _task_velocity_loop,
    "adaptation_step": _adaptation_step_loop,
    "columns_times": _columns_times_loop,
    "cos_sin": _cos_sin_loop,
    "euler_step": _euler_step_loop,
    "scatter": _scatter_loop,
    "in_range": _in_range_loop,
    "finite": _finite_loop,
    "velocity_box": _velocity_box_loop,
}
