"""The closed loop's cycles in one compiled call (:mod:`rr_toolkit.loop.compiled_loop`).

Imported lazily (it imports numba).  :func:`cycles` runs cycles ``start … stop − 1`` of a run on
the kinematic plant, each what :func:`rr_toolkit.loop.simulator.simulate`'s Python loop does,
in the same order:

1. the measurement: x(θ) of the TRUE chain (:mod:`rr_toolkit.model._chain_kernels`, equal to
   Pinocchio to 1e-12), plus the run's noise row (drawn before the run, as the Python loop
   reads it); for the pose task R(θ) and ``e_o = log₃(R_d Rᵀ)`` (:func:`log3`);
2. the controller's period: Ω (fixed, or (2.10c) with the angle limits: the compiled
   ``velocity_box``), then :func:`rr_toolkit.loop._step_kernels.period` (e, b₀, Ĵ, the solve,
   the answer check, the clip, the adaptation and the parameter write) or, for the RNN,
   :func:`rr_toolkit.loop._rnn_step_kernels.rnn_period`;
3. the sane range of the run on θ, the solver's answer and â (the compiled ``in_range``);
4. the log row, and the plant's step ``θ ← θ + u·dt`` (the compiled ``euler_step``).

A cycle the kernel does not cover — the period returns ``PYTHON_PATH``, or the orientation
error is within 0.1 rad of π (where ``log₃`` needs Pinocchio's own branch) — ends the call
with every state as the cycle found it: the Python loop runs that cycle and calls again.

**Timing.**  ``ticks[k]`` counts the CPU's time-stamp counter (``llvm.readcyclecounter``)
around the controller's part of cycle k (Ω and the period: what the Python path's
``step_time_s`` covers, without the measurement, the log and the plant), when ``use_ticks``;
the caller scales them to seconds by the call's own ``time.perf_counter`` duration
(:class:`rr_toolkit.loop.compiled_loop.CompiledLoop`).  Where the counter is not a plain
user-space read (not x86-64), ``use_ticks`` is 0 and the ticks stay 0.

**Cache caveat** (as in :mod:`rr_toolkit.loop._step_kernels`): numba's on-disk cache keys
:func:`cycles` on this file only; an edit in a kernel it calls (the period, the chain, the core
kernels) alone leaves it stale until this file changes or ``__pycache__/_loop_kernels.*.nb*``
are removed.  tests/loop/test_compiled_loop.py compares the engines, so staleness shows there.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, cast

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from rr_toolkit.core.compiled import KERNELS, jit
from rr_toolkit.loop._rnn_step_kernels import rnn_period
from rr_toolkit.loop._step_kernels import BASELINE, period
from rr_toolkit.loop._step_layout import DIVERGED, DONE, KIND_CODES, PYTHON_PATH
from rr_toolkit.model._chain_kernels import forward
from rr_toolkit.model._chain_layout import PARENT

__all__ = ["LOG3_PI_MARGIN", "cycles", "log3"]

#: The RNN's code in :func:`cycles`' ``kind`` (after the period kernel's EXACT and BASELINE).
RNN = KIND_CODES["rnn"]
#: Within this angle of π [rad] the orientation error is left to Pinocchio's ``log3`` (there
#: θ/sin θ amplifies the rounding of R: 3e-12 at 0.011 rad from π, 1e-14 at 0.1 rad).
LOG3_PI_MARGIN = 0.1

_velocity_box = jit(KERNELS["velocity_box"])
_in_range = jit(KERNELS["in_range"])
_euler_step = jit(KERNELS["euler_step"])


def _cycle_counter(typingctx: Any) -> tuple[Any, Callable[..., Any]]:
    """The CPU's cycle counter (``llvm.readcyclecounter``; rdtsc on x86-64), as an intrinsic."""
    del typingctx

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        del context, signature, args
        counter = builder.module.declare_intrinsic(
            "llvm.readcyclecounter", fnty=ir.FunctionType(ir.IntType(64), [])
        )
        return builder.call(counter, [])

    return types.int64(), codegen


#: :func:`_cycle_counter` callable from the kernels: ``_ticks() -> int``.
_ticks = cast(Callable[[], int], intrinsic(_cycle_counter))


