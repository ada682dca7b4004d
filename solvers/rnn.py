"""``rnn``: the chapter's recurrent neural network (2.12a,b) as a solver and as a controller.

Dynamics (time in seconds, ε > 0 [s]):

* (2.12a)  ``ε u̇ = −u + P_Ω(−Jᵀλ)``
* (2.12b)  ``ε λ̇ = J u − b``

Its equilibria are the KKT points of (2.10): ``u = P_Ω(−Jᵀλ)`` and ``J u = b`` (λ is the
equality multiplier in the convention of :mod:`rr_toolkit.qp.problem`).  Weights: a diagonal
``W = diag(w)`` is handled by the change of variables ``ũ = W^½ u`` (the chapter's network for
``J W^-½`` and the scaled box), which in u reads ``ε u̇ = −u + P_Ω(−W⁻¹Jᵀλ)``,
``ε λ̇ = J u − b``; its equilibria are the KKT points of the weighted QP.  A non-diagonal W is
rejected with :class:`~rr_toolkit.InvalidInputError` (a projection onto the box does not survive
that change of variables).

Two uses (setting ``mode``):

* ``"track"`` — the chapter's continuous controller: the state (u, λ) persists across calls and
  each call integrates ``horizon_s`` seconds (one control period; the controller sets
  ``settings["horizon_s"]`` to its dt).  Status OPTIMAL if the KKT residual is ≤ ``tol`` at the
  end of the horizon, else INACCURATE — u is still the network's valid output.
* ``"converge"`` — a QP solver in its own right: integrate until ``kkt_residual ≤ tol``
  (checked every ``check_every`` steps) → OPTIMAL, or ``max_steps`` → MAX_ITER.

**Stability of the integrators.**  With every bound inactive the dynamics are linear,
``ε ξ̇ = A ξ + c`` with ``A = [[−I, −Jᵀ], [J, 0]]``.  In the singular bases of J, each singular
value σ_i couples one u-direction and one λ-direction: ``[[−1, −σ], [σ, 0]]``, with
eigenvalues ``s = (−1 ± √(1 − 4σ²))/2`` (per unit of time ε); the n − m directions of the null
space of J give ``s = −1``, and zero singular values give ``s = 0`` (marginal, λ along
ker Jᵀ does not move).  A step h is stable when ``R(h s/ε)`` lies in the unit disc for every s,
with R the integrator's stability polynomial (Euler ``1 + z``, Heun ``1 + z + z²/2``, RK4
``1 + z + z²/2 + z³/6 + z⁴/24``).  For explicit Euler this is explicit: for σ > ½,
``|1 + τs|² = 1 − τ + τ²σ²`` (τ = h/ε), so ``τ < 1/σ²``; the real eigenvalues in [−1, 0)
need ``τ < 2``: **Euler is stable iff h/ε < min(2, 1/σ_max²)** (when n > m or some σ ≤ ½).
RK4's real-axis limit is 2.785 and its region reaches ±2.83i on the imaginary axis, so for
σ_max ≈ 1 it allows h/ε ≈ 2.6.  :func:`max_stable_step` computes the bound numerically from the
eigenvalues of A and the stability polynomial, for any J.  With the box active the projected
dynamics only lose coupling (active components decay at rate 1/ε), so these bounds are the
linearised ones that matter in practice.

**Defaults.**  ε = 0.008 s (the chapter), RK4 with ``step_s = 1e-3`` s: one step per 1 kHz
control period, h/ε = 0.125, far inside RK4's bound (h/ε ≈ 2.6 for σ_max ≈ 1; the JACO2 and
Panda position Jacobians have σ_max < 1.3 m/rad in the test family) and accurate: RK4's local
error on the linear phase is ≈ (h/ε)⁵/120 ≈ 3e-7 relative per step.  Euler needs h/ε < 1/σ_max²
for stability too, which h = 1e-3 also meets, but its error per period is (h/ε)²/2 ≈ 8e-3.
Euler and Heun (an SSP scheme: a convex combination of Euler steps) keep u in Ω exactly when
h/ε ≤ 1, because each Euler step ``u + (h/ε)(P_Ω(·) − u)`` is a convex combination of two points
of Ω; RK4 is not SSP and can leave Ω by an integration error of order (h/ε)²·‖P_Ω(·) − u‖∞.

**Cost.**  The state is stacked, ``ξ = [u; λ]``.  Two implementations of the same arithmetic
(setting ``kernel``): ``"numpy"``, the readable reference, evaluates the vector field in five
NumPy calls on preallocated buffers (one matrix product with ``[[0, −k W⁻¹Jᵀ], [kJ, 0],
[kI, 0]]``, k = h/ε, then the shift by b, the clip and the subtraction; an RK4 step is 31
calls); ``"compiled"`` (default) runs the whole loop — the steps of a period, or converge use
with its KKT checks — in one numba-compiled call (:mod:`rr_toolkit.solvers._rnn_kernels`),
allocation-free, importing numba only when first used.
"""

