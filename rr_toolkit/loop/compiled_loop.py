"""The closed loop as compiled calls: many cycles per call on the kinematic plant (issue 29.3).

:class:`CompiledLoop` runs the cycles of :func:`rr_toolkit.loop.simulator.simulate` in
:func:`rr_toolkit.loop._loop_kernels.cycles`: the measurement, the controller's period
(:class:`rr_toolkit.loop.compiled_step.CompiledStep`'s kernel), the sane-range check, the log
row and the plant's step, for a stretch of cycles per call.  It applies when:

* the controller's engine is ``compiled`` and its compiled period applies
  (:attr:`rr_toolkit.loop.controller.Controller.compiled_step`: exact, jmpi, dls, and the RNN
  in its track use, the chapter's), and the controller's
  ``step`` is :meth:`~rr_toolkit.loop.controller.Controller.step` itself (not a subclass's);
* the plant is the kinematic plant itself
  (:class:`~rr_toolkit.loop.kinematic_plant.KinematicPlant`, not a subclass);
* the robot's TRUE kinematics are a compiled chain too, and the run does not record the
  distance to the exact optimum (``record_accuracy``: a second solver per cycle).

Otherwise :attr:`CompiledLoop.reason` says why and the Python loop runs every cycle.  A cycle the
kernel does not cover (a period the compiled step hands to the Python path, an orientation
error near π) is run by the Python loop, and the next call carries on from there: the run is the
Python loop's to round-off (tests/loop/test_compiled_loop.py holds it to 1e-12).

**Timing**: each cycle's ``step_time_s`` (and ``solve_time_s``: the period is one call) is its
count of the CPU's time-stamp counter around Ω and the period, inside the compiled loop, scaled
to seconds by the call's ``time.perf_counter`` duration over the call's whole count; where the
counter is not read (not x86-64) each cycle gets the call's duration divided by its cycles.
``log.meta["step_time_measured"]`` says which.
"""

from __future__ import annotations

import platform
import time
from typing import Any

import numpy as np

from rr_toolkit.loop._step_layout import DIVERGED, KIND_CODES, PYTHON_PATH
from rr_toolkit.loop.kinematic_plant import KinematicPlant
from rr_toolkit.loop.log import STATUS_CODES, SimulationLog
from rr_toolkit.qp.result import Status

__all__ = ["CHUNK_CYCLES", "CompiledLoop"]

#: Cycles per compiled call at most: the progress callback and Ctrl-C are seen between calls
#: (4096 cycles: a few ms of work).
CHUNK_CYCLES = 4096

#: The time-stamp counter is read where it is a plain user-space instruction (rdtsc).
USE_TICKS = platform.machine().lower() in ("x86_64", "amd64")

Controller = Any  # rr_toolkit.loop.controller.Controller (which the simulator imports)


def _why_not(controller: Controller, plant: object, record_accuracy: bool) -> str:
    """Why the compiled loop does not apply to this run (``""``: it does)."""
    from rr_toolkit.loop.controller import Controller as _Controller

    if controller.engine != "compiled":
        return "engine = python"
    if type(controller).step is not _Controller.step:
        return "the controller's step() is its own"
    fast = controller.compiled_step
    if fast is None:
        return f"the period is not compiled ({controller.engine_note})"
    if fast.kind == "rnn" and fast.converge:
        return "the RNN's converge use runs period by period (its back-off after a long solve)"
    if type(plant) is not KinematicPlant:
        return f"the plant is {getattr(plant, 'name', type(plant).__name__)!r}, not 'kinematic'"
    if record_accuracy:
        return "record_accuracy solves every QP a second time"
    return ""


def _desired_rotations(trajectory: Any, cycles: int, controller: Controller) -> np.ndarray | None:
    """The pose task's ``[R_d row major; ω_d]`` at ``t = k·dt`` (K, 12); (0, 12) otherwise.

    ``None`` when a value is not a (3, 3) and a (3,) array (the Python loop then says so).
    """
    if controller.m != 6:
        return np.empty((0, 12))
    dt = controller.config.dt_s
    rows = np.empty((cycles, 12))
    for k in range(cycles):
        rotation_d, omega_d = trajectory.rotation(k * dt)
        rotation_d, omega_d = np.asarray(rotation_d, dtype=float), np.asarray(omega_d, dtype=float)
        if rotation_d.shape != (3, 3) or omega_d.shape != (3,):
            return None
        rows[k, :9], rows[k, 9:] = rotation_d.reshape(9), omega_d
    return rows


