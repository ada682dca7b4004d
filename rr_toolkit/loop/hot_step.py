"""The public ``Controller.step``'s hot path: one compiled call and little else (issue 29.5).

:meth:`rr_toolkit.loop.controller.Controller.step` checks its inputs, runs the period and
builds its result; for a period :class:`~rr_toolkit.loop.compiled_step.CompiledStep` covers,
those checks and the state's bookkeeping cost more than the compiled call itself.
:class:`HotStep` runs such a period with what is left once they are folded into the call:

* the **input checks** are the compiled call's own: its dispatcher takes only float64,
  C-contiguous, aligned, writable vectors (compiled for that one signature and nothing else,
  :func:`_kernel`), and the kernel (:func:`~rr_toolkit.loop._step_kernels.period_public`)
  checks the lengths and that every entry is finite before it touches anything.  Any other
  input (a list, an integer, strided or read-only array, a wrong length, a NaN) goes to the
  checked step, which takes it or names what is wrong, as before; after a refused type the
  hot path waits 16, 64, ... 4096 periods before it tries again (the dispatcher's refusal
  costs about 0.7 ms);
* the **state** the compiled period reads is the one :meth:`HotStep.arm` saw after a period
  :class:`CompiledStep` ran: the solver, law, estimate, configuration, limits and â by
  identity (assigning any of these controller attributes drops the hot path,
  :func:`disarming`; an assigned â is checked first), the
  law's compiled form, the exact solver's carried pattern and a dead-zone threshold checked
  every period;
* the **result** is the lazy one of a compiled period: ``u`` a view of this period's fresh
  output array, ``a_hat``, the QP and the solver's result built from it when read.

Anything else returns ``None`` with nothing touched and ``Controller.step`` runs the period as
before (an uncovered period on the Python path): the same answer either way, held by
tests/loop/test_hot_step.py.  It serves the position task, with a fixed Ω or with angle
limits (Ω of (2.10c) computed in the call from the limits and α packed when it armed: the
controller's limits are read-only arrays, and assigning new ones disarms), with the ``exact`` solver
and the JMPI/DLS baselines, for an estimate whose placements take the compiled store.  The
pose task and the RNN run :class:`CompiledStep`'s period from ``Controller.step``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from rr_toolkit.core.compiled import Refusals, strict
from rr_toolkit.loop._step_layout import CLIP, CLIPPED, HEADER
from rr_toolkit.loop.compiled_step import CompiledStep
from rr_toolkit.loop.step_output import StepOutput, _CompiledStepOutput

__all__ = ["HotStep", "disarming"]

_clock = time.perf_counter
_empty = np.empty
_new = _CompiledStepOutput.__new__
_LAZY = _CompiledStepOutput

#: :func:`~rr_toolkit.loop._step_kernels.period_public`, compiled for its one signature.
_KERNEL: Any = None


def _kernel(args: tuple[Any, ...]) -> Any:
    """The compiled kernel, made strict for the types of ``args`` (float64 vectors...)."""
    global _KERNEL
    if _KERNEL is None:
        from rr_toolkit.loop import _step_kernels

        _KERNEL = strict(_step_kernels.period_public, args)
    return _KERNEL


def disarming(name: str, doc: str, check: Callable[[Any, Any], Any] | None = None) -> property:
    """A controller attribute whose assignment drops its hot path (armed again when it applies).

    :class:`HotStep` holds the objects the attribute named when it was armed; assigning another
    (a new solver, law, estimate, configuration, limits or â) must reach the checked step, which
    reads them afresh.  The value lives in the instance's ``__dict__`` under ``name``;
    ``check(controller, value)``, if given, validates an assigned value and returns what is
    stored (raising the error that names what is wrong).
    """

    def get(self: Any) -> Any:
        try:
            return self.__dict__[name]
        except KeyError:
            raise AttributeError(name) from None

    def put(self: Any, value: Any) -> None:
        self.__dict__[name] = value if check is None else check(self, value)
        self.__dict__["_hot"] = None

    return property(get, put, doc=doc)


class HotStep:
    """One controller's hot path (see the module docstring); build it with :meth:`arm`."""

    __slots__ = (
        "_a_at",
        "_a_hat",
        "_clip_at",
        "_controller",
        "_estimate",
        "_exact",
        "_floats",
        "_ints",
        "_joints",
        "_frames",
        "_kept",
        "_law",
        "_lb",
        "_period",
        "_refusals",
        "_row",
        "_size",
        "_solver",
        "_threshold",
        "_u_at",
        "_ub",
        "stale",
    )

    @classmethod
    def arm(cls, period: CompiledStep) -> HotStep | Literal[False] | None:
        """The hot path of ``period``'s controller as its last compiled period left it.

        Call it right after a period ``period`` ran (its law form, pattern and estimate are then
        in place).  ``False``: the hot path never serves this controller (the pose task, the
        RNN); ``None``: not now (an estimate without the compiled store).
        """
        controller: Any = period.controller
        fixed = period._fixed_rows is not None and controller._fixed_box is not None
        limited = controller.joint_limits is not None and controller.config.alpha is not None
        if not (period.kind in ("exact", "baseline") and period.m == 3 and (fixed or limited)):
            return False
        blocks: Any = getattr(controller.estimate, "_blocks", None)
        usable = blocks is not None and period._stored
        if usable:  # its placement index pairs fit the room packed() left (2 per parameter)
            usable = blocks[1].size + blocks[3].size <= 2 * controller.robot.l
        return cls(period) if usable else None

    def __reduce__(self) -> tuple[Any, tuple[()]]:
        """A pickled or copied controller has no hot path until its next compiled period."""
        return _unarmed, ()

    def __init__(self, period: CompiledStep) -> None:
        controller: Any = period.controller
        law = controller.adaptation
        n, l = controller.robot.n, controller.robot.l  # noqa: E741 - the chapter's l
        #: Whether the state changed since this was armed (Controller.step then arms anew).
        self.stale = False
        self._refusals = Refusals()  # periods not tried after inputs of another type
        self._period, self._controller = period, controller
        self._a_hat = controller.a_hat  # updated in place; assigning another disarms
        self._solver, self._law = controller.solver, law
        self._kept, self._threshold = law._compiled, law.settings.get("threshold_m")
        self._estimate = estimate = controller.estimate
        joints, joints_at, frames, frames_at = estimate._blocks
        self._joints, self._frames = joints, frames
        self._exact, self._row = period.kind == "exact", period._row
        self._floats, self._ints = floats, ints = period._floats, period._ints
        speed, joint = controller.speed_limits, controller.joint_limits
        size = period._size
        self._u_at, self._a_at = slice(size, size + n), slice(size + n, size + n + l)
        self._clip_at = period._stats + CLIP
        if joint is None:  # Ω: the packed fixed rows
            self._lb, self._ub = controller._fixed_box
            self._size = size + n + l
        else:  # Ω from (2.10c) each period into out's last 2n, from the packed limits and α
            self._lb = slice(size + n + l, size + 2 * n + l)
            self._ub = slice(size + 2 * n + l, size + 3 * n + l)
            self._size = size + 3 * n + l
            at = int(ints[2] * ints[3] + ints[4]) + 2 * n  # after the chain, settings, fixed Ω
            floats[at : at + 4 * n] = np.concatenate(
                [speed.lower, speed.upper, joint.lower, joint.upper]
            )
            floats[at + 4 * n] = float(controller.config.alpha)
        # The header's flags and counts, the estimate's placement index pairs after the pattern.
        ints[HEADER.index("limits")] = joint is not None
        ints[HEADER.index("joints")] = joints_at.shape[1]
        ints[HEADER.index("frames")] = frames_at.shape[1]
        at = len(HEADER) + 2 * n
        pairs = np.concatenate([joints_at.ravel(), frames_at.ravel()])
        ints[at : at + pairs.size] = pairs
        if _KERNEL is None:  # its one signature, from arrays of the checked step's types
            vectors = (np.empty(n), np.empty(3), np.empty(3), np.empty(3), np.empty(l))
            own = (floats, ints, _empty(self._size), joints, frames, estimate._params)
            _kernel((*vectors, *own))

    def step(
        self, theta: np.ndarray, x: np.ndarray, x_d: np.ndarray, xd_dot: np.ndarray
    ) -> StepOutput | None:
        """``Controller.step(theta, x, x_d, xd_dot)`` as one compiled call, or None (not run)."""
        start = _clock()
        refusals = self._refusals  # inputs of another type lately: the checked step a while
        if refusals.waiting and refusals.skip():
            return None
        controller = self._controller
        solver: Any = self._solver
        law: Any = self._law  # (a new solver, law, estimate, config or limits disarms: disarming)
        if (
            law._compiled is not self._kept
            or (self._exact and (solver._pattern is not self._row or solver._last_infeasible))
            or (self._threshold is not None and law.settings.get("threshold_m") != self._threshold)
        ):
            self.stale = True  # the state changed since arm(): Controller.step's own path
            return None
        out = _empty(self._size)
        kernel_start = _clock()
        try:
            code = _KERNEL(
                theta, x, x_d, xd_dot, self._a_hat, self._floats, self._ints, out,
                self._joints, self._frames, self._estimate._params,
            )  # fmt: skip
        except TypeError:  # not float64 C-contiguous writable vectors: the checked step
            refusals.refused()
            return None
        kernel_s = _clock() - kernel_start
        clip = 0.0
        if code:
            if code != CLIPPED:  # a wrong length, a non-finite entry, a Python-path period
                return None
            clip = out.item(self._clip_at)
            controller.clipped_count += 1
        solver._backend_s = kernel_s  # (the exact solver's pattern and shape: already ours)
        controller.cycles += 1
        period = self._period
        period.periods += 1
        lazy = _new(_LAZY)
        lazy._period, lazy._done = period, (out, self._lb, self._ub, kernel_s, self._a_at, clip)
        lazy.u, lazy.clip_rad_s, lazy.fallback_used = out[self._u_at], clip, False
        lazy.step_time_s = _clock() - start
        return lazy


def _unarmed() -> None:
    """What a pickled :class:`HotStep` becomes (:meth:`HotStep.__reduce__`)."""
    return None
