"""The controller's period as one compiled call: ``exact``, ``jmpi``, ``dls``, ``rnn`` (issue 29.2).

:class:`CompiledStep` runs what :meth:`rr_toolkit.loop.controller.Controller._advance` runs —
error and b₀, Ĵ, the QP, the solve, the answer check, the clip onto Ω, the adaptation update
and the parameter write — in one numba call (:func:`rr_toolkit.loop._step_kernels.period_stored`:
the period and â written into the estimate's Pinocchio placements; the RNN's period, and an
estimate whose placements are not laid out for the compiled store, write it from Python),
with the same arithmetic in the same order.  It applies when:

* the solver is the built-in ``exact`` solver with ``kernel = "compiled"``, or the JMPI or DLS
  baseline applying its own answer (not behind the fallback policy), with the base solver's
  acceptance tolerance (the default); or the RNN with ``kernel = "compiled"`` in either use
  (:func:`rr_toolkit.loop._rnn_step_kernels.rnn_period`: its own compiled integration from its
  carried state, the state written back only when the period is done);
* the robot's kinematics are a compiled chain (:class:`rr_toolkit.model.chain.SerialChain`,
  checked against Pinocchio to 1e-12 when built; otherwise :attr:`CompiledStep.reason`);
* the adaptation law is a built-in one or a subclass keeping its ``update``
  (:meth:`~rr_toolkit.loop.adaptation.AdaptationLaw.compiled_form`): ``chapter``,
  ``dead-zone``, ``sigma``, ``projection``, ``off``, and ``feasible-only`` for the ``exact``
  and baseline kinds (whose kernels know whether the period's QP was solved).

A period the hot path does not cover (the Newton iteration fails, the previous QP was
infeasible, an answer that fails its check, a non-finite input...) returns ``None`` with the
controller's state untouched, and the Python step runs it: its answer is then exactly the
Python path's.  The results equal the Python path's to round-off (Ĵ and Y come from the chain
instead of Pinocchio: 1e-16 apart), held to 1e-12 by tests/loop/test_compiled_step.py.

**Timing**: the returned step time is the whole period (``time.perf_counter`` around it, as in
the Python path); the result's ``solve_time_s`` and ``backend_time_s`` are both the compiled
call's duration — the kinematics, the solve and the update together, since they are one call.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from rr_toolkit.loop._step_layout import (
    ADAPT,
    ADAPTED,
    CLIP,
    GAIN,
    LAW_CODES,
    STATS,
    packed,
    rnn_settings,
    settings_size,
    views,
)
from rr_toolkit.model.chain import SerialChain
from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status
from rr_toolkit.solvers.jmpi import EXACT_TOL, JMPISolver, result_of

#: The controller a compiled step serves (:class:`rr_toolkit.loop.controller.Controller`, which
#: imports this module: named here without an import, so that the two form no circle).
Controller = Any

__all__ = ["CompiledStep"]

_OPTIMAL = Status.OPTIMAL

#: The most periods the RNN's converge use skips after one it could not finish.
_MAX_SKIP = 64

#: What :meth:`CompiledStep.advance` returns: ``(u, qp, result, fallback, clip, time [s])``.
Advance = tuple[np.ndarray, VelocityQP, SolveResult, bool, float, float]


def _kind(controller: Controller) -> tuple[str, str]:
    """``(kind, why not)``: ``exact``, ``baseline`` or ``rnn`` and ``""``, or ``""`` and why not."""
    from rr_toolkit.solvers.dls import DLSSolver
    from rr_toolkit.solvers.exact import ExactSolver
    from rr_toolkit.solvers.rnn import RNNSolver

    solver = controller.solver
    name = getattr(solver, "name", type(solver).__name__)
    if type(solver) is ExactSolver:
        if solver.settings["kernel"] != "compiled":
            return "", "the exact solver runs its NumPy kernel (kernel = 'numpy')"
        kind = "exact"
    elif type(solver) in (JMPISolver, DLSSolver):
        if not controller._own_answer:
            return "", f"{name} is behind the fallback policy (fallback_for_baselines)"
        kind = "baseline"
    elif type(solver) is RNNSolver:
        if solver.settings["kernel"] != "compiled":
            return "", "the RNN runs its NumPy kernel (kernel = 'numpy')"
        if controller._is_rnn != (solver.settings["mode"] == "track"):
            return "", "the RNN's mode is not the one the controller was built with"
        kind = "rnn"
    else:
        return "", f"the solver is {name!r}, not 'exact', 'jmpi', 'dls' or 'rnn'"
    own_formula = kind == "rnn" or type(solver)._relative_tolerance  # rnn: its tol's formula
    if not (own_formula and "acceptance_tolerance" not in vars(solver)):
        return "", f"{name}'s acceptance tolerance is not the base formula"
    if type(solver).solve is not BaseSolver.solve:
        return "", "the solver's solve() is its own"
    return kind, ""


class CompiledStep:
    """A controller's period in one compiled call (see the module docstring).

    Build with :meth:`for_controller`; :attr:`reason` says why it does not apply (``""``: it
    does).  :meth:`advance` returns what ``Controller._advance`` returns, or ``None`` when the
    Python step must run the period.
    """

    # Views into the packed buffers (_views): the estimate's chain, the kernel's settings, Ω's
    # fixed rows (None with angle limits), the exact solver's pattern and its row 0.
    chain: np.ndarray
    _settings: np.ndarray
    _fixed_rows: np.ndarray | None
    _pattern: np.ndarray
    _row: np.ndarray

    def __init__(
        self, controller: Controller, chain: SerialChain | None, reason: str, kind: str = "exact"
    ) -> None:
        self.controller = controller
        #: Why the compiled period is not used (``""``: it is).
        self.reason = reason
        #: ``exact`` (the exact solver's Newton), ``baseline`` (JMPI, DLS) or ``rnn``.
        self.kind = kind
        #: Periods this compiled step ran (the others ran on the Python path).
        self.periods = 0
        #: Of the others, those it did not try (the RNN's converge use, :meth:`_back_off`).
        self.skipped = 0
        if reason or chain is None:
            return
        robot, cfg = controller.robot, controller.config
        self.m = 6 if cfg.task == "pose" else 3
        n = robot.n
        self._n = n
        self._kind_code = 0 if kind == "exact" else 1  # _step_kernels.EXACT, BASELINE
        # The chain, settings, Ω and pattern: views into two buffers (the hot path's two args).
        self._floats, self._ints = packed(
            self._kind_code, chain.with_parameters(controller.a_hat), settings_size(robot.l),
            n, robot.l,
        )  # fmt: skip
        self._views()
        solver = controller.solver
        a, r, floor = solver.acceptance_terms()
        settings = {"max_iter": 0, "tol": 0.0, "warm_start": False, **solver.settings}
        mu2 = float(settings.get("damping", 0.0)) ** 2
        self._extras = {"damping": settings["damping"]} if "damping" in settings else {}
        can_be_exact = mu2 == 0.0  # JMPI, and DLS without damping (W = I: the controller's)
        self._settings[:GAIN] = (  # SETTINGS, then dt Γ and the law's numbers
            cfg.k,
            cfg.rho,
            cfg.k_o,
            settings["max_iter"],
            settings["tol"],
            a,
            r,
            floor,
            1.0 if settings["warm_start"] else 0.0,
            0.0,
            1.0 if controller._clip else 0.0,
            mu2,
            EXACT_TOL if can_be_exact else -1.0,
        )
        self._form_of: object = None  # the law's compiled form last copied into the settings
        fixed = controller._fixed_box
        if fixed is not None and self._fixed_rows is not None:
            self._fixed_rows[:] = fixed
        else:
            self._fixed_rows = None
        m = self.m
        self._at = m * n  # where b₀ starts in the kernel's output; its stats at the end
        self._stats = m * n + 2 * m + 2 * n + 3
        self._size = self._stats + len(STATS)
        self._shape = (m, n)
        # Where J, b₀, u, the second (clipped) u, λ and the stats lie in the kernel's output.
        self._slices = (
            slice(0, m * n),
            slice(m * n, m * n + m),
            slice(m * n + m, m * n + m + n),
            slice(m * n + m + n, m * n + m + 2 * n),
            slice(m * n + m + 2 * n, m * n + 2 * m + 2 * n),
            slice(self._stats, self._size),
        )
        self._estimate = controller.estimate
        self._no_orientation = np.empty(0)
        self._no_gain = np.empty(0)
        self._orientation = np.empty(6)
        self._kernel: Any = None
        self._stored_kernel: Any = None
        #: Whether the last period's kernel wrote â into the estimate (period_stored).
        self._stored = False
        self._rnn = rnn_settings(solver) if kind == "rnn" else self._no_gain
        self._converge = kind == "rnn" and solver.settings["mode"] == "converge"
        self._backoff = self._skip = 0  # periods the converge use skips (_back_off)

    @classmethod
    def for_controller(
        cls, controller: Controller, chain: SerialChain | None = None
    ) -> CompiledStep:
        """The compiled period of ``controller`` (on its robot's chain by default)."""
        kind, reason = _kind(controller)
        if not reason and chain is None:
            chain = controller.robot.chain
        if not reason and chain is not None and not chain.supported:
            reason = f"the robot's kinematics are not a compiled chain: {chain.reason}"
        return cls(controller, chain, reason, kind)

    def _views(self) -> None:
        """The chain, settings, Ω rows and pattern as views into the two packed buffers."""
        self.chain, self._settings, self._fixed_rows, self._pattern = views(
            self._floats, self._ints
        )
        self._row = self._pattern[0]  # the solver's pattern while the compiled path runs

    def __getstate__(self) -> dict[str, Any]:
        """Pickle/copy without the compiled kernel (found again on first use)."""
        return {**self.__dict__, "_kernel": None, "_stored_kernel": None}

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Restore a pickled or copied period: its arrays made views into its buffers again."""
        self.__dict__.update(state)
        if "_floats" in state:
            fixed = self._fixed_rows is not None
            self._views()
            self._fixed_rows = self._fixed_rows if fixed else None

    def _adaptation(self) -> bool:
        """Set the settings' law code and numbers; False if the Python path must run the law.

        That is a law without a compiled form (its own ``update``), or ``feasible-only`` for
        a kind whose kernel does not tell whether the QP was solved (only ``exact`` and the
        baselines do).
        """
        controller = self.controller
        law = controller.adaptation
        if not law.adapts:
            self._settings[ADAPT] = 0.0
            self._form_of = None
            return True
        form = law.compiled_form(controller.config.dt_s)
        if form is None:
            return False
        if form is not self._form_of:  # the law keeps its form while nothing changed
            rule, numbers = form
            if rule == "feasible-only" and self.kind not in ("exact", "baseline"):
                return False
            self._settings[ADAPT] = LAW_CODES[rule]
            self._settings[GAIN : GAIN + numbers.size] = numbers
            self._form_of = form
        return True

    def _law_updated(self, out: np.ndarray) -> bool:
        """Whether the law updated â this period (the Python ``update``'s answer).

        The kernel's ``adapted`` stat for the ``exact`` and baseline kinds; otherwise whenever
        the law adapts (writing an unchanged â into the estimate changes nothing).
        """
        if self._settings[ADAPT] == 0.0:
            return False
        return self.kind not in ("exact", "baseline") or out[self._stats + ADAPTED] != 0.0

    def _sync_pattern(self) -> bool:
        """Hand the solver this step's pattern row; False if the Python path must run."""
        solver: Any = self.controller.solver
        if solver._last_infeasible and solver.settings["warm_start"]:
            return False  # the solver tries its cheap infeasibility test first
        held = solver._pattern
        if held is not self._row:
            usable = held is not None and solver._shape == (self.m, self._n)
            self._row[:] = held if usable and solver.settings["warm_start"] else 0
        return True

    def advance(
        self,
        theta: np.ndarray,
        x: np.ndarray,
        x_d: np.ndarray,
        xd_dot: np.ndarray,
        e_o: np.ndarray | None,
        omega_d: np.ndarray | None,
        start: float | None = None,
    ) -> Advance | None:
        """The period's ``(u, qp, result, fallback, clip, time [s])``, or ``None`` (Python path).

        Arguments as ``Controller._advance`` checked them, with the pose task's orientation
        error ``e_o`` [rad] and ``ω_d`` [rad/s] (``None`` for the position task); ``start``
        is the period's ``time.perf_counter()`` start (default: now).
        """
        if start is None:
            start = time.perf_counter()
        ran = self._run(theta, x, x_d, xd_dot, e_o, omega_d)
        if ran is None:
            return None
        out, lb, ub, kernel_s = ran
        clip = self._bookkeep(out, kernel_s)
        result, qp = self.result_of(out, kernel_s), self.qp_of(out, lb, ub)
        command = out[self._slices[3]] if clip > 0.0 else result.u
        return command, qp, result, False, clip, time.perf_counter() - start

    def step_output(
        self,
        theta: np.ndarray,
        x: np.ndarray,
        x_d: np.ndarray,
        xd_dot: np.ndarray,
        e_o: np.ndarray | None,
        omega_d: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray, float] | None:
        """The public ``Controller.step``'s period: ``(out, lb, ub, kernel [s], u, clip)``, or None.

        What :meth:`advance` does up to its Python objects: the controller's and solver's
        state is updated at once, ``u`` is a fresh copy of the command, and the result and QP
        are built from ``out`` by :meth:`result_of` and :meth:`qp_of` when they are read.
        """
        ran = self._run(theta, x, x_d, xd_dot, e_o, omega_d)
        if ran is None:
            return None
        out, lb, ub, kernel_s = ran
        clip = self._bookkeep(out, kernel_s)
        command = out[self._slices[3] if clip > 0.0 else self._slices[2]].copy()
        return out, lb, ub, kernel_s, command, clip

    def _run(
        self,
        theta: np.ndarray,
        x: np.ndarray,
        x_d: np.ndarray,
        xd_dot: np.ndarray,
        e_o: np.ndarray | None,
        omega_d: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float] | None:
        """The kernel's call: ``(out, lb, ub, kernel time [s])``, or ``None`` (Python path)."""
        controller = self.controller
        if self._skip:  # the RNN's converge use after periods it could not finish
            self._skip -= 1
            self.skipped += 1
            return None
        if not (self._adaptation() and (self.kind != "exact" or self._sync_pattern())):
            return None
        if self.m == 6:
            if e_o is None or omega_d is None:
                return None
            orientation = self._orientation
            orientation[:3], orientation[3:] = e_o, omega_d
        else:
            orientation = self._no_orientation
        lb, ub, box = self._box(theta)
        kernel = self._kernel
        if kernel is None:
            kernel = self._kernel = self._load_kernel()
        out = np.empty(self._size)
        if self.kind == "rnn":
            x_rnn, buf = self._rnn_state()
            kernel_start = time.perf_counter()
            code = kernel(
                theta, x, x_d, xd_dot, orientation, self.chain, box, controller.a_hat,
                self._settings, self._rnn, x_rnn, buf, out,
            )  # fmt: skip
        else:
            estimate: Any = controller.estimate
            blocks = estimate._blocks
            # The stored kernel writes â into the estimate itself (else _bookkeep does).
            self._stored = blocks is not None
            if self._stored:
                kernel = self._stored_kernel
            kernel_start = time.perf_counter()
            if self._stored:
                code = kernel(
                    self._kind_code, theta, x, x_d, xd_dot, orientation, self.chain, box,
                    self._pattern, controller.a_hat, self._settings, out, *blocks,
                    estimate._params,
                )  # fmt: skip
            else:
                code = kernel(
                    self._kind_code, theta, x, x_d, xd_dot, orientation, self.chain, box,
                    self._pattern, controller.a_hat, self._settings, out,
                )  # fmt: skip
        kernel_s = time.perf_counter() - kernel_start
        if self._converge:
            self._back_off(code != 0)
        if code != 0:
            return None
        return out, lb, ub, kernel_s

    def _back_off(self, failed: bool) -> None:
        """The RNN's converge use: after a period it handed over, skip the next 1, 2, 4... 64.

        A converge period the compiled call cannot finish (not converged within the steps
        before the Python solve's first clock read) costs those steps twice; where one period
        needs more, the next usually does too.  Any choice of periods is exact: a skipped one
        runs on the Python path.  A period done resets it.
        """
        self._backoff = min(2 * self._backoff or 1, _MAX_SKIP) if failed else 0
        self._skip = self._backoff

    def _load_kernel(self) -> Any:
        """The kind's compiled period (importing numba on first use).

        The ``exact`` and baseline kinds also keep :func:`~rr_toolkit.loop._step_kernels.
        period_stored` (the period and â's write into the estimate, one call) as
        ``_stored_kernel``.
        """
        if self.kind == "rnn":
            from rr_toolkit.loop import _rnn_step_kernels

            return _rnn_step_kernels.rnn_period
        from rr_toolkit.loop import _step_kernels

        self._stored_kernel = _step_kernels.period_stored
        return _step_kernels.period

    def _rnn_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The RNN's carried ξ = [u; λ] and its kernel buffer, as its own ``_solve`` finds them.

        A new problem size gets a fresh stepper; without a carried state ξ is zero (what the
        Python path's solve would do first: harmless when this period goes there).
        """
        solver: Any = self.controller.solver
        stepper = solver._stepper
        if stepper is None or stepper.n != self._n or stepper.m != self.m:
            from rr_toolkit.solvers.rnn import _Stepper

            stepper = solver._stepper = _Stepper(self._n, self.m)
            solver._has_state = False
        if not solver._has_state:
            stepper.x[:] = 0.0
        return stepper.x, stepper.buf

    def _write_estimate(self, a_hat: np.ndarray) -> None:
        """Write â into the controller's estimated Pinocchio model (compiled where it can)."""
        estimate: Any = self._estimate
        if estimate is not self.controller.estimate:
            self._estimate = estimate = self.controller.estimate
        blocks = estimate._blocks
        if blocks is None:
            estimate.set_parameters(a_hat)
        else:  # KinematicModel.set_parameters' compiled store, its checks known to hold here
            estimate._scatter(a_hat, *blocks, estimate._params)

    def _box(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ω of this period as ``(lb, ub, rows)``: the fixed box, or (2.10c) with angle limits."""
        controller = self.controller
        fixed = controller._fixed_box
        if fixed is not None and self._fixed_rows is not None:
            return fixed[0], fixed[1], self._fixed_rows
        lo, hi = controller.speed_limits, controller.joint_limits
        assert hi is not None and controller.config.alpha is not None
        alpha = float(controller.config.alpha)
        rows = np.empty((2, self._n))  # fresh: the period's QP holds its rows
        controller._velocity_box(theta, lo.lower, lo.upper, hi.lower, hi.upper, alpha, rows)
        return rows[0], rows[1], rows

    def _bookkeep(self, out: np.ndarray, kernel_s: float) -> float:
        """A done period's state: the solver's and law's, â in the estimate; returns the clip."""
        controller = self.controller
        solver: Any = controller.solver
        if self.kind == "exact":
            solver._pattern, solver._shape = self._row, self._shape
            solver._last_infeasible = False
        elif self.kind == "rnn":
            solver._has_state = True
        solver._backend_s = kernel_s
        stats = self._stats
        clip = float(out[stats + CLIP])
        if clip > 0.0:
            controller.clipped_count += 1
        # _law_updated, inline (this runs every period); the stored kernel wrote â itself
        if self._settings[ADAPT] != 0.0 and not self._stored:
            if self.kind == "rnn" or out[stats + ADAPTED] != 0.0:
                self._write_estimate(controller.a_hat)
        controller.cycles += 1
        self.periods += 1
        return clip

    def result_of(self, out: np.ndarray, kernel_s: float) -> SolveResult:
        """The solver's result of a done period from the kernel's ``out`` (no checks needed)."""
        _, _, u_at, _, lam_at, stats_at = self._slices
        u = out[u_at]
        eq, box, _, *own = out[stats_at].tolist()
        if self.kind == "exact":
            result = SolveResult.__new__(SolveResult)  # its fields are well-formed: no checks
            result.__dict__ = {
                "u": u,
                "lam": out[lam_at],
                "status": _OPTIMAL,
                "iterations": int(own[0]),
                "solve_time_s": kernel_s,
                "z_box": None,
                "extras": {"path": "newton", "equality_residual": own[1]},
                "backend_time_s": kernel_s,
                "residuals": (eq, box),
            }
        elif self.kind == "rnn":  # RNNSolver._solve's result, checked as BaseSolver.solve
            steps, kkt, run_box, inaccurate = own[:4]
            status = Status.INACCURATE if inaccurate else _OPTIMAL
            result = SolveResult.__new__(SolveResult)
            result.__dict__ = {
                "u": u,
                "lam": out[lam_at],
                "status": status,
                "iterations": int(steps),
                "solve_time_s": kernel_s,
                "z_box": None,
                "extras": {"kkt_residual": kkt, "steps": int(steps), "box_violation": run_box},
                "backend_time_s": kernel_s,
                "residuals": (eq, box) if status is _OPTIMAL else None,
            }
        else:  # the baselines' own result from their kernel's checks
            clipped, amount, residual, raw_residual, proof = own[:5]
            checks = (True, int(clipped), amount, residual, raw_residual, int(proof))
            result = result_of(checks, u, out[lam_at], dict(self._extras))
            result.residuals = (eq, box) if result.status is _OPTIMAL else None
            result.solve_time_s = result.backend_time_s = kernel_s
        return result

    def qp_of(self, out: np.ndarray, lb: np.ndarray, ub: np.ndarray) -> VelocityQP:
        """The period's QP from the kernel's ``out`` (Ĵ and b₀) and Ω."""
        J_at, b0_at = self._slices[:2]
        return VelocityQP.trusted(out[J_at].reshape(self._shape), out[b0_at], lb, ub)

    # The compiled closed loop's side (rr_toolkit.loop.compiled_loop): the same period, many
    # per call, with the per-period bookkeeping of _finish done once per call.

    @property
    def converge(self) -> bool:
        """Whether this is the RNN in its converge use (the others: False)."""
        return self._converge

    def network_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The RNN's ``rnn`` settings, carried ξ and kernel buffer (empty for other kinds)."""
        if self.kind != "rnn":
            empty = self._no_gain
            return empty, empty, empty
        return (self._rnn, *self._rnn_state())

    @property
    def settings(self) -> np.ndarray:
        """The kernel's ``settings`` array (gains, checks, flags, then the law's gain)."""
        return self._settings

    @property
    def pattern(self) -> np.ndarray:
        """The ``exact`` solver's box pattern (row 0) and scratch (row 1), int64 (2, n)."""
        return self._pattern

    @property
    def out(self) -> np.ndarray:
        """A reusable output array of the kernel's size (the compiled loop's)."""
        out = getattr(self, "_loop_out", None)
        if out is None:
            out = self._loop_out = np.empty(self._size)
        return out

    def prepare_period(self) -> bool:
        """The settings and pattern of the next periods; False if the Python path must run.

        What :meth:`advance` does before its kernel call (the law's gain, the solver's carried
        pattern); it holds for every period of a compiled loop's call, since only the kernel
        changes the state in between.
        """
        if self._skip:  # the RNN's converge use (which the compiled loop does not run)
            return False
        return self._adaptation() and (self.kind != "exact" or self._sync_pattern())

    def finish_periods(self, periods: int, clipped: int, seconds: float) -> None:
        """The bookkeeping of ``periods`` compiled periods (:meth:`_finish`'s, at once)."""
        if periods <= 0:
            return
        controller = self.controller
        solver: Any = controller.solver
        if self.kind == "exact":
            solver._pattern, solver._shape = self._row, self._shape
            solver._last_infeasible = False
        elif self.kind == "rnn":
            solver._has_state = True
        solver._backend_s = seconds / periods
        controller.clipped_count += clipped
        if self._settings[ADAPT] != 0.0:  # â as the kernel left it (unchanged: same values)
            self._write_estimate(controller.a_hat)
        controller.cycles += periods
        self.periods += periods