class CompiledLoop:
    """The compiled cycles of one run (see the module docstring); build with :meth:`for_run`."""

    def __init__(self, controller: Controller, plant: KinematicPlant, reason: str) -> None:
        #: Why the Python loop runs every cycle (``""``: the compiled loop runs them).
        self.reason = reason
        #: Cycles the compiled loop ran.
        self.cycles = 0
        self.controller = controller
        self.plant = plant
        self._compiled = False  # the kernel called once (compiled or loaded from its cache)

    @classmethod
    def for_run(
        cls,
        controller: Controller,
        plant: object,
        log: SimulationLog,
        path: tuple[np.ndarray, np.ndarray, np.ndarray],
        trajectory: object,
        sane: tuple[np.ndarray, np.ndarray],
        record_accuracy: bool = False,
    ) -> CompiledLoop:
        """The compiled loop of a run; ``path`` = (x_d, ẋ_d, noise rows (K, 3) or (0, 3)).

        ``trajectory`` gives the pose task's ``rotation(t)``, sampled here at ``t = k·dt``;
        ``sane`` is the run's sane range: a⁰ and ``[â limit, θ limit, u limit]``
        (:func:`rr_toolkit.loop.simulator.simulate`).
        """
        reason = _why_not(controller, plant, record_accuracy)
        loop = cls(controller, plant, reason)  # type: ignore[arg-type]
        if not reason:
            loop.reason = loop._prepare(log, path, trajectory, sane)
        return loop

    def _prepare(
        self,
        log: SimulationLog,
        path: tuple[np.ndarray, np.ndarray, np.ndarray],
        trajectory: Any,
        sane: tuple[np.ndarray, np.ndarray],
    ) -> str:
        """The kernel's arrays for this run, or why the loop does not apply."""
        controller = self.controller
        robot = controller.robot
        fast = controller.compiled_step
        chain = robot.chain
        if not chain.supported:
            return f"the TRUE kinematics are not a compiled chain: {chain.reason}"
        self._fast = fast
        self._true_chain = chain.with_parameters(robot.true_parameters)
        desired = _desired_rotations(trajectory, log.t.shape[0], controller)
        if desired is None:
            return "the trajectory's rotation(t) is not a 3x3 rotation and a 3-vector"
        self._path = (*path, desired)
        fixed = controller.fixed_box
        n = robot.n
        if fixed is None:
            lo, hi = controller.speed_limits, controller.joint_limits
            self._limits = np.vstack([lo.lower, lo.upper, hi.lower, hi.upper])
            alpha = float(controller.config.alpha)
            self._box = np.empty((2, n))
        else:
            self._limits = np.empty((0, n))
            alpha = 0.0
            self._box = np.vstack(fixed)
        codes = [STATUS_CODES[s] for s in (Status.OPTIMAL, Status.INFEASIBLE, Status.INACCURATE)]
        self._run = np.array(
            [controller.config.dt_s, alpha, 1.0 if USE_TICKS else 0.0, *sane[1], *sane[0], *codes],
            dtype=float,
        )
        self._ticks = np.zeros(log.t.shape[0], dtype=np.int64)
        self._log = (
            log.x, log.theta, log.u, log.lb, log.ub, log.b0, log.J_hat_u, log.a_hat,
            log.e_o, log.status, log.iterations, log.clip, self._ticks,
        )  # fmt: skip
        self._counts = np.zeros(2, dtype=np.int64)
        self._step_times, self._solve_times = log.step_time_s, log.solve_time_s
        return ""

    def answer(self) -> tuple[np.ndarray, np.ndarray]:
        """θ and the solver's answer u of the last period the kernel ran (for a diverged run)."""
        fast = self._fast
        n, m = self.controller.robot.n, fast.m
        at = m * n + m
        return self.plant.state_arrays()[0].copy(), fast.out[at : at + n].copy()

    def run(self, start: int, stop: int) -> tuple[int, int]:
        """Cycles ``start …`` up to ``stop`` (at most :data:`CHUNK_CYCLES` of them).

        Returns ``(next cycle, outcome)``: the kernel's ``DONE``, ``PYTHON_PATH`` (the Python
        loop runs the next cycle) or ``DIVERGED`` (the next cycle's state left the sane range;
        the controller's state is after its period, nothing of it logged).
        """
        from rr_toolkit.loop import _loop_kernels

        fast = self._fast
        stop = min(stop, start + CHUNK_CYCLES)
        if not fast.prepare_period():
            return start, PYTHON_PATH
        arguments = (
            (self._true_chain, fast.chain),
            self._path,
            self._box,
            fast.pattern,
            self.controller.a_hat,
            (fast.settings, self._limits, self._run),
            fast.network_arrays(),
            fast.out,
            self._log,
            self._counts,
        )
        state, kind = self.plant.state_arrays(), KIND_CODES[fast.kind]
        if not self._compiled:  # a call of no cycle compiles (or loads) it, outside the timing
            _loop_kernels.cycles(kind, start, start, state, *arguments)
            self._compiled = True
        self._counts[1] = 0
        clipped = int(self._counts[0])
        began = time.perf_counter()
        k, outcome = _loop_kernels.cycles(kind, start, stop, state, *arguments)
        seconds = time.perf_counter() - began
        done = k - start + (1 if outcome == DIVERGED else 0)
        self._times(start, k, seconds)
        self.cycles += k - start
        self.plant.count_periods(k - start)
        fast.finish_periods(done, int(self._counts[0]) - clipped, seconds)
        return k, outcome

    def _times(self, start: int, stop: int, seconds: float) -> None:
        """Cycles ``start … stop − 1``'s step and solve times [s] (see the module docstring)."""
        if stop <= start:
            return
        times = self._ticks[start:stop]
        total = int(self._counts[1])
        step_s = self._step_times
        if total > 0:
            step_s[start:stop] = times * (seconds / total)
        else:
            step_s[start:stop] = seconds / (stop - start)
        self._solve_times[start:stop] = step_s[start:stop]
