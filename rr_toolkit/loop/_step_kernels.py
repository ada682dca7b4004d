"""One control period as one compiled call: the kernel of :mod:`rr_toolkit.loop.compiled_step`.

Imported lazily (it imports numba).  :func:`exact_step` is the controller's whole period for
the ``exact`` solver's hot path, the same arithmetic as the Python path in the same order:

1. ``e = x_d − x`` and ``b₀ = ẋ_d + k|e|^ρ sgn(e)`` (the compiled ``task_velocity`` kernel
   of :mod:`rr_toolkit.core.compiled`), and for the pose task the rows ``ω_d + k_o e_o``;
2. Ĵ from the estimate's chain (:mod:`rr_toolkit.model._chain_kernels`, equal to Pinocchio's
   frame Jacobian to 1e-12);
3. the ``exact`` solver's semismooth Newton from its carried box pattern
   (:func:`rr_toolkit.qp._box_kernels.pdas`) and the base solver's answer check (residuals and
   acceptance tolerance, :func:`rr_toolkit.qp.contract._answer_check_loop`);
4. the controller's command: a usable answer outside Ω by more than 1e-12 is clipped onto it;
5. the adaptation law (2.9) over the regressor Y(θ, u) of the same chain poses (Y does not
   depend on â), and â written into the estimate's chain.

Whatever the hot path does not cover — the Newton iteration fails (infeasible, singular, no
convergence), the answer fails its check, a clip under the ``fallback`` policy, a non-finite
input — returns :data:`PYTHON_PATH` with every state (pattern, â, chain) as it was, so that
the Python step then runs the period from the same state and gives exactly its answer.
"""

from __future__ import annotations

import numpy as np

from rr_toolkit.core.compiled import KERNELS, jit
from rr_toolkit.model._chain_kernels import (
    jacobian_columns,
    poses,
    regressor_columns,
    write_parameters,
)
from rr_toolkit.qp._box_kernels import pdas
from rr_toolkit.qp.contract import _answer_check_loop

__all__ = ["DONE", "PYTHON_PATH", "SETTINGS", "STATS", "exact_step"]

#: :func:`exact_step`'s outcomes: the period is done, or the Python step must run it.
DONE, PYTHON_PATH = 0, 1

#: Positions in the ``settings`` array: gains, the Newton's cap and tolerance, the answer
#: check's ``(a, r, floor)``, flags (warm start, adapt, clip policy).
SETTINGS = (
    "k",
    "rho",
    "k_o",
    "max_iter",
    "tol",
    "check_a",
    "check_r",
    "check_floor",
    "warm_start",
    "adapt",
    "clip",
)
#: Positions in the ``stats`` output: Newton iterations, its residual, the answer check's
#: equality residual and box violation, the amount clipped [rad/s].
STATS = ("iterations", "equality_residual", "eq", "box", "clip")

_task_velocity = jit(KERNELS["task_velocity"])
_answer_check = jit(_answer_check_loop)


@jit
def exact_step(
    theta: np.ndarray,
    x: np.ndarray,
    x_d: np.ndarray,
    xd_dot: np.ndarray,
    orientation: np.ndarray,
    chain: np.ndarray,
    box: np.ndarray,
    pattern: np.ndarray,
    a_hat: np.ndarray,
    settings: np.ndarray,
    out: np.ndarray,
) -> int:
    """One period (see the module docstring); :data:`DONE` or :data:`PYTHON_PATH`.

    ``orientation`` is ``[e_o; ω_d]`` (6,) for the pose task, empty for the position task;
    ``box`` (2, n) is Ω (rows lb, ub); ``settings`` holds :data:`SETTINGS`, then the gain dt Γ
    (l) of the adaptation law.
    ``pattern`` (2, n) int64: row 0 the solver's box pattern (updated), row 1 scratch.  ``out``
    (fresh, float64) receives, in order: Ĵ (m·n, row major), b₀ (m), the solver's u (n), the
    command u (n), λ (m), e (3) and :data:`STATS`.  ``chain`` is the estimate's: ``a_hat`` is
    written into it first, and both are updated in place when the law adapts.
    """
    n = theta.size
    lb, ub = box[0], box[1]
    m = 3 + orientation.size // 2
    jac = out[: m * n].reshape((m, n))
    at = m * n
    b0, u, cmd = out[at : at + m], out[at + m : at + m + n], out[at + m + n : at + m + 2 * n]
    lam = out[at + m + 2 * n : at + 2 * m + 2 * n]
    e = out[at + 2 * m + 2 * n : at + 2 * m + 2 * n + 3]
    stats = out[at + 2 * m + 2 * n + 3 :]
    write_parameters(a_hat, chain)  # â as the controller holds it (it may have been set)
    _task_velocity(x_d, x, xd_dot, settings[0], settings[1], e, b0[:3])
    for i in range(m - 3):
        b0[3 + i] = orientation[3 + i] + settings[2] * orientation[i]
    finite, rotations, origins = poses(theta, chain)
    if not finite:
        return PYTHON_PATH
    jacobian_columns(chain, rotations, origins, jac)
    s = pattern[0]
    if settings[8] == 0.0:
        s[:] = 0
    pattern[1, :] = s
    iterations, res = pdas(
        jac, b0, lb, ub, s, int(settings[3]), settings[4], np.empty((m, m)), np.empty(m), u, lam
    )
    if iterations == 0:
        s[:] = pattern[1]
        return PYTHON_PATH
    eq, outside, tol = _answer_check(jac, u, b0, lb, ub, settings[5], settings[6], settings[7])
    if not (eq <= tol and outside <= tol) or (outside > 1e-12 and settings[10] == 0.0):
        s[:] = pattern[1]
        return PYTHON_PATH
    clip = 0.0
    for j in range(n):
        cmd[j] = u[j]
    if outside > 1e-12:  # clip onto Ω, as qp.project
        clip = outside
        for j in range(n):
            cmd[j] = min(max(u[j], lb[j]), ub[j])
    stats[0], stats[1], stats[2], stats[3], stats[4] = iterations, res, eq, outside, clip
    if settings[9] != 0.0:
        y = np.empty((3, a_hat.size))
        regressor_columns(cmd, chain, rotations, y)
        for c in range(a_hat.size):
            total = 0.0
            for i in range(3):
                total += e[i] * y[i, c]
            a_hat[c] -= settings[len(SETTINGS) + c] * total
        write_parameters(a_hat, chain)
    return DONE
