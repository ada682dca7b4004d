"""The RNN's compiled period (compiled_step kind ``rnn``) against the Python Controller._advance.

Two controllers with the RNN (track and converge use) see the same inputs every period of a
closed loop (a kinematic plant driven by the Python controller's command), as in
tests/loop/test_compiled_step.py, whose comparison this reuses: b₀, Ĵ, Ω, â and the counters to
1e-12, u and λ to 1e-10 · (1 + their size), the integration steps and statuses equal, and every
field of the SolveResult but the timings as the RNN's own solve gives it.

**The tolerance.**  Both engines run the same compiled integration
(:func:`rr_toolkit.solvers._rnn_kernels.run`) on the same carried state; the only difference in
their inputs is Ĵ (the chain's against Pinocchio's, a few ulps apart).  Over one period the
network is a stable linear system (h/ε = 0.125 by default; |R(h s/ε)| < 1 for every mode but the
marginal λ along ker Ĵᵀ), so that difference is not amplified by a solve as the ``exact``
kind's (ĴĴᵀ)⁻¹ amplifies it; it enters each step at round-off level and the carried state keeps
it from period to period, decaying.  Seen here over 400 periods: ≤ 1.3e-15 · (1 + size) at the
default ε (h/ε = 0.125), 1.2e-14 at h/ε = 2 (RK4 leaving Ω, clipped), 1.7e-14 at h/ε = 1.43 on
the pose task (near RK4's bound there, 1.54); â ≤ 1e-16.  (A step beyond the bound amplifies
it: ε = 0.4 ms on the pose task gave 1.7e-10.)  1e-10 · (1 + size), test_compiled_step's
tolerance, is far above round-off and far below a wrong term (≥ 1e-6).
"""

from __future__ import annotations

import dataclasses
import pickle
from typing import Any

import numpy as np
import pytest
from test_compiled_step import _close, _compare, _pair, circle_inputs

from rr_toolkit.loop._step_layout import RNN_SETTINGS
from rr_toolkit.qp.result import SolveResult, Status

#: Periods per run (0.4 s at 1 kHz).
PERIODS = 400

#: The converge use's settings in these loops.
_CONVERGE = {"mode": "converge", "max_steps": 2000}

#: (robot, controller settings, RNN settings, start offset below the circle [m]).
Case = tuple[str, dict[str, Any], dict[str, Any], float]

#: Name -> case.
CASES: dict[str, Case] = {
    "jaco2-track-position-adapt": ("jaco2", {"task": "position"}, {}, 0.15),
    "jaco2-track-position-off": ("jaco2", {"task": "position", "adapt": False}, {}, 0.15),
    "panda-track-pose-adapt": ("panda", {"task": "pose"}, {}, 0.15),
    "jaco2-track-pose-off": ("jaco2", {"task": "pose", "adapt": False}, {}, 0.05),
    # α = 0.5: the angle limits bind u in most periods
    "panda-track-angle-limits": ("panda", {"task": "position", "alpha": 0.5}, {}, 0.15),
    "panda-track-euler-limits": (
        "panda", {"task": "position", "alpha": 0.5}, {"integrator": "euler"}, 0.15,
    ),
    "panda-track-cold": (
        "panda", {"task": "position"}, {"warm_start": False, "step_s": 2.5e-4}, 0.15,
    ),
    # h/ε = 2 (RK4's bound on these position Jacobians: 2.79): RK4 leaves Ω by its integration
    # error; the clip policy, then the fallback one
    "panda-track-clip": (
        "panda", {"task": "position", "speed_limit_rad_s": 0.3}, {"epsilon": 5e-4}, 0.15,
    ),
    "panda-track-no-clip": (
        "panda",
        {"task": "position", "speed_limit_rad_s": 0.3, "outside_omega": "fallback"},
        {"epsilon": 5e-4},
        0.15,
    ),
    # h/ε = 1.43 (RK4's bound on the pose Jacobians: 1.54 at the default pose)
    "jaco2-track-pose-stiff": (
        "jaco2", {"task": "pose", "speed_limit_rad_s": 0.5}, {"epsilon": 7e-4}, 0.05,
    ),
    # converge use: max_steps 2000, within the steps its Python solve runs before it reads the
    # clock (its periods that end in max_iter are then the same on both engines)
    "panda-converge-position-adapt": ("panda", {"task": "position"}, _CONVERGE, 0.0),
    "panda-converge-angle-limits": (
        "panda", {"task": "position", "alpha": 1.0}, _CONVERGE, 0.0,
    ),
    "panda-converge-pose-off": (
        "panda", {"task": "pose", "adapt": False}, {**_CONVERGE, "tol": 1e-6}, 0.0,
    ),
}  # fmt: skip


