"""One control period as one compiled call: the kernel of :mod:`rr_toolkit.loop.compiled_step`.

Imported lazily (it imports numba).  :func:`period` is the controller's whole period for the
``exact`` solver's hot path (and the JMPI/DLS baselines' answer in step 3), the same arithmetic
as the Python path in the same order:

1. ``e = x_d − x`` and ``b₀ = ẋ_d + k|e|^ρ sgn(e)`` (the compiled ``task_velocity`` kernel
   of :mod:`rr_toolkit.core.compiled`), and for the pose task the rows ``ω_d + k_o e_o``;
2. Ĵ from the estimate's chain (:mod:`rr_toolkit.model._chain_kernels`, equal to Pinocchio's
   frame Jacobian to 1e-12);
3. the ``exact`` solver's semismooth Newton from its carried box pattern
   (:func:`rr_toolkit.qp._box_kernels.pdas`) and the base solver's answer check (residuals and
   acceptance tolerance, :func:`rr_toolkit.qp.contract._answer_check_loop`);
4. the controller's command: a usable answer outside Ω by more than 1e-12 is clipped onto it;
5. the adaptation law — every built-in one (``chapter`` (2.9), ``feasible-only``,
   ``dead-zone``, ``sigma``, ``projection``; ``off``) with its Python ``update``'s arithmetic
   (:func:`_update`) — over the regressor Y(θ, u) of the same chain poses (Y does not depend
   on â), and â written into the estimate's chain;
6. (:func:`period_stored`, the public ``Controller.step``'s) â written into the estimate's
   Pinocchio placements too, when the law updated it — what ``KinematicModel.set_parameters``
   does with its compiled store (the ``scatter`` kernel of :mod:`rr_toolkit.core.compiled`).

**Cache caveat.**  numba's on-disk cache (``cache=True``) keys a kernel on its own file only:
:func:`period` compiles in the kernels it calls from :mod:`rr_toolkit.model._chain_kernels`,
:mod:`rr_toolkit.qp._box_kernels`, :mod:`rr_toolkit.solvers._baseline_kernels` and
:mod:`rr_toolkit.qp.contract`, and an edit there alone leaves the cached :func:`period` stale
until this file changes or the ``__pycache__/_step_kernels.*.nb*`` files are removed (the
same for the constants of :mod:`rr_toolkit.loop._step_layout`, frozen in at compile time).
When testing an edit of a callee in another file, remove those files first.
tests/loop/test_compiled_step.py compares the two engines, so a stale cache shows there.

Whatever the hot path does not cover — the Newton iteration fails (infeasible, singular, no
convergence), the answer fails its check, a clip under the ``fallback`` policy, a non-finite
input — returns :data:`PYTHON_PATH` with every state (pattern, â, chain) as it was, so that
the Python step then runs the period from the same state and gives exactly its answer.
"""

from __future__ import annotations

import math

import numpy as np

from rr_toolkit.core.compiled import KERNELS, jit
from rr_toolkit.loop._step_layout import (
    ADAPT,
    ADAPTED,
    CLIP,
    CLIPPED,
    GAIN,
    HEADER,
    LAW_CODES,
    STATS,
    WRONG_INPUT,
)
from rr_toolkit.model._chain_kernels import (
    jacobian_columns,
    poses,
    regressor_columns,
    write_parameters,
)
from rr_toolkit.qp._box_kernels import pdas
from rr_toolkit.qp.contract import _answer_check_loop
from rr_toolkit.solvers._baseline_kernels import baseline

__all__ = [
    "BASELINE",
    "DONE",
    "EXACT",
    "PYTHON_PATH",
    "period",
    "period_public",
    "period_stored",
]

#: The kernels' outcomes: the period is done, or the Python step must run it (for
#: :func:`period_public` also ``_step_layout.WRONG_INPUT`` and ``CLIPPED``).
DONE, PYTHON_PATH = 0, 1
#: How many stats end a period's ``out``.
_STATS = len(STATS)
#: Where the pattern starts in the packed ``ints`` (after its header).
_HEADER = len(HEADER)

_task_velocity = jit(KERNELS["task_velocity"])
_answer_check = jit(_answer_check_loop)
_scatter = jit(KERNELS["scatter"])
_velocity_box = jit(KERNELS["velocity_box"])