from __future__ import annotations

import functools
import math
import time
from types import ModuleType
from typing import Any

import numpy as np

from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status

from .osqp_ import TIME_LIMIT_S

#: Converge use: integration steps per compiled call between two reads of the clock (about
#: 2 ms at n = 6; a call's own KKT check at its start is the only extra work per chunk).
_CHUNK_STEPS = 2000

__all__ = ["INTEGRATORS", "KERNELS", "MODES", "RNNSolver", "max_stable_step", "rnn_vector_field"]

INTEGRATORS = ("euler", "heun", "rk4")
MODES = ("track", "converge")
#: Implementations of the integration loop: numba-compiled (:mod:`._rnn_kernels`) or the
#: NumPy reference (``_Stepper``); the same arithmetic, held equal by tests/core/test_compiled.py.
KERNELS = ("compiled", "numpy")

_STABILITY_POLYNOMIALS = {
    "euler": (1.0, 1.0),
    "heun": (1.0, 1.0, 0.5),
    "rk4": (1.0, 1.0, 0.5, 1.0 / 6.0, 1.0 / 24.0),
}


def _diagonal_weights(qp: VelocityQP) -> np.ndarray | None:
    """The diagonal of W, ``None`` for W = I; a non-diagonal W is rejected."""
    if qp.W is None:
        return None
    w = np.diagonal(qp.W)
    if np.count_nonzero(qp.W - np.diag(w)):
        raise InvalidInputError(
            "the RNN solver handles W = I or a diagonal W only (the projection onto the box "
            "does not survive a non-diagonal change of variables); use 'exact' or a QP backend"
        )
    return w.copy()


def _box_violation(u: np.ndarray, qp: VelocityQP) -> float:
    """:meth:`VelocityQP.box_violation` on Python floats (cheaper for n ≤ 7)."""
    worst = 0.0
    for x, lo, hi in zip(u.tolist(), qp.lb.tolist(), qp.ub.tolist(), strict=True):
        if lo - x > worst:
            worst = lo - x
        if x - hi > worst:
            worst = x - hi
    return worst


