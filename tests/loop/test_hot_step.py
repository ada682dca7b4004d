"""The public ``Controller.step``'s hot path (rr_toolkit.loop.hot_step, issue 29.5).

The hot path checks its inputs inside the compiled call (the dispatcher takes only the types
it was compiled for, the kernel checks lengths and finiteness) and the controller's state by
identity.  The rule held here: **whatever the hot path is handed, the answer is the checked
step's** — the Python engine's result, or the same named error with the state unchanged — and
no kernel is compiled again.  The cases: the closed loop of tests/loop/test_compiled_step.py
(its tolerances) with a fixed Ω and with angle limits, the exact solver and the baselines;
inputs of every odd kind and every wrong kind; the state changed between periods (reset, a new
law, a new â, a new estimate store, a new solver); and a controller pickled or copied mid-run.
"""

from __future__ import annotations

import copy
import pickle
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from odd_arrays import ODD, WRONG, signatures
from test_compiled_step import _close, _compare, _pair, closed_loops

from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.loop.adaptation import make_adaptation
from rr_toolkit.loop.controller import Controller, StepOutput
from rr_toolkit.loop.hot_step import HotStep
from rr_toolkit.model.definition import Limits
from rr_toolkit.qp.registry import get_solver

numba = pytest.importorskip("numba")

#: Case -> (robot, controller settings, solver): Ω fixed and with angle limits, every kind.
CASES: dict[str, tuple[str, dict[str, Any], str]] = {
    "jaco2-exact": ("jaco2", {"task": "position"}, "exact"),
    "panda-limits-exact": ("panda", {"task": "position", "alpha": 5.0}, "exact"),
    "jaco2-jmpi": ("jaco2", {"task": "position"}, "jmpi"),
    "panda-limits-dls": ("panda", {"task": "position", "alpha": 5.0}, "dls"),
}