def _same_result(result: SolveResult, reference: SolveResult) -> None:
    """Every field of the Python path's result, the timings aside, of the same type."""
    names = {f.name for f in dataclasses.fields(SolveResult)}
    assert set(vars(result)) == set(vars(reference)) == names
    for name in sorted(names - {"solve_time_s", "backend_time_s"}):
        mine, theirs = getattr(result, name), getattr(reference, name)
        assert type(mine) is type(theirs), name
        if name in ("u", "lam"):
            _close(mine, theirs, name, relative=True)
        elif name == "extras":
            assert mine.keys() == theirs.keys()
            for key, value in theirs.items():
                assert type(mine[key]) is type(value), key
                if isinstance(value, float):
                    _close(mine[key], value, key, relative=True)
                else:
                    assert mine[key] == value, key
        elif name == "residuals" and theirs is not None:
            _close(np.array(mine), np.array(theirs), name, relative=True)
        else:
            assert mine == theirs, name
    assert result.solve_time_s == result.backend_time_s > 0.0


def _run(case: Case) -> tuple[Any, Any, list[Status]]:
    """The closed loop of a case of CASES: both controllers, every period compared."""
    name, settings, options, offset = case
    robot, python, compiled = _pair(name, settings, "rnn", options)
    fast = compiled.compiled_step
    assert fast is not None and fast.kind == "rnn" and compiled.engine_note == ""
    theta = robot.default_theta.copy()
    x0 = robot.position(theta)
    rotation_d = robot.rotation(theta)
    centre = x0 + np.array([0.0, 0.0, -offset])
    dt = python.config.dt_s
    statuses = []
    for k in range(PERIODS):
        x, x_d, xd_dot, orientation = circle_inputs(robot, theta, k * dt, centre, rotation_d)
        reference = python._advance(theta, x, x_d, xd_dot, orientation)
        periods = fast.periods
        step = compiled._advance(theta, x, x_d, xd_dot, orientation)
        _compare(step, reference, compiled, python)
        if fast.periods > periods:  # the compiled period ran: its result is the solver's
            _same_result(step[2], reference[2])
        mine, theirs = compiled.solver.state, python.solver.state
        _close(mine[0], theirs[0], "carried u", relative=True)
        _close(mine[1], theirs[1], "carried lambda", relative=True)
        statuses.append(reference[2].status)
        theta = theta + dt * reference[0]
    return python, compiled, statuses


@pytest.mark.parametrize("case", CASES)
def test_the_compiled_rnn_period_equals_the_python_period(case: str) -> None:
    """Every period of a closed loop: the same command, QP, result, state and estimate."""
    python, compiled, statuses = _run(CASES[case])
    fast = compiled.compiled_step
    # it did not silently fall back to the Python path (which runs the converge use's periods
    # that end in max_iter, the pose task's first 56 here, and the fallback policy's)
    assert fast.periods > PERIODS * 0.8
    assert python.compiled_step is None
    if "clip" in case:  # the hot path's clip, and the fallback policy's periods on Python's
        assert python.clipped_count > 0 if "no-clip" not in case else python.fallback_count > 0
    if "converge" in case:
        assert Status.OPTIMAL in statuses and set(statuses) <= {Status.OPTIMAL, Status.MAX_ITER}
    else:
        assert Status.INACCURATE in statuses


