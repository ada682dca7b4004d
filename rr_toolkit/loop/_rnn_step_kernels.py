"""The RNN's control period as one compiled call: the ``rnn`` kind of :mod:`.compiled_step`.

Imported lazily (it imports numba).  :func:`rnn_period` is
:meth:`rr_toolkit.loop.controller.Controller._advance` with the RNN solver
(:class:`rr_toolkit.solvers.rnn.RNNSolver`, ``kernel = "compiled"``) in either use, the same
arithmetic in the same order:

1. e, b₀ and Ĵ: :func:`rr_toolkit.loop._step_kernels._prologue` (the ``exact`` kind's);
2. the RNN's own compiled integration (:func:`rr_toolkit.solvers._rnn_kernels.run`) from its
   carried state ξ = [u; λ] (zeroed first without ``warm_start``): *track* use integrates one
   horizon (its steps and k = h/ε as :meth:`RNNSolver._track_steps` gives them), status
   OPTIMAL when the KKT residual is ≤ ``tol``, else INACCURATE; *converge* use integrates
   until the residual is ≤ ``tol`` (status OPTIMAL), for at most ``steps`` steps;
3. an OPTIMAL answer's check (:meth:`BaseSolver._check` with the RNN's acceptance tolerance
   ``10·tol·(1 + ‖b‖∞)``); the residuals the controller's Ω policy reads;
4. the command: an answer outside Ω by more than 1e-12 clipped onto it (``clip`` policy);
5. the adaptation law: :func:`rr_toolkit.loop._step_kernels._adapt`.

The carried state is written back only when the period is done.  Whatever the hot path does not
cover returns :data:`PYTHON_PATH` with the state, â and the chain as they were, so that the
Python step runs the period from the same state and gives exactly its answer: a non-finite θ,
u or λ (the network diverged: the Python path applies it and the simulator reports it), an
OPTIMAL answer failing its check (the Python path demotes it to ERROR), a converge use not done
within ``steps`` (the Python path reads the clock for its time limit, or gives MAX_ITER and the
fallback policy), an answer outside Ω under the ``fallback`` policy.

**Cache caveat**: as for :mod:`._step_kernels` (this file's cache goes stale when only a kernel
it calls in another file changes).
"""

from __future__ import annotations

import math

import numpy as np

from rr_toolkit.core.compiled import jit
from rr_toolkit.loop._step_kernels import (
    DONE,
    PYTHON_PATH,
    _adapt,
    _answer_check,
    _prologue,
    _views,
)
from rr_toolkit.loop._step_layout import RNN_SETTINGS
from rr_toolkit.solvers._rnn_kernels import run

__all__ = ["DONE", "PYTHON_PATH", "rnn_period"]

#: Where the RNN's settings sit in its ``rnn`` array.
_K, _INTEGRATOR, _CONVERGE, _STEPS, _EVERY, _TOL, _WARM = (
    RNN_SETTINGS.index(name)
    for name in ("k", "integrator", "converge", "steps", "check_every", "tol", "warm_start")
)