@pytest.fixture
def hot_periods(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """A counter of the periods the hot path ran (HotStep.step returning a result)."""
    ran = [0]
    step = HotStep.step

    def counted(self: HotStep, *args: Any) -> StepOutput | None:
        out = step(self, *args)
        ran[0] += out is not None
        return out

    monkeypatch.setattr(HotStep, "step", counted)
    return ran


def _as_tuple(out: StepOutput) -> tuple:
    return out.u, out.qp, out.result, out.fallback_used, out.clip_rad_s, out.step_time_s


def _run(
    case: str, periods: int, between: Callable[[int, Controller], None] | None = None
) -> tuple[Controller, Controller, list[StepOutput], list[StepOutput]]:
    """Both engines over the circle loop; ``between(k, c)`` acts on each before period k."""
    name, settings, solver = CASES[case]
    robot, python, compiled = _pair(name, settings, solver)
    ours, theirs = closed_loops(robot, python, compiled, periods, between)
    return python, compiled, ours, theirs


def _same_periods(ours: list[StepOutput], theirs: list[StepOutput], a: Any, b: Any) -> None:
    for mine, reference in zip(ours, theirs, strict=True):
        _close(mine.u, reference.u, "u", relative=True)
        _close(mine.a_hat, reference.a_hat, "a_hat")
        _close(mine.b0, reference.b0, "b0")
        _close(mine.qp.lb, reference.qp.lb, "lb")
        _close(mine.qp.ub, reference.qp.ub, "ub")
        assert mine.result.status is reference.result.status
        assert mine.fallback_used == reference.fallback_used
    _compare(_as_tuple(ours[-1]), _as_tuple(theirs[-1]), a, b)
    assert a.cycles == b.cycles and a.clipped_count == b.clipped_count


@pytest.mark.parametrize("case", CASES)
def test_the_hot_path_runs_the_loop_and_equals_the_python_step(
    case: str, hot_periods: list[int]
) -> None:
    python, compiled, ours, theirs = _run(case, 300)
    period = compiled.compiled_step
    assert period is not None
    # it ran most of the compiled periods (the others: the first after a Python-path one)
    assert hot_periods[0] > 50 and hot_periods[0] >= 0.8 * period.periods, (hot_periods, period)
    _same_periods(ours, theirs, compiled, python)
    assert compiled.solver._backend_s > 0.0 and ours[-1].result.solve_time_s > 0.0


def _armed(case: str = "jaco2-exact") -> tuple[Any, Controller, Controller, list[Any]]:
    """A compiled controller whose hot path is armed, its Python twin, and one period's inputs."""
    name, settings, solver = CASES[case]
    robot, python, compiled = _pair(name, settings, solver)
    theta = robot.default_theta + 0.05
    x = robot.position(theta)
    inputs: list[Any] = [theta, x, x + np.array([1e-3, -1e-3, 5e-4]), np.zeros(3)]  # feasible
    python.step(*inputs)
    compiled.step(*inputs)
    assert isinstance(compiled._hot, HotStep)
    return robot, python, compiled, inputs


def _signatures() -> int:
    from rr_toolkit.loop import _step_kernels

    return signatures(_step_kernels, "period_public")


def _state(c: Controller, theta: np.ndarray) -> tuple:
    return c.a_hat.copy(), c.estimate.position(theta).copy(), c.cycles, c.solver._pattern.copy()


@pytest.mark.parametrize("which", range(4))
@pytest.mark.parametrize("kind", ODD)
def test_an_odd_input_gets_the_checked_steps_answer(which: int, kind: str) -> None:
    _, python, compiled, inputs = _armed()
    if "whole numbers" in kind:  # values that survive the cast unchanged
        inputs[which] = np.round(inputs[which])
    odd: list[Any] = list(inputs)
    odd[which] = ODD[kind](inputs[which])
    before = _signatures()
    reference, got = python.step(*odd), compiled.step(*odd)
    _close(got.u, reference.u, "u", relative=True)
    _close(got.a_hat, reference.a_hat, "a_hat")
    assert _signatures() == before  # nothing compiled for the odd type
    again = compiled.step(*inputs)  # and the hot path serves the next ordinary period
    _close(again.u, python.step(*inputs).u, "u", relative=True)


@pytest.mark.parametrize("which", range(4))
@pytest.mark.parametrize("kind", WRONG)
def test_a_wrong_input_gets_the_checked_steps_error_and_changes_nothing(
    which: int, kind: str
) -> None:
    _, python, compiled, inputs = _armed()
    bad: list[Any] = list(inputs)
    bad[which] = WRONG[kind](inputs[which])
    before, signatures = _state(compiled, inputs[0]), _signatures()
    with pytest.raises(InvalidInputError) as theirs:
        python.step(*bad)
    with pytest.raises(InvalidInputError) as ours:
        compiled.step(*bad)
    assert str(ours.value) == str(theirs.value)
    after = _state(compiled, inputs[0])
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)
    assert _signatures() == signatures
    _close(compiled.step(*inputs).u, python.step(*inputs).u, "u", relative=True)


def _new_law(k: int, c: Controller) -> None:
    if k == 150:
        c.adaptation = make_adaptation("sigma", c.gamma, c.a_hat, {"sigma": 0.5})


def _reset(k: int, c: Controller) -> None:
    if k == 150:
        c.reset()


def _new_estimate(k: int, c: Controller) -> None:
    if k == 150:
        c.a_hat = c.a_hat + 1e-3  # a new array, and the estimate's plain store (a list)
        c.estimate.set_parameters(c.a_hat.tolist())


def _solver_reset(k: int, c: Controller) -> None:
    if k % 50 == 0:
        c.solver.reset()


def _new_solver(k: int, c: Controller) -> None:
    if k == 150:
        c.solver = type(c.solver)()


def _law_setting(k: int, c: Controller) -> None:
    if k == 150:
        c.adaptation = make_adaptation("dead-zone", c.gamma, c.a_hat, {"threshold_m": 1e-3})
    if k == 200:
        c.adaptation.settings["threshold_m"] = 1e-2  # noticed without a reset