@jit
def log3(rotation: np.ndarray, out: np.ndarray) -> bool:
    """``out = log₃(rotation)`` [rad], as ``pinocchio.log3``; False within 0.1 rad of π.

    θ = acos((tr R − 1)/2) and ``out = θ/(2 sin θ)·vee(R − Rᵀ)`` (½·vee below 1e-5 rad, where
    θ/sin θ = 1 to 2e-11); near π that formula loses its digits and the caller uses Pinocchio.
    """
    cosine = 0.5 * (rotation[0, 0] + rotation[1, 1] + rotation[2, 2] - 1.0)
    angle = math.acos(min(1.0, max(-1.0, cosine)))
    if not angle < math.pi - LOG3_PI_MARGIN:  # NaN too
        return False
    half = 0.5 * angle / math.sin(angle) if angle > 1e-5 else 0.5
    out[0] = half * (rotation[2, 1] - rotation[1, 2])
    out[1] = half * (rotation[0, 2] - rotation[2, 0])
    out[2] = half * (rotation[1, 0] - rotation[0, 1])
    return True


@jit
def _measure(
    theta: np.ndarray,
    true_chain: np.ndarray,
    rotations: np.ndarray,
    origins: np.ndarray,
    x_true: np.ndarray,
    rotation: np.ndarray,
) -> None:
    """x(θ) and R(θ) of the TRUE chain into ``x_true`` (3,) and ``rotation`` (3, 3)."""
    forward(theta, true_chain, rotations, origins)
    frame = int(true_chain[0, PARENT])
    for i in range(3):
        x_true[i] = origins[frame, i]
        for c in range(3):
            rotation[i, c] = rotations[frame, i, c]


@jit
def _orientation(
    rotation: np.ndarray, desired: np.ndarray, relative: np.ndarray, orientation: np.ndarray
) -> bool:
    """``orientation = [log₃(R_d Rᵀ); ω_d]`` from ``desired`` = [R_d row major; ω_d] (12,)."""
    for i in range(3):
        for c in range(3):
            total = 0.0
            for j in range(3):
                total += desired[3 * i + j] * rotation[c, j]
            relative[i, c] = total
    for i in range(3):
        orientation[3 + i] = desired[9 + i]
    return log3(relative, orientation[:3])


@jit
def _period(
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
    network: tuple[np.ndarray, np.ndarray, np.ndarray],
    out: np.ndarray,
) -> int:
    """The controller's period of ``kind``: the period kernel's, or the RNN's own."""
    if kind == RNN:
        rnn, state, buf = network
        return rnn_period(theta, x, x_d, xd_dot, orientation, chain, box, a_hat, settings, rnn,
                          state, buf, out)  # fmt: skip
    return period(kind, theta, x, x_d, xd_dot, orientation, chain, box, pattern, a_hat,
                  settings, out)  # fmt: skip