@jit
def rnn_period(
    theta: np.ndarray,
    x: np.ndarray,
    x_d: np.ndarray,
    xd_dot: np.ndarray,
    orientation: np.ndarray,
    chain: np.ndarray,
    box: np.ndarray,
    a_hat: np.ndarray,
    settings: np.ndarray,
    rnn: np.ndarray,
    state: np.ndarray,
    buf: np.ndarray,
    out: np.ndarray,
) -> int:
    """One period with the RNN (see the module docstring); :data:`DONE` or :data:`PYTHON_PATH`.

    Arguments (all float64 arrays):

    * ``theta`` (n) [rad], ``x``, ``x_d`` (3) [m], ``xd_dot`` (3) [m/s];
    * ``orientation``: ``[e_o; ω_d]`` (6) [rad, rad/s] for the pose task, empty (0) for the
      position task (m = 3 + size/2);
    * ``chain``: the estimate's chain array (:meth:`SerialChain.with_parameters`); ``a_hat`` (l)
      is written into it first, and both are updated in place when the law adapts;
    * ``box`` (2, n): Ω as rows lb, ub [rad/s];
    * ``settings``: the controller's ``SETTINGS``, then the law's gain and numbers
      (:mod:`rr_toolkit.loop._step_layout`; of ``SETTINGS`` this kernel reads k, rho, k_o,
      adapt (the law's code) and clip);
    * ``rnn`` (7): the RNN's ``RNN_SETTINGS`` (same module): k = h/ε, integrator code (the order of
      ``rnn.INTEGRATORS``), converge (0 track, 1 converge), steps (track: per period; converge:
      the cap of this call), check_every, tol, warm_start (0/1);
    * ``state`` (n + m): the carried ξ = [u; λ] (``RNNSolver._stepper.x``), updated in place
      only when DONE is returned; zero when the solver carries none (``_has_state`` false:
      the caller zeroes it, and sets ``_has_state`` after a DONE, as
      :meth:`CompiledStep._rnn_state` and ``_finish`` do);
    * ``buf``: the RNN's kernel buffer, length 2nm + 2n + m + 5(n + m) (``_Stepper.buf``;
      scratch);
    * ``out`` (float64, length mn + 2m + 2n + 3 + len(STATS)): receives Ĵ (m·n, row major),
      b₀ (m), the solver's u (n), the command (n: u, or u clipped onto Ω), λ (m), e (3) and
      ``STATS``: eq, box violation, clip [rad/s], then steps, kkt_residual, the run's box
      violation, status (0 OPTIMAL, 1 INACCURATE), 0 (``adapted`` not written: the law's
      update is :func:`_adapt`'s).
    """
    n = theta.size
    m = 3 + orientation.size // 2
    jac, b0, u, cmd, lam, e, stats = _views(n, m, out)
    finite, rotations = _prologue(
        theta, x, x_d, xd_dot, orientation, chain, a_hat, settings, jac, b0, e
    )
    if not finite:
        return PYTHON_PATH
    xi = np.zeros(n + m)  # the state integrated here, written back when done
    if rnn[_WARM] != 0.0:
        for i in range(n + m):
            xi[i] = state[i]
    code = _network(jac, b0, box, settings, rnn, buf, xi, u, cmd, lam, stats)
    if code == DONE:
        for i in range(n + m):
            state[i] = xi[i]
        _adapt(cmd, chain, rotations, e, a_hat, settings)
    return code


@jit
def _network(
    jac: np.ndarray,
    b0: np.ndarray,
    box: np.ndarray,
    settings: np.ndarray,
    rnn: np.ndarray,
    buf: np.ndarray,
    xi: np.ndarray,
    u: np.ndarray,
    cmd: np.ndarray,
    lam: np.ndarray,
    stats: np.ndarray,
) -> int:
    """Steps 2–4 of the module docstring on ``xi`` (in place): u, the command, λ and ``STATS``."""
    m, n = jac.shape
    lb, ub = box[0], box[1]
    converge = rnn[_CONVERGE] != 0.0
    tol = rnn[_TOL]
    steps, kkt, run_box = run(
        jac, b0, lb, ub, np.ones(n), buf, xi, rnn[_K], int(rnn[_INTEGRATOR]), converge,
        int(rnn[_STEPS]), int(rnn[_EVERY]), tol,
    )  # fmt: skip
    optimal = kkt <= tol
    if converge and not optimal:
        return PYTHON_PATH
    for i in range(n + m):
        if not math.isfinite(xi[i]):
            return PYTHON_PATH
    for j in range(n):
        u[j] = xi[j]
    for i in range(m):
        lam[i] = xi[n + i]
    eq, outside, b_inf = _answer_check(jac, u, b0, lb, ub, 0.0, 1.0, 0.0)
    accept = 10.0 * tol * (1.0 + b_inf)  # RNNSolver.acceptance_tolerance
    if optimal and not (eq <= accept and outside <= accept):
        return PYTHON_PATH  # BaseSolver's check: the Python path demotes or passes it
    clip = 0.0
    for j in range(n):
        cmd[j] = u[j]
    if outside > 1e-12:
        if settings[10] == 0.0:
            return PYTHON_PATH  # outside Ω under the fallback policy
        clip = outside
        for j in range(n):  # qp.project
            cmd[j] = min(max(u[j], lb[j]), ub[j])
    stats[0], stats[1], stats[2], stats[3] = eq, outside, clip, steps
    stats[4], stats[5], stats[6], stats[7] = kkt, run_box, 0.0 if optimal else 1.0, 0.0
    return DONE