@pytest.mark.parametrize(
    "change", [_new_law, _reset, _new_estimate, _solver_reset, _new_solver, _law_setting]
)
def test_a_state_changed_between_periods_is_seen(change: Callable, hot_periods: list[int]) -> None:
    python, compiled, ours, theirs = _run("jaco2-exact", 260, change)
    _same_periods(ours, theirs, compiled, python)
    assert hot_periods[0] > 50


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_a_controller_copied_mid_run_goes_on_as_the_original(how: str) -> None:
    robot, _, compiled, inputs = _armed("panda-limits-exact")
    twin = pickle.loads(pickle.dumps(compiled)) if how == "pickle" else copy.deepcopy(compiled)
    assert twin._hot is None  # re-armed by its next compiled period, on its own arrays
    theta = inputs[0]
    for _ in range(20):
        x = robot.position(theta)
        step: list[Any] = [theta, x, x + np.array([2e-3, 0.0, -1e-3]), np.zeros(3)]
        a, b = compiled.step(*step), twin.step(*step)
        np.testing.assert_array_equal(a.u, b.u)
        np.testing.assert_array_equal(a.a_hat, b.a_hat)
        np.testing.assert_array_equal(a.qp.lb, b.qp.lb)
        theta = theta + 1e-3 * a.u
    assert isinstance(twin._hot, HotStep) and twin._hot._floats is not compiled._hot._floats
    np.testing.assert_array_equal(twin.a_hat, compiled.a_hat)


@pytest.mark.parametrize(
    "value, error",
    [
        (lambda a: a[:-1].copy(), "entries"),
        (lambda a: np.where(np.arange(a.size) == 0, np.nan, a), "non-finite"),
        (lambda a: "0.1", "vector"),
    ],
)
def test_an_assigned_a_hat_is_checked(value: Callable, error: str) -> None:
    _, _, compiled, _ = _armed()
    before = compiled.a_hat.copy()
    with pytest.raises(InvalidInputError, match=error):
        compiled.a_hat = value(before)
    np.testing.assert_array_equal(compiled.a_hat, before)


@pytest.mark.parametrize("form", ["list", "read-only", "strided"])
def test_an_assigned_a_hat_of_another_form_adapts_as_a_float_one(form: str) -> None:
    _, python, compiled, inputs = _armed()
    start = python.a_hat + 1e-3
    python.a_hat = start.copy()
    compiled.a_hat = ODD[form](start)
    assert compiled.a_hat.dtype == np.float64 and compiled.a_hat.flags.carray
    for _ in range(3):  # â moves as the float one does, on the hot path too
        _close(compiled.step(*inputs).a_hat, python.step(*inputs).a_hat, "a_hat")
    assert isinstance(compiled._hot, HotStep)


#: Attribute -> values of the wrong kind, each named by an InvalidInputError on assignment.
WRONG_ATTRIBUTES: dict[str, list[Any]] = {
    "solver": ["exact", None, get_solver],
    "adaptation": ["chapter", None],
    "config": [None, {"k": 1.0}],
    "estimate": [None, "jaco2"],
    "speed_limits": [None, (np.zeros(6), np.ones(6))],
    "joint_limits": ["none", Limits(np.ones(6), np.zeros(6)), Limits(np.zeros(5), np.ones(5))],
}


@pytest.mark.parametrize(
    "attribute, value",
    [(name, value) for name, values in WRONG_ATTRIBUTES.items() for value in values],
)
def test_an_assigned_attribute_of_the_wrong_kind_is_named(attribute: str, value: Any) -> None:
    _, python, compiled, inputs = _armed()
    before = getattr(compiled, attribute)
    with pytest.raises(InvalidInputError, match=attribute):
        setattr(compiled, attribute, value)
    assert getattr(compiled, attribute) is before
    _close(compiled.step(*inputs).u, python.step(*inputs).u, "u", relative=True)


def test_assigned_limits_are_seen_by_both_paths_and_kept_read_only() -> None:
    _, python, compiled, inputs = _armed("panda-limits-exact")
    tight = Limits(-0.01 * np.ones(7), 0.01 * np.ones(7))
    for controller in (python, compiled):
        controller.speed_limits = tight
    assert not compiled.speed_limits.lower.flags.writeable
    with pytest.raises(ValueError):
        compiled.speed_limits.upper[0] = 1.0
    for _ in range(3):
        mine, reference = compiled.step(*inputs), python.step(*inputs)
        _close(mine.qp.ub, reference.qp.ub, "ub")
        _close(mine.u, reference.u, "u", relative=True)
        assert np.all(np.abs(mine.u) <= 0.01 + 1e-12)