def test_converge_periods_it_cannot_finish_make_it_skip_the_next_ones() -> None:
    """Far from the circle, jaco2's QPs need more steps than one call runs: it backs off."""
    spec: Case = (
        "jaco2",
        {"task": "position", "adapt": False},
        {**_CONVERGE, "max_steps": 3000},
        0.15,
    )
    python, compiled, statuses = _run(spec)  # still the Python path's periods, every one
    fast = compiled.compiled_step
    tried = PERIODS - fast.skipped
    assert Status.MAX_ITER in statuses and python.fallback_count > 0
    assert fast.skipped > 0 and tried < PERIODS // 4
    assert fast.periods < tried  # most tries failed, each skipping the next 1, 2, 4... 64


def test_a_period_left_to_the_python_path_leaves_the_state_as_it_was() -> None:
    """A non-finite answer (here from a NaN target): None, with ξ, â and the counts untouched."""
    robot, _, compiled = _pair("panda", {"task": "position"}, "rnn", {})
    fast = compiled.compiled_step
    assert fast is not None
    theta = robot.default_theta
    x = robot.position(theta)
    for _ in range(3):
        assert fast.advance(theta, x, x + 1e-3, np.zeros(3), None, None) is not None
    state, a_hat = compiled.solver.state, compiled.a_hat.copy()
    assert state is not None and np.any(state[0] != 0.0)
    nan = np.full(3, np.nan)
    assert fast.advance(theta, x, nan, np.zeros(3), None, None) is None
    after = compiled.solver.state
    assert after is not None
    np.testing.assert_array_equal(after[0], state[0])
    np.testing.assert_array_equal(after[1], state[1])
    np.testing.assert_array_equal(compiled.a_hat, a_hat)
    assert (fast.periods, compiled.cycles) == (3, 3)


def test_a_converge_period_not_done_before_the_clock_is_read_goes_to_the_python_path() -> None:
    """Converge use past its first check period and chunk (the Python solve's clock): None."""
    robot, python, compiled = _pair("jaco2", {"task": "position"}, "rnn", {"mode": "converge"})
    fast = compiled.compiled_step
    assert fast is not None
    theta = robot.default_theta
    x = robot.position(theta)
    far = x + np.array([0.0, 0.0, -0.3])  # infeasible under the speed limits: never converges
    assert fast.advance(theta, x, far, np.zeros(3), None, None) is None
    assert compiled.solver.state is None and fast.periods == 0
    assert fast._rnn[RNN_SETTINGS.index("steps")] == 2010  # the cap: 10 steps, one chunk of 2000


def test_a_controller_that_ran_compiled_rnn_periods_pickles_with_its_state() -> None:
    robot, _, compiled = _pair("jaco2", {"task": "position"}, "rnn", {})
    theta = robot.default_theta
    x = robot.position(theta)
    for _ in range(3):
        compiled.step(theta, x, x + 1e-3, np.zeros(3))
    copy = pickle.loads(pickle.dumps(compiled))
    one = compiled.step(theta, x, x + 2e-3, np.zeros(3))
    two = copy.step(theta, x, x + 2e-3, np.zeros(3))
    np.testing.assert_array_equal(one.u, two.u)
    ours, theirs = compiled.compiled_step, copy.compiled_step
    assert ours is not None and theirs is not None and ours.periods == theirs.periods == 4


def test_the_numpy_kernel_says_why_it_is_not_compiled() -> None:
    _, _, compiled = _pair("jaco2", {"task": "position"}, "rnn", {"kernel": "numpy"})
    assert compiled.compiled_step is None and "NumPy kernel" in compiled.engine_note