@jit
def _views(
    n: int, m: int, out: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``out``'s parts: Ĵ (m, n), b₀ (m), u (n), a second n-vector, an m-vector, e (3), stats."""
    at = m * n
    jac = out[:at].reshape((m, n))
    b0, u, cmd = out[at : at + m], out[at + m : at + m + n], out[at + m + n : at + m + 2 * n]
    lam = out[at + m + 2 * n : at + 2 * m + 2 * n]
    e = out[at + 2 * m + 2 * n : at + 2 * m + 2 * n + 3]
    return jac, b0, u, cmd, lam, e, out[at + 2 * m + 2 * n + 3 :]


@jit
def _prologue(
    theta: np.ndarray,
    x: np.ndarray,
    x_d: np.ndarray,
    xd_dot: np.ndarray,
    orientation: np.ndarray,
    chain: np.ndarray,
    a_hat: np.ndarray,
    settings: np.ndarray,
    jac: np.ndarray,
    b0: np.ndarray,
    e: np.ndarray,
) -> tuple[bool, np.ndarray]:
    """â into the chain, e and b₀, Ĵ; ``(θ finite, the chain's rotations)``."""
    write_parameters(a_hat, chain)  # â as the controller holds it (it may have been set)
    _task_velocity(x_d, x, xd_dot, settings[0], settings[1], e, b0[:3])
    for i in range(b0.size - 3):
        b0[3 + i] = orientation[3 + i] + settings[2] * orientation[i]
    finite, rotations, origins = poses(theta, chain)
    if finite:
        jacobian_columns(chain, rotations, origins, jac)
    return finite, rotations


@jit
def _adapt(
    cmd: np.ndarray,
    chain: np.ndarray,
    rotations: np.ndarray,
    e: np.ndarray,
    a_hat: np.ndarray,
    settings: np.ndarray,
) -> None:
    """The adaptation law of ``settings`` for a period whose QP was solved (:func:`_update`)."""
    _update(cmd, chain, rotations, e, a_hat, settings, True)


#: The adaptation laws' codes (:data:`rr_toolkit.loop._step_layout.LAW_CODES`).
_OFF, _FEASIBLE_ONLY = LAW_CODES["off"], LAW_CODES["feasible-only"]
_DEAD_ZONE, _SIGMA, _PROJECTION = (
    LAW_CODES["dead-zone"],
    LAW_CODES["sigma"],
    LAW_CODES["projection"],
)


@jit
def _update(
    cmd: np.ndarray,
    chain: np.ndarray,
    rotations: np.ndarray,
    e: np.ndarray,
    a_hat: np.ndarray,
    settings: np.ndarray,
    solved: bool,
) -> bool:
    """The law's update over the chain's Y(θ, u), then â into the chain; whether it updated.

    The arithmetic of the law's Python ``update`` (:mod:`rr_toolkit.loop.adaptation`), with
    ``dt Γ`` and the law's numbers from ``settings`` (:mod:`rr_toolkit.loop._step_layout`):
    ``chapter`` (2.9) ``â ← â − dt Γ Yᵀe``; ``feasible-only`` that when ``solved`` (the
    period's QP solved: no fallback, status optimal); ``dead-zone`` that while ‖e‖ > its
    threshold; ``sigma`` ``â ← a⁰ + exp(−dt Γ σ)(â − a⁰) − dt Γ Yᵀe``; ``projection`` (2.9)
    then the clip onto ``[lower, upper]``.  False (â and the chain untouched) when the law
    holds â (``off``, unsolved, inside the dead zone), as the Python ``update`` returns.
    """
    code = settings[ADAPT]
    if code == _OFF or (code == _FEASIBLE_ONLY and not solved):
        return False
    l = a_hat.size
    at = GAIN + l  # the law's own numbers
    if code == _DEAD_ZONE and math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]) <= settings[at]:
        return False
    y = np.empty((3, l))
    regressor_columns(cmd, chain, rotations, y)
    for c in range(l):
        total = 0.0
        for i in range(3):
            total += e[i] * y[i, c]
        step = settings[GAIN + c] * total
        if code == _SIGMA:
            centre = settings[at + l + c]
            a_hat[c] = centre + settings[at + c] * (a_hat[c] - centre) - step
        else:
            a_hat[c] -= step
            if code == _PROJECTION:  # np.clip: minimum(maximum(â, lower), upper)
                a_hat[c] = min(max(a_hat[c], settings[at + c]), settings[at + l + c])
    write_parameters(a_hat, chain)
    return True


#: The solvers :func:`period` runs.
EXACT, BASELINE = 0, 1