def rnn_vector_field(
    qp: VelocityQP, u: np.ndarray, lam: np.ndarray, epsilon: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(u̇, λ̇)`` of (2.12a,b): ``u̇ = (−u + P_Ω(−Jᵀλ))/ε``, ``λ̇ = (J u − b)/ε`` [per s].

    For a diagonal W the projection's argument is ``−W⁻¹Jᵀλ`` (see the module docstring).
    """
    w = _diagonal_weights(qp)
    drive = -(qp.J.T @ lam)
    if w is not None:
        drive = drive / w
    du = (-u + qp.project(drive)) / epsilon
    dlam = (qp.J @ u - qp.b) / epsilon
    return du, dlam


def _stability_polynomial(integrator: str) -> tuple[float, ...]:
    if integrator not in _STABILITY_POLYNOMIALS:
        raise UnknownNameError("integrator", integrator, INTEGRATORS)
    return _STABILITY_POLYNOMIALS[integrator]


def max_stable_step(
    J: np.ndarray, epsilon: float, integrator: str, weights: np.ndarray | None = None
) -> float:
    """Largest step h [s] for which ``integrator`` is stable on the interior linearisation.

    The eigenvalues s of ``A = [[−I, −W⁻¹Jᵀ], [J, 0]]`` (per unit of time ε; for W = I they are
    ``(−1 ± √(1 − 4σ_i²))/2`` and −1, see the module docstring) are computed numerically; the
    bound is the largest τ = h/ε with ``|R(τ s)| ≤ 1`` for every non-zero s, R the integrator's
    stability polynomial, found by a scan and bisection along τ.
    """
    coeffs = _stability_polynomial(integrator)
    J = np.asarray(J, dtype=float)
    m, n = J.shape
    winv = np.ones(n) if weights is None else 1.0 / np.asarray(weights, dtype=float)
    A = np.zeros((n + m, n + m))
    A[:n, :n] = -np.eye(n)
    A[:n, n:] = -(J.T * winv[:, None])
    A[n:, :n] = J
    eig = np.linalg.eigvals(A)
    eig = eig[np.abs(eig) > 1e-12 * max(1.0, float(np.max(np.abs(eig))))]

    def stable(tau: float) -> bool:
        z = tau * eig
        value = np.zeros_like(z)
        for c in reversed(coeffs):  # Horner
            value = value * z + c
        return bool(np.all(np.abs(value) <= 1.0 + 1e-12))

    tau_hi = 0.01
    while stable(tau_hi):
        tau_hi *= 1.05
        if tau_hi > 1e9:
            return math.inf
    tau_lo = tau_hi / 1.05
    for _ in range(60):
        mid = 0.5 * (tau_lo + tau_hi)
        if stable(mid):
            tau_lo = mid
        else:
            tau_hi = mid
    return tau_lo * epsilon


@functools.cache
def _compiled_kernels() -> ModuleType:
    """:mod:`._rnn_kernels`, imported on first use (it imports numba)."""
    from . import _rnn_kernels

    return _rnn_kernels


class _Stepper:
    """Preallocated buffers and the integrators for one problem size (n, m).

    The state ξ = [u; λ] lives in ``self.x``; ``evaluate`` writes ``k·f(X)`` (k = h/ε, f the
    vector field of (2.12a,b) per unit of time ε) into a buffer.
    """

    def __init__(self, n: int, m: int) -> None:
        self.n, self.m = n, m
        N = n + m
        self.M = np.zeros((N + n, N))  # [[0, −kW⁻¹Jᵀ], [kJ, 0], [kI, 0]]
        self.c = np.zeros(N + n)  # [0; k b; 0]
        self.lbk = np.zeros(n)
        self.ubk = np.zeros(n)
        self.x = np.zeros(N)
        self.X = np.zeros(N)
        self.Z = [np.zeros(N + n) for _ in range(4)]
        self.F = [z[:N] for z in self.Z]  # k·f, views
        self.Fu = [z[:n] for z in self.Z]
        self.Ku = [z[N:] for z in self.Z]  # k·u of the evaluated state
        self.k = -1.0
        self._M_ul = self.M[:n, n:N]
        self._M_lu = self.M[n:N, :n]
        self._c_b = self.c[n:N]
        # the compiled kernel's flat buffer (layout: ._rnn_kernels.run): −kW⁻¹Jᵀ, kJ,
        # [k lb; k ub; k b] and five stage vectors
        self.buf = np.zeros(2 * n * m + 2 * n + m + 5 * N)
        self.ones = np.ones(n)

    def load(self, qp: VelocityQP, w: np.ndarray | None, k: float) -> None:
        """Set the matrices for this problem and the step ratio k = h/ε."""
        if w is None:
            np.multiply(qp.J.T, -k, out=self._M_ul)
        else:
            np.multiply(qp.J.T, (-k / w)[:, None], out=self._M_ul)
        np.multiply(qp.J, k, out=self._M_lu)
        if k != self.k:
            n = self.n
            self.M[n + self.m :, :n] = np.eye(n) * k
            self.k = k
        np.multiply(qp.b, k, out=self._c_b)
        # k·P_Ω(y) = P_{kΩ}(k y) for k > 0 (for a diagonal W the box is unchanged in u)
        np.multiply(qp.lb, k, out=self.lbk)
        np.multiply(qp.ub, k, out=self.ubk)

    def kkt(self) -> float:
        """``max(‖Ju − b‖∞, ‖u − P_Ω(−W⁻¹Jᵀλ)‖∞)`` at the current state (one evaluation).

        For W = I this is :meth:`VelocityQP.kkt_residual` (whose stationarity term
        ``u − P_Ω(u − (u + Jᵀλ))`` is ``u − P_Ω(−Jᵀλ)``), evaluated on these buffers.
        """
        self.evaluate(self.x, 0)
        return float(np.abs(self.F[0]).max()) / self.k

    def evaluate(self, X: np.ndarray, j: int) -> None:
        """``F[j] = k·f(X)``: five NumPy calls."""
        Z = self.Z[j]
        Fu = self.Fu[j]
        np.dot(self.M, X, out=Z)
        np.subtract(Z, self.c, out=Z)
        np.maximum(Fu, self.lbk, out=Fu)
        np.minimum(Fu, self.ubk, out=Fu)
        np.subtract(Fu, self.Ku[j], out=Fu)

    def stage(self, F: np.ndarray, c: float, j: int) -> None:
        """``F[j] = k·f(ξ + c·F)``: one Runge–Kutta stage, its point ``ξ + c·F`` in ``X``.

        ``c·F + ξ`` in that order, as the compiled kernel (``_rnn_kernels._integrate``).
        """
        X = self.X
        if c == 1.0:
            np.add(F, self.x, out=X)
        else:
            np.multiply(F, c, out=X)
            np.add(X, self.x, out=X)
        self.evaluate(X, j)

    def euler(self, steps: int) -> None:
        """``steps`` explicit Euler steps."""
        x, F0 = self.x, self.F[0]
        for _ in range(steps):
            self.evaluate(x, 0)
            np.add(x, F0, out=x)

    def heun(self, steps: int) -> None:
        """``steps`` Heun (SSP-RK2) steps: ξ + ½(k f(ξ) + k f(ξ + k f(ξ)))."""
        x, F0, F1 = self.x, self.F[0], self.F[1]
        for _ in range(steps):
            self.evaluate(x, 0)
            self.stage(F0, 1.0, 1)
            np.add(F0, F1, out=F0)
            np.multiply(F0, 0.5, out=F0)
            np.add(x, F0, out=x)

    def rk4(self, steps: int) -> None:
        """``steps`` classical RK4 steps."""
        x = self.x
        F0, F1, F2, F3 = self.F
        for _ in range(steps):
            self.evaluate(x, 0)
            self.stage(F0, 0.5, 1)
            self.stage(F1, 0.5, 2)
            self.stage(F2, 1.0, 3)
            np.add(F1, F2, out=F1)
            np.multiply(F1, 2.0, out=F1)
            np.add(F1, F0, out=F1)
            np.add(F1, F3, out=F1)
            np.multiply(F1, 1.0 / 6.0, out=F1)
            np.add(x, F1, out=x)


class RNNSolver(BaseSolver):
    """The RNN (2.12a,b) with a persistent state (u, λ); see the module docstring.

    Settings:
        epsilon: ε [s] of (2.12a,b) [default 0.008, the chapter's].
        kernel: ``"compiled"`` (numba, default) or ``"numpy"`` (the reference); same answers.
        integrator: ``"euler"``, ``"heun"`` or ``"rk4"`` [default ``"rk4"``].
        step_s: integration step h [s] [default 1e-3]; in track use the horizon is split into
            ``ceil(horizon_s/step_s)`` equal steps.  See :func:`max_stable_step`.
        mode: ``"track"`` or ``"converge"`` [default ``"track"``].
        horizon_s: time integrated per call in track use [s] [default 1e-3, one 1 kHz period].
        tol: KKT residual threshold (:meth:`VelocityQP.kkt_residual`) [default 1e-9].
        max_steps: step cap in converge use [default 200000].
        check_every: converge use checks the KKT residual every this many steps [default 10].
        warm_start: carry (u, λ) from the previous call [default True]; otherwise every call
            starts from u = 0, λ = 0 (the chapter's initial state).
        time_limit: converge use stops after this wall time [s] (status max_iter,
            ``extras["time_limit_reached"]``) even before ``max_steps`` [default
            :data:`~rr_toolkit.solvers.osqp_.TIME_LIMIT_S`; 200 000 steps took 0.15-0.6 s];
            the compiled integration runs in chunks of about 2 000 steps between the clock
            reads.  Track use integrates one horizon, bounded by ``horizon_s/step_s`` steps.
    """

    name = "rnn"
    description = "the chapter's recurrent neural network (2.12a,b): track or converge use"
    continuous = True
    defaults = {
        "epsilon": 0.008,
        "kernel": "compiled",
        "integrator": "rk4",
        "step_s": 1e-3,
        "mode": "track",
        "horizon_s": 1e-3,
        "tol": 1e-9,
        "max_steps": 200_000,
        "check_every": 10,
        "warm_start": True,
        "time_limit": TIME_LIMIT_S,
    }

    def __init__(self, **settings: Any) -> None:
        super().__init__(**settings)
        self._stepper: _Stepper | None = None
        self.reset()

    @classmethod
    def tolerance_settings(cls, tolerance: float) -> dict[str, Any] | None:
        """``{"tol": tolerance}``: the KKT-residual stopping rule of converge use."""
        return {"tol": tolerance}

    def acceptance_tolerance(self, qp: VelocityQP) -> float:
        """The ``tol`` of its KKT-residual rule (OPTIMAL means kkt_residual ≤ tol already)."""
        # Python floats: cheaper than np.abs(b).max() for m ≤ 6 (checked every OPTIMAL call)
        b_max = max(map(abs, qp.b.tolist()), default=0.0)
        return 10.0 * float(self.settings["tol"]) * (1.0 + b_max)

    def validate(self) -> None:
        """Names of integrator and mode, positive step sizes, tolerance and caps."""
        s = self.settings
        if s["integrator"] not in INTEGRATORS:
            raise UnknownNameError("integrator", s["integrator"], INTEGRATORS)
        if s["mode"] not in MODES:
            raise UnknownNameError("mode", s["mode"], MODES)
        if s["kernel"] not in KERNELS:
            raise UnknownNameError("kernel", s["kernel"], KERNELS)
        for key in ("epsilon", "step_s", "horizon_s", "tol"):
            if not (isinstance(s[key], (int, float)) and s[key] > 0 and math.isfinite(s[key])):
                raise InvalidInputError(
                    f"RNN setting {key} must be a positive number, got {s[key]!r}"
                )
        for key in ("max_steps", "check_every"):
            if not (isinstance(s[key], int) and s[key] >= 1):
                raise InvalidInputError(
                    f"RNN setting {key} must be an integer >= 1, got {s[key]!r}"
                )
        # In track use the network is the controller (no fallback); in converge use a QP solver.
        self.continuous = s["mode"] == "track"

    def reset(self) -> None:
        """Zero the state: the next call starts from u = 0, λ = 0."""
        self._has_state = False
        stepper = getattr(self, "_stepper", None)
        if stepper is not None:
            stepper.x[:] = 0.0

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Copies of the carried (u, λ), or ``None`` before the first call / after reset."""
        if self._stepper is None or not self._has_state:
            return None
        n = self._stepper.n
        return self._stepper.x[:n].copy(), self._stepper.x[n:].copy()

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        """Integrate (2.12a,b) on ``qp`` (track: ``horizon_s``; converge: to ``tol``).

        ``backend_time_s`` is the integration and its KKT checks (the kernel).
        """
        s = self.settings
        n, m = qp.n, qp.m
        w = _diagonal_weights(qp)
        stepper = self._stepper
        if stepper is None or stepper.n != n or stepper.m != m:
            stepper = self._stepper = _Stepper(n, m)
            self._has_state = False
        x = stepper.x
        if (
            warm_start is not None
            and warm_start.u.shape == (n,)
            and np.all(np.isfinite(warm_start.u))
        ):
            x[:n] = warm_start.u
            lam = warm_start.lam
            x[n:] = lam if lam is not None and lam.shape == (m,) else 0.0
        elif not (s["warm_start"] and self._has_state):
            x[:] = 0.0
        start = time.perf_counter()
        if s["kernel"] == "compiled":
            steps, kkt, box = self._run_compiled(qp, w, stepper)
        else:
            steps, kkt = self._run_numpy(qp, w, stepper)
            box = _box_violation(x[:n], qp)
        u, lam = x[:n].copy(), x[n:].copy()
        if s["mode"] == "track":
            status = Status.OPTIMAL if kkt <= s["tol"] else Status.INACCURATE
        else:
            status = Status.OPTIMAL if kkt <= s["tol"] else Status.MAX_ITER
        self._has_state = True
        self._backend_s = time.perf_counter() - start
        extras: dict[str, Any] = {"kkt_residual": kkt, "steps": steps, "box_violation": box}
        if s["mode"] == "converge" and status is Status.MAX_ITER and steps < s["max_steps"]:
            extras["time_limit_reached"] = True
        return SolveResult(u, lam, status, steps, extras=extras)

    def _track_steps(self) -> tuple[int, float]:
        """Track use: ``(steps, h [s])``, the horizon split into equal steps ≤ ``step_s``."""
        horizon = float(self.settings["horizon_s"])
        steps = max(1, math.ceil(horizon / self.settings["step_s"] - 1e-9))
        return steps, horizon / steps

    def _run_numpy(
        self, qp: VelocityQP, w: np.ndarray | None, stepper: _Stepper
    ) -> tuple[int, float]:
        """The reference: integrate with ``_Stepper``; ``(steps, kkt_residual)``."""
        s = self.settings
        eps = float(s["epsilon"])
        x, n = stepper.x, stepper.n
        integrate = getattr(stepper, s["integrator"])
        if s["mode"] == "track":
            steps, h = self._track_steps()
            stepper.load(qp, w, h / eps)
            integrate(steps)
            kkt = stepper.kkt() if w is None else qp.kkt_residual(x[:n], x[n:])
            return steps, kkt
        stepper.load(qp, w, float(s["step_s"]) / eps)
        steps = 0
        every, cap, tol = s["check_every"], s["max_steps"], s["tol"]
        kkt = qp.kkt_residual(x[:n], x[n:])
        deadline = time.perf_counter() + float(s["time_limit"])
        while kkt > tol and steps < cap and time.perf_counter() < deadline:
            chunk = min(every, cap - steps)
            integrate(chunk)
            steps += chunk
            kkt = qp.kkt_residual(x[:n], x[n:])
        return steps, kkt

    def _run_compiled(
        self, qp: VelocityQP, w: np.ndarray | None, stepper: _Stepper
    ) -> tuple[int, float, float]:
        """The same loop in one numba-compiled call: ``(steps, kkt_residual, box violation)``."""
        s = self.settings
        eps = float(s["epsilon"])
        code = INTEGRATORS.index(s["integrator"])
        track = s["mode"] == "track"
        if track:
            steps, h = self._track_steps()
            k = h / eps
        else:
            steps, k = s["max_steps"], float(s["step_s"]) / eps
        weights = stepper.ones if w is None else w
        x, every, tol = stepper.x, s["check_every"], float(s["tol"])
        run = _compiled_kernels().run
        if track:
            steps, kkt, box = run(
                qp.J, qp.b, qp.lb, qp.ub, weights, stepper.buf, x, k, code, False, steps, every, tol
            )
            if w is not None:  # the reference's residual for a diagonal W
                kkt = qp.kkt_residual(x[: stepper.n], x[stepper.n :])
            return int(steps), float(kkt), float(box)
        # Converge use: chunks of whole check periods (the same checks as one call), the
        # clock read between them.  The clock starts after a first check period, which on a
        # process's first call also holds numba's compilation of the kernel.
        chunk = every * max(1, _CHUNK_STEPS // every)
        done, cap, size, deadline = 0, int(steps), min(every, int(steps)), math.inf
        while True:
            ran, kkt, box = run(
                qp.J, qp.b, qp.lb, qp.ub, weights, stepper.buf, x, k, code, True,
                size, every, tol,
            )  # fmt: skip
            done += int(ran)
            now = time.perf_counter()
            if kkt <= tol or done >= cap or now >= deadline:
                return done, float(kkt), float(box)
            if deadline == math.inf:
                deadline = now + float(s["time_limit"])
            size = min(chunk, cap - done)