@jit
def cycles(
    kind: int,
    start: int,
    stop: int,
    state: tuple[np.ndarray, np.ndarray],
    chains: tuple[np.ndarray, np.ndarray],
    path: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    box: np.ndarray,
    pattern: np.ndarray,
    a_hat: np.ndarray,
    constants: tuple[np.ndarray, np.ndarray, np.ndarray],
    network: tuple[np.ndarray, np.ndarray, np.ndarray],
    out: np.ndarray,
    log: tuple[np.ndarray, ...],
    counts: np.ndarray,
) -> tuple[int, int]:
    """Cycles ``start … stop − 1`` (see the module docstring); ``(next cycle, outcome)``.

    Arguments (n joints, m task rows, l parameters, K cycles of the run):

    * ``kind``: :data:`~rr_toolkit.loop._step_layout.KIND_CODES`' exact, baseline or rnn;
    * ``state``: θ and θ̇ (n each) of the plant, updated in place;
    * ``chains``: the TRUE chain and the estimate's (the period's ``chain``);
    * ``path``: x_d (K, 3), ẋ_d (K, 3), the noise rows (K, 3) or (0, 3), and the pose task's
      ``[R_d row major; ω_d]`` rows (K, 12) or (0, 12) for the position task;
    * ``box`` (2, n): Ω's rows, fixed, or overwritten each cycle when ``limits`` has rows;
    * ``pattern``, ``a_hat``, ``out``: as :func:`~rr_toolkit.loop._step_kernels.period`'s;
    * ``constants``: the period's ``settings``; ``limits`` (4, n) speed lower/upper and angle
      lower/upper (or (0, n): Ω fixed); ``run`` = [dt, α, use_ticks, a_limit, θ_limit,
      u_limit, a⁰ (l)...] with the status codes of OPTIMAL, INFEASIBLE, INACCURATE after a⁰;
    * ``network``: the RNN's settings, carried ξ and buffer (``rnn_period``'s), or empties;
    * ``log``: the log's x, θ, u, lb, ub, b₀, Ĵu, â, e_o, status, iterations, clip, ticks;
    * ``counts`` (int64, 2): cycles clipped onto Ω and the ticks of the whole call, added to.

    The outcome: :data:`DONE` (``stop`` reached), :data:`PYTHON_PATH` (the next cycle is the
    Python loop's) or :data:`DIVERGED` (the next cycle's state left the sane range: its period
    ran — â, the pattern and ``out`` are after it — but nothing of it was logged).
    """
    settings, limits, run = constants
    (true_chain, chain), (x_d, xd_dot, noise, desired), log_ticks = chains, path, log[12]
    (theta, velocity), n, l = state, state[0].size, a_hat.size
    dt, alpha, use_ticks = run[0], run[1], run[2] != 0.0
    first = _ticks() if use_ticks else 0  # the counter read only where it is rdtsc
    sane, a0, codes = run[3:6], run[6 : 6 + l], run[6 + l :]
    m = 6 if desired.shape[0] else 3
    rows = int(true_chain[0, PARENT]) + 1
    rotations, origins = np.empty((rows, 3, 3)), np.empty((rows, 3))
    x_true, x, rotation, relative = np.empty(3), np.empty(3), np.empty((3, 3)), np.empty((3, 3))
    orientation = np.empty(6 if m == 6 else 0)
    at = m * n  # where b₀ starts in ``out``, then u, the second n-vector, λ, e, stats
    k, outcome = start, DONE
    while k < stop:
        _measure(theta, true_chain, rotations, origins, x_true, rotation)
        for i in range(3):
            x[i] = x_true[i] + noise[k, i] if noise.shape[0] else x_true[i]
        if m == 6 and not _orientation(rotation, desired[k], relative, orientation):
            outcome = PYTHON_PATH  # e_o near π: Pinocchio's log3 (the Python cycle)
            break
        tick = _ticks() if use_ticks else 0
        if limits.shape[0]:
            _velocity_box(theta, limits[0], limits[1], limits[2], limits[3], alpha, box)
        code = _period(kind, theta, x, x_d[k], xd_dot[k], orientation, chain, box, pattern,
                       a_hat, settings, network, out)  # fmt: skip
        log_ticks[k] = _ticks() - tick if use_ticks else 0
        if code != DONE:
            outcome = PYTHON_PATH
            break
        solver_u = out[at + m : at + m + n]
        if not _in_range(theta, solver_u, a_hat, a0, sane):
            outcome = DIVERGED
            break
        command = out[at + m + n : at + m + 2 * n] if kind != BASELINE else solver_u
        _record(k, kind, m, theta, x_true, command, a_hat, box, out, orientation, codes, log)
        counts[0] += 1 if out[at + 2 * m + 2 * n + 5] > 0.0 else 0  # the clip stat
        _euler_step(theta, command, dt, velocity)
        k += 1
    counts[1] += _ticks() - first if use_ticks else 0
    return k, outcome


@jit
def _record(
    k: int,
    kind: int,
    m: int,
    theta: np.ndarray,
    x_true: np.ndarray,
    command: np.ndarray,
    a_hat: np.ndarray,
    box: np.ndarray,
    out: np.ndarray,
    orientation: np.ndarray,
    codes: np.ndarray,
    log: tuple[np.ndarray, ...],
) -> None:
    """Cycle k's row of the log (Ĵu computed here, the simulator's ``qp.J @ u``)."""
    log_x, log_theta, log_u, log_lb, log_ub, log_b0, log_ju, log_a = log[:8]
    log_eo, log_status, log_iterations, log_clip = log[8:12]
    n = theta.size
    at = m * n
    stats = out[at + 2 * m + 2 * n + 3 :]
    for i in range(3):
        log_x[k, i] = x_true[i]
        if m == 6:
            log_eo[k, i] = orientation[i]
    for j in range(n):
        log_theta[k, j] = theta[j]
        log_u[k, j] = command[j]
        log_lb[k, j] = box[0, j]
        log_ub[k, j] = box[1, j]
    for i in range(m):
        log_b0[k, i] = out[at + i]
        total = 0.0
        for j in range(n):
            total += out[i * n + j] * command[j]
        log_ju[k, i] = total
    for c in range(a_hat.size):
        log_a[k, c] = a_hat[c]
    if kind == BASELINE:
        proof = stats[7]
        log_status[k] = int(codes[0] if proof == -2 else codes[1] if proof >= 0 else codes[2])
    elif kind == RNN:  # its steps, and OPTIMAL or INACCURATE
        log_status[k] = int(codes[0] if stats[6] == 0.0 else codes[2])
        log_iterations[k] = int(stats[3])
    else:
        log_status[k] = int(codes[0])
        log_iterations[k] = int(stats[3])
    log_clip[k] = stats[2]
