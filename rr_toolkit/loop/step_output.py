"""What one control period returns: :class:`StepOutput`, and its lazy form for a compiled period.

:meth:`rr_toolkit.Controller.step` returns a :class:`StepOutput`.  When the period ran as one
compiled call (:class:`~rr_toolkit.loop.compiled_step.CompiledStep`) it is a
``_CompiledStepOutput``: the same fields, with ``result``, ``qp``, ``b0``, ``J_hat_u`` and
``extras`` built from that call's output when first read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult

if TYPE_CHECKING:
    from rr_toolkit.loop.compiled_step import CompiledStep

__all__ = ["StepOutput"]


@dataclass(slots=True)
class StepOutput:
    """What one control period produced (arrays are fresh copies).

    ``u``: the command [rad/s] the joints receive.  ``a_hat``: the estimate â [m] after this
    period's adaptation.  ``b0``: the QP's right-hand side (2.10b) [m/s; rad/s in the pose
    task's rotation rows].  ``J_hat_u``: the estimated task velocity Ĵu.  ``result``: the
    solver's :class:`~rr_toolkit.qp.result.SolveResult`; ``qp``: the
    :class:`~rr_toolkit.qp.problem.VelocityQP` it solved.  ``fallback_used``: whether the
    controller's fallback replaced an unusable answer.  ``step_time_s``: the period's time
    from after the input checks.  ``clip_rad_s``: how far the solver's answer lay outside Ω
    [rad/s] when it was clipped onto it (0 otherwise).  ``extras``: further figures of the
    period (empty from the built-in controller).
    """

    u: np.ndarray
    a_hat: np.ndarray
    b0: np.ndarray
    J_hat_u: np.ndarray
    result: SolveResult
    qp: VelocityQP
    fallback_used: bool
    step_time_s: float = 0.0
    clip_rad_s: float = 0.0
    extras: dict[str, float] = field(default_factory=dict)


def _built_on_read(name: str, build: Any) -> property:
    """A :class:`StepOutput` field of :class:`_CompiledStepOutput`: ``build(self)`` on first read.

    The value lives in StepOutput's own slot (so equality, ``repr``, pickling and
    ``dataclasses.replace`` see an ordinary field); while the slot is empty it is built.
    """
    slot = StepOutput.__dict__[name]  # the slot's member descriptor

    def get(self: _CompiledStepOutput) -> Any:
        try:
            return slot.__get__(self, StepOutput)
        except AttributeError:  # not read yet
            value = build(self)
            slot.__set__(self, value)
            return value

    def put(self: _CompiledStepOutput, value: Any) -> None:
        slot.__set__(self, value)

    return property(get, put, doc=f"StepOutput.{name}, built from the compiled period when read.")


class _CompiledStepOutput(StepOutput):
    """:meth:`Controller.step`'s result of a compiled period (issue 29.5).

    ``u``, ``a_hat``, ``fallback_used``, ``step_time_s`` and ``clip_rad_s`` are set at once;
    ``result``, ``qp``, ``b0``, ``J_hat_u`` and ``extras`` are built from the kernel's output
    array (this period's own, fresh) when first read — the same values the Python objects of
    :meth:`Controller.step_trusted` carry, without their cost for a loop that reads only u.
    """

    __slots__ = ("_period", "_done")

    _period: CompiledStep
    #: :meth:`CompiledStep.step_output`'s ``(out, lb, ub, kernel time [s], u, clip)``; from
    #: :class:`~rr_toolkit.loop.hot_step.HotStep` the fifth is the slice of ``out`` holding â, and
    #: with angle limits ``lb`` and ``ub`` are the slices of ``out`` holding Ω.
    _done: tuple[np.ndarray, Any, Any, float, Any, float]

    def _result(self) -> SolveResult:
        out, _, _, kernel_s, _, _ = self._done
        return self._period.result_of(out, kernel_s)

    def _qp(self) -> VelocityQP:
        out, lb, ub, _, _, _ = self._done
        if type(lb) is slice:  # the hot path's Ω with angle limits: rows of its out
            lb, ub = out[lb], out[ub]
        return self._period.qp_of(out, lb, ub)

    def _a_hat(self) -> np.ndarray:
        """â after the period: the tail of the hot path's ``out`` (the others set ``a_hat``)."""
        out, _, _, _, a_at, _ = self._done
        return out[a_at]

    a_hat = _built_on_read("a_hat", _a_hat)
    result = _built_on_read("result", _result)
    qp = _built_on_read("qp", _qp)
    b0 = _built_on_read("b0", lambda self: self.qp.b)
    J_hat_u = _built_on_read("J_hat_u", lambda self: self.qp.J @ self.u)
    extras = _built_on_read("extras", lambda self: {})
