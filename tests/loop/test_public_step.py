"""The public ``Controller.step`` on the compiled period (issue 29.5): its lazy result.

When a period runs as one compiled call, :meth:`Controller.step` returns a StepOutput whose
``result``, ``qp``, ``b0``, ``J_hat_u`` and ``extras`` are built from that call's own output
when first read.  Held here, every period of a closed loop (the far-start circle of
tests/loop/test_compiled_step.py, whose tolerances apply: the two Ĵ are a few ulps apart):

* every field equals the Python engine's ``step`` output, whether it is read at once or after
  later periods ran (the output holds its own period's arrays, not the controller's);
* ``u`` and ``a_hat`` are fresh copies (writing them changes neither the result nor the
  controller), and so is each lazily built field of one period against the next;
* the lazy output behaves as a StepOutput: equality, ``dataclasses.replace``, pickling.
"""

from __future__ import annotations

import dataclasses
import pickle
from typing import Any

import numpy as np
import pytest
from test_compiled_step import _close, _compare, _pair, circle_inputs, closed_loops

from rr_toolkit.loop.controller import Controller, StepOutput, _CompiledStepOutput

#: Periods of each closed loop (the far start's infeasible periods, then tracking).
PERIODS = 300

#: Case -> (robot, controller settings, solver, solver settings): both tasks, every kind.
CASES: dict[str, tuple[str, dict[str, Any], str, dict[str, Any]]] = {
    "jaco2-position-exact": ("jaco2", {"task": "position"}, "exact", {}),
    "panda-pose-exact": ("panda", {"task": "pose"}, "exact", {}),
    "panda-limits-exact": ("panda", {"task": "position", "alpha": 5.0}, "exact", {}),
    "jaco2-jmpi": ("jaco2", {"task": "position"}, "jmpi", {}),
    "panda-dls-pose": ("panda", {"task": "pose"}, "dls", {}),
    "jaco2-rnn": ("jaco2", {"task": "position"}, "rnn", {}),
}


def _as_tuple(out: StepOutput) -> tuple:
    """What :func:`_compare` takes: ``(u, qp, result, fallback, clip, time)``."""
    return out.u, out.qp, out.result, out.fallback_used, out.clip_rad_s, out.step_time_s


def _loop(case: str) -> tuple[list[StepOutput], list[StepOutput], Controller, Controller]:
    """Both engines' public step outputs over the closed loop, nothing read until the end."""
    name, settings, solver, options = CASES[case]
    robot, python, compiled = _pair(name, settings, solver, options)
    ours, theirs = closed_loops(robot, python, compiled, PERIODS)
    return ours, theirs, python, compiled


@pytest.mark.parametrize("case", CASES)
def test_every_field_equals_the_python_step_read_after_the_loop(case: str) -> None:
    ours, theirs, python, compiled = _loop(case)
    lazy = sum(isinstance(out, _CompiledStepOutput) for out in ours)
    assert lazy > PERIODS // 10, lazy  # it ran them (the rest: the far start's infeasible ones)
    assert not any(isinstance(out, _CompiledStepOutput) for out in theirs)
    for mine, reference in zip(ours, theirs, strict=True):
        _close(mine.b0, reference.b0, "b0")
        _close(mine.J_hat_u, reference.J_hat_u, "J_hat_u", relative=True)
        _close(mine.a_hat, reference.a_hat, "a_hat")
        assert mine.extras == reference.extras
        assert (mine.result.residuals is None) == (reference.result.residuals is None)
        assert mine.result.solve_time_s > 0.0 and mine.step_time_s > 0.0
    # the controllers' own state as the Python engine left it (counters, â, estimate)
    _compare(_as_tuple(ours[-1]), _as_tuple(theirs[-1]), compiled, python)


@pytest.mark.parametrize("case", ["jaco2-position-exact", "panda-pose-exact", "jaco2-jmpi"])
def test_each_period_equals_the_python_step_read_at_once(case: str) -> None:
    name, settings, solver, options = CASES[case]
    robot, python, compiled = _pair(name, settings, solver, options)
    theta = robot.default_theta.copy()
    centre = robot.position(theta) + np.array([0.0, 0.0, -0.15])
    rotation_d = robot.rotation(theta)
    for k in range(PERIODS):
        t = k * python.config.dt_s
        x, x_d, xd_dot, orientation = circle_inputs(robot, theta, t, centre, rotation_d)
        reference = python.step(theta, x, x_d, xd_dot, orientation)
        mine = compiled.step(theta, x, x_d, xd_dot, orientation)
        _compare(_as_tuple(mine), _as_tuple(reference), compiled, python)
        theta = theta + python.config.dt_s * reference.u


def _one_compiled_output() -> tuple[Controller, StepOutput, tuple]:
    robot, _, compiled = _pair("jaco2", {"task": "position"})
    theta = robot.default_theta.copy()
    x = robot.position(theta)
    inputs = (theta, x, x + np.array([1e-3, 0.0, 0.0]), np.zeros(3))
    out = compiled.step(*inputs)
    assert isinstance(out, _CompiledStepOutput)
    return compiled, out, inputs


def test_u_and_a_hat_are_fresh_copies_and_the_fields_belong_to_their_period() -> None:
    controller, out, inputs = _one_compiled_output()
    u, a_hat, result_u = out.u.copy(), out.a_hat.copy(), out.result.u.copy()
    out.u[:] = 99.0
    out.a_hat[:] = 99.0
    np.testing.assert_array_equal(out.result.u, result_u)  # the result's u is its own
    assert not np.shares_memory(out.u, out.result.u)
    assert not np.shares_memory(out.a_hat, controller.a_hat)
    assert not np.any(controller.a_hat == 99.0)
    second = controller.step(*inputs)  # the next period does not touch the first's fields
    b0 = out.b0.copy()  # built now, after the second period ran
    np.testing.assert_array_equal(out.b0, b0)
    assert not np.shares_memory(second.qp.J, out.qp.J)
    np.testing.assert_array_equal(out.u, 99.0)  # the first output kept what was written
    assert not np.array_equal(second.a_hat, a_hat)  # the second period adapted â again
    assert np.all(np.abs(second.u - u) < 1e-3)  # from the same inputs: nearly the same u


def test_the_lazy_output_is_an_ordinary_step_output() -> None:
    _, out, _ = _one_compiled_output()
    assert isinstance(out, StepOutput)
    eager = StepOutput(**{f.name: getattr(out, f.name) for f in dataclasses.fields(StepOutput)})
    assert dataclasses.astuple(eager)[6:] == dataclasses.astuple(out)[6:]
    replaced = dataclasses.replace(out, fallback_used=True)
    assert replaced.fallback_used and replaced.result is out.result
    assert not out.fallback_used
    out.extras["note"] = 1.0  # a field set by the caller stays set
    assert out.extras == {"note": 1.0}
    copy = pickle.loads(pickle.dumps(out))
    np.testing.assert_array_equal(copy.u, out.u)
    np.testing.assert_array_equal(copy.qp.J, out.qp.J)
    assert copy.result.iterations == out.result.iterations and copy.extras == out.extras
    assert "StepOutput" in type(out).__mro__[1].__name__ and "u=array" in repr(out)