@jit
def period(
    kind: int,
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

    ``kind``: :data:`EXACT` or :data:`BASELINE` (JMPI, DLS).  ``orientation`` is
    ``[e_o; ω_d]`` (6,) for the pose task, empty for the position task; ``box`` (2, n) is Ω
    (rows lb, ub); ``settings`` holds ``SETTINGS`` (``adapt``: the law's code), then the gain
    dt Γ (l) of the adaptation law and its own numbers (:mod:`rr_toolkit.loop._step_layout`).
    ``pattern`` (2, n) int64: row 0 the exact solver's box pattern (updated), row 1 scratch.
    ``out`` (fresh, float64) receives, in order: Ĵ (m·n, row major), b₀ (m), the solver's u
    (n), a second n-vector (exact: the command; baselines: u_raw), an m-vector (exact: λ;
    baselines: the certificate d), e (3) and ``STATS`` (its last, ``adapted``, only when
    ``out`` has room for it).  ``chain`` is the estimate's: ``a_hat`` is written into it
    first, and both are updated in place when the law adapts.
    """
    n = theta.size
    m = 3 + orientation.size // 2
    jac, b0, u, second, vector, e, stats = _views(n, m, out)
    finite, rotations = _prologue(
        theta, x, x_d, xd_dot, orientation, chain, a_hat, settings, jac, b0, e
    )
    if not finite:
        return PYTHON_PATH
    if kind == EXACT:
        code = _exact(jac, b0, box, pattern, settings, u, second, vector, stats)
        command = second
    else:
        code = _baseline(jac, b0, box, settings, u, second, vector, stats)
        command = u
    if code == DONE:  # the baselines' QP is solved when optimal (proof −2, jmpi.result_of)
        solved = kind == EXACT or stats[7] == -2.0
        adapted = _update(command, chain, rotations, e, a_hat, settings, solved)
        if stats.size > ADAPTED:
            stats[ADAPTED] = 1.0 if adapted else 0.0
    return code


@jit
def period_stored(
    kind: int,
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
    joints: np.ndarray,
    joints_at: np.ndarray,
    frames: np.ndarray,
    frames_at: np.ndarray,
    params: np.ndarray,
) -> int:
    """:func:`period`, then â into the estimate's placements if the law updated it (step 6).

    ``joints, joints_at, frames, frames_at`` are the estimate's placement blocks
    (``rr_toolkit.model.kinematics._placement_blocks``) and ``params`` its parameter copy: the
    arguments of its compiled ``set_parameters`` after â.  ``out`` has room for ``STATS``.
    """
    code = period(kind, theta, x, x_d, xd_dot, orientation, chain, box, pattern, a_hat,
                  settings, out)  # fmt: skip
    if code == DONE and out[out.size - _STATS + ADAPTED] != 0.0:
        _scatter(a_hat, joints, joints_at, frames, frames_at, params)
    return code


@jit
def period_public(
    theta: np.ndarray,
    x: np.ndarray,
    x_d: np.ndarray,
    xd_dot: np.ndarray,
    a_hat: np.ndarray,
    floats: np.ndarray,
    ints: np.ndarray,
    out: np.ndarray,
    joints: np.ndarray,
    frames: np.ndarray,
    params: np.ndarray,
) -> int:
    """The public ``Controller.step``'s position-task period (:mod:`rr_toolkit.loop.hot_step`).

    ``floats``, ``ints``: the period's packed arrays (``_step_layout.packed``: the chain,
    settings, Ω, the pattern, and in ``ints``' tail the estimate's placement index pairs, as
    many as its header says).  The lengths are checked first (:data:`WRONG_INPUT`, nothing
    touched: θ of n, x, x_d, ẋ_d of 3, â of l = ``params``' size); Ω is the packed fixed rows,
    or with angle limits computed into ``out``'s last 2n.  Then :func:`period_stored` runs on
    ``out``'s head (all but its last n + l, and those 2n) and for a done period the command and
    â are copied into the n + l after it (the result's own arrays).
    """
    kind, n, rows, width = ints[0], ints[1], ints[2], ints[3]
    length, k_joints, k_frames, limits = ints[4], ints[5], ints[6], ints[7]
    l = params.size  # noqa: E741 - the chapter's l
    tail = n + l + (2 * n if limits else 0)  # command, â, and Ω's rows when it has limits
    if not (
        theta.size == n
        and x.size == 3
        and x_d.size == 3
        and xd_dot.size == 3
        and a_hat.size == l
        and out.size > tail
    ):
        return WRONG_INPUT
    size = out.size - tail
    at = rows * width
    chain = floats[:at].reshape((rows, width))
    settings = floats[at : at + length]
    at += length
    if limits:  # (2.10c) at this θ, into out's last 2n (the period's QP holds them)
        box = out[size + n + l :].reshape((2, n))
        lim = floats[at + 2 * n : at + 6 * n]
        _velocity_box(theta, lim[:n], lim[n : 2 * n], lim[2 * n : 3 * n], lim[3 * n :],
                      floats[at + 6 * n], box)  # fmt: skip
    else:
        box = floats[at : at + 2 * n].reshape((2, n))
    head = _HEADER
    pattern = ints[head : head + 2 * n].reshape((2, n))
    head += 2 * n
    joints_at = ints[head : head + 2 * k_joints].reshape((2, k_joints))
    head += 2 * k_joints
    frames_at = ints[head : head + 2 * k_frames].reshape((2, k_frames))
    part = out[:size]
    code = period_stored(kind, theta, x, x_d, xd_dot, np.empty(0), chain, box, pattern, a_hat,
                         settings, part, joints, joints_at, frames, frames_at, params)  # fmt: skip
    if code == DONE:
        first = 3 * n + 3 + (n if kind == EXACT else 0)  # the exact solver's command, or u
        out[size : size + n] = part[first : first + n]
        out[size + n : size + n + l] = a_hat
        if part[size - _STATS + CLIP] > 0.0:
            return CLIPPED
    return code


@jit
def _exact(
    jac: np.ndarray,
    b0: np.ndarray,
    box: np.ndarray,
    pattern: np.ndarray,
    settings: np.ndarray,
    u: np.ndarray,
    cmd: np.ndarray,
    lam: np.ndarray,
    stats: np.ndarray,
) -> int:
    """The exact solver's Newton from its pattern, the answer check, the clip onto Ω.

    ``STATS`` s0, s1: Newton iterations and residual.  :data:`PYTHON_PATH` (the pattern
    restored) when the Newton fails, the answer fails its check, or it is outside Ω under the
    ``fallback`` policy.
    """
    m, n = jac.shape
    lb, ub = box[0], box[1]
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
    stats[0], stats[1], stats[2], stats[3], stats[4] = eq, outside, clip, iterations, res
    return DONE


@jit
def _baseline(
    jac: np.ndarray,
    b0: np.ndarray,
    box: np.ndarray,
    settings: np.ndarray,
    u: np.ndarray,
    u_raw: np.ndarray,
    d: np.ndarray,
    stats: np.ndarray,
) -> int:
    """A JMPI/DLS answer (their own clipped one, applied as published) and its checks.

    ``STATS`` s0–s4: the baseline kernel's ``(clipped, amount, ‖Ju − b‖∞, ‖Ju_raw − b‖∞,
    proof)``.  :data:`PYTHON_PATH` when the m×m factorisation is refused (the solver's pinv /
    LU path), when an optimal answer fails its check, or when the status would rest on a
    round-off direction (``b − J u_raw`` at round-off level and the answer not optimal).
    """
    lb, ub = box[0], box[1]
    solved, clipped, amount, eq, eq_raw, proof = baseline(
        jac, b0, lb, ub, settings[11], True, settings[12], u_raw, u, d
    )
    if not solved:
        return PYTHON_PATH
    scale = 0.0
    for i in range(b0.size):
        scale = max(scale, abs(b0[i]))
    if proof != -2 and eq_raw <= 1e-9 * (1.0 + scale):
        # The certificate search's first candidate b − J u_raw is round-off here: its direction
        # (and so the status, infeasible or inaccurate) follows the last bits of Ĵ, which differ
        # from Pinocchio's; the Python path gives its own answer.
        return PYTHON_PATH
    check_eq, outside, tol = _answer_check(
        jac, u, b0, lb, ub, settings[5], settings[6], settings[7]
    )
    if proof == -2 and not (check_eq <= tol and outside <= tol):
        return PYTHON_PATH  # BaseSolver's check of an optimal answer: the Python path decides
    if not (math.isfinite(check_eq) and outside <= 1e-12):
        return PYTHON_PATH  # not finite, or outside Ω: the controller's policies decide
    stats[0], stats[1], stats[2] = check_eq, outside, 0.0
    stats[3], stats[4], stats[5], stats[6], stats[7] = clipped, amount, eq, eq_raw, proof
    return DONE
