"""Strict types at every boundary (issue 23, item 5): the QP, the controller, the solver's result.

Rules held here, each with cases of our own:

* a :class:`VelocityQP` holds read-only copies of its arrays and takes real numbers only;
* a :class:`Controller` takes only a solver instance, and real vectors of the right length;
* a solver's result is a :class:`SolveResult` whose status is a :class:`Status` member and whose
  u is a real float vector of shape (n,); anything else — and ``SystemExit``, or a
  ``KeyboardInterrupt`` that is not the user's Ctrl-C, raised inside the solve — becomes status
  error with the reason: the answer is not applied, the fallback runs, the cycle is counted;
* a solver printing cannot write on stdout (the run's summary); a plugin's ``validate()``
  raising is one clear error.
"""

from __future__ import annotations

import os
import signal
import time
from typing import Any

import numpy as np
import pytest
from rr_toolkit.solvers.exact import ExactSolver

from rr_toolkit import load_robot
from rr_toolkit.core.errors import InvalidInputError, RRToolkitError
from rr_toolkit.loop.controller import Controller, ControllerConfig
from rr_toolkit.loop.simulator import SimulationConfig, simulate
from rr_toolkit.loop.trajectories import FixedPoint
from rr_toolkit.qp.contract import SOLVER_ERROR, BaseSolver, _SigintWatch
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.registry import get_solver
from rr_toolkit.qp.result import SolveResult, Status, malformed

CYCLES = 30
J = np.array(
    [
        [0.3, -0.2, 0.1, 0.0, 0.05, 0.0],
        [0.1, 0.4, -0.1, 0.2, 0.0, 0.05],
        [0.0, 0.1, 0.3, -0.1, 0.2, 0.1],
    ]
)


def _arrays() -> dict[str, np.ndarray]:
    return {"J": J.copy(), "b": np.array([0.1, 0.0, 0.05]), "lb": -np.ones(6), "ub": np.ones(6)}


# ---------------------------------------------------------------------------- 1. VelocityQP
@pytest.mark.parametrize("name", ["J", "b", "lb", "ub"])
def test_the_qp_keeps_its_own_copy(name: str) -> None:
    arrays = _arrays()
    qp = VelocityQP(**arrays)
    arrays[name].flat[0] = np.nan  # the caller changes its array after the QP was built
    assert np.isfinite(getattr(qp, name)).all()
    assert getattr(qp, name) is not arrays[name]


def test_the_weights_are_copied_too() -> None:
    W = np.diag([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    qp = VelocityQP(J, [0.1, 0.0, 0.05], -np.ones(6), np.ones(6), weights=W)
    W[0, 0] = -1.0
    assert qp.W is not None and qp.W[0, 0] == 1.0


@pytest.mark.parametrize("name", ["J", "b", "lb", "ub", "W"])
def test_the_qp_arrays_are_read_only(name: str) -> None:
    qp = VelocityQP(**_arrays(), weights=np.ones(6))
    with pytest.raises(ValueError, match="read-only"):
        getattr(qp, name)[...] = 1e9
    copied = qp.copy()
    with pytest.raises(ValueError, match="read-only"):
        getattr(copied, name)[...] = 1e9


def test_widening_omega_after_validation_is_impossible() -> None:
    qp = VelocityQP(**_arrays())
    with pytest.raises(ValueError):
        qp.ub[:] = 1e9
    assert qp.ub.max() == 1.0


@pytest.mark.parametrize("name", ["J", "b", "lb", "ub", "weights"])
@pytest.mark.parametrize(
    ("bad", "says"),
    [
        (lambda a: a.astype(complex), "complex"),
        (lambda a: a + 0j, "complex"),  # even with a zero imaginary part: not silently dropped
        (lambda a: a.astype(str), "strings"),
        (lambda a: a > 0, "booleans"),
        (lambda a: np.array([None] * a.size, dtype=object).reshape(a.shape), "objects"),
    ],
    ids=["complex", "zero-imaginary", "strings", "bools", "none"],
)
def test_only_real_numbers_make_a_qp(name: str, bad: Any, says: str) -> None:
    arrays: dict[str, Any] = _arrays()
    arrays["weights"] = np.ones(6)
    arrays[name] = bad(arrays[name])
    with pytest.raises(InvalidInputError, match=says) as caught:
        VelocityQP(**arrays)
    assert name in str(caught.value)


def test_a_list_of_number_strings_is_not_parsed() -> None:
    """NumPy would turn ["0.1", ...] into floats; a QP refuses it."""
    with pytest.raises(
        InvalidInputError,
        match=r"b \(one entry per row of J, m=3\) must be a vector of numbers.*strings",
    ):
        VelocityQP(J, ["0.1", "0", "0"], -np.ones(6), np.ones(6))


def test_integer_arrays_are_real_numbers() -> None:
    qp = VelocityQP(J, np.array([0, 0, 0]), -np.ones(6, dtype=int), np.ones(6, dtype=np.int32))
    assert qp.b.dtype == np.float64 and qp.ub.dtype == np.float64


# ---------------------------------------------------------------------------- 2. Controller
@pytest.fixture(scope="module")
def robot() -> Any:
    return load_robot("jaco2")


@pytest.mark.parametrize(
    ("solver", "says"),
    [
        (None, "got None"),
        ("exact", "got 'exact'"),
        (ExactSolver, "the class ExactSolver"),
        (object(), "lacks solve, reset"),
        (42, "lacks solve, reset"),
    ],
    ids=["none", "name", "class", "object", "number"],
)
def test_the_controller_takes_only_a_solver_instance(robot: Any, solver: Any, says: str) -> None:
    with pytest.raises(InvalidInputError, match=says) as caught:
        Controller(robot, solver)
    assert "get_solver" in str(caught.value)  # the valid choice, named


def test_the_controller_refuses_a_config_that_is_not_one(robot: Any) -> None:
    with pytest.raises(InvalidInputError, match="ControllerConfig"):
        Controller(robot, get_solver("exact"), {"k": 8.0})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("argument", "value", "says"),
    [
        ("theta", np.zeros(6) + 0j, "complex"),
        ("theta", [0.5, 0, 1.5, 0, 0, "0"], "strings"),
        ("x", None, "theta|x"),
        ("x_d", ["0.3", "0.4", "0.4"], "strings"),
        ("xd_dot", None, "Python objects"),
        ("xd_dot", np.zeros(3, dtype=complex), "complex"),
    ],
)
def test_step_inputs_are_real_vectors(robot: Any, argument: str, value: Any, says: str) -> None:
    controller = Controller(robot, get_solver("exact"))
    theta = robot.default_theta
    inputs: dict[str, Any] = {
        "theta": theta,
        "x": robot.position(theta),
        "x_d": np.array([0.3, 0.4, 0.4]),
        "xd_dot": np.zeros(3),
    }
    inputs[argument] = value
    with pytest.raises(InvalidInputError, match=says):
        controller.step(**inputs)
    assert controller.cycles == 0


@pytest.mark.parametrize(
    "orientation",
    [
        np.eye(3),
        (np.eye(3), np.eye(3)),
        (np.eye(3), np.eye(2), np.zeros(3)),
        (np.eye(3), np.eye(3), [0j, 0, 0]),
    ],
    ids=["not-a-tuple", "two-items", "wrong-shape", "complex-omega"],
)
def test_a_pose_step_checks_its_orientation(robot: Any, orientation: Any) -> None:
    controller = Controller(robot, get_solver("exact"), ControllerConfig(task="pose"))
    theta = robot.default_theta
    with pytest.raises(InvalidInputError, match="orientation|omega_d"):
        controller.step(
            theta, robot.position(theta), np.array([0.3, 0.4, 0.4]), np.zeros(3), orientation
        )


# ------------------------------------------------------------------------------ 3. results
def test_a_result_takes_only_a_status_member_and_a_real_float_u() -> None:
    with pytest.raises(InvalidInputError, match="Status member.*'optimal'"):
        SolveResult(np.zeros(3), None, "optimal")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="Status member.*got 1"):
        SolveResult(np.zeros(3), None, 1)  # type: ignore[arg-type]
    for u in (np.zeros(3, dtype=complex), None, ["0", "1", "2"], [0.0, 1.0, 2.0]):
        with pytest.raises(InvalidInputError, match="u must be a NumPy array of real floats"):
            SolveResult(u, None, Status.OPTIMAL)  # type: ignore[arg-type]
    assert SolveResult(np.zeros(3, dtype=np.float32), None, Status.OPTIMAL).u.dtype == np.float64


def test_malformed_names_what_is_wrong() -> None:
    good = SolveResult(np.zeros(6), np.zeros(3), Status.OPTIMAL)
    assert malformed(good, 6, 3) is None
    assert "shape (6,)" in str(malformed(good, 7, 3))
    bad_lam = SolveResult(np.zeros(6), np.zeros(2), Status.OPTIMAL)
    assert "lam has shape (2,)" in str(malformed(bad_lam, 6, 3))
    good.status = "optimal"  # type: ignore[assignment]
    assert "Status member" in str(malformed(good, 6, 3))
    assert "not a SolveResult" in str(malformed({"u": np.zeros(6)}, 6, 3))


class _Plugin(BaseSolver):
    """A plugin whose ``_solve`` misbehaves as ``how`` says (else: the exact optimum)."""

    name = "plugin"
    how = ""

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> Any:
        self._backend_s = 1e-9
        result = ExactSolver().solve(qp)
        how = self.how
        if how == "status-string":
            result.status = "optimal"  # == Status.OPTIMAL, but not a member
        elif how == "status-int":
            result.status = 1
        elif how == "u-complex":
            result.u = result.u + 0j
        elif how == "u-none":
            result.u = None
        elif how == "u-short":
            result.u = result.u[:-1]
        elif how == "u-strings":
            result.u = [str(v) for v in result.u]
        elif how == "system-exit":
            raise SystemExit(0)
        elif how == "keyboard-interrupt":
            raise KeyboardInterrupt
        elif how == "prints":
            print("plugin says hello")
        elif how == "returns-dict":
            return {"u": result.u}
        elif how == "builds-status-string":
            return SolveResult(result.u, result.lam, "optimal")  # type: ignore[arg-type]
        elif how == "builds-u-complex":
            return SolveResult(result.u + 0j, result.lam, Status.OPTIMAL)
        return result


def _plugin(how: str) -> _Plugin:
    return type(f"Plugin_{how}", (_Plugin,), {"how": how})()


def _run(solver: Any) -> tuple[Controller, Any]:
    robot = load_robot("jaco2")
    controller = Controller(robot, solver, ControllerConfig())
    theta0 = np.array([0.5, 0.5, 1.5, 0.3, 0.2, 0.1])  # Ĵ(θ, a⁰) well conditioned here
    target = robot.position(theta0) + np.array([0.005, 0.0, 0.0])
    log = simulate(
        controller,
        FixedPoint(target),  # 5 mm away: b₀ = k e is reachable within Ω, exact is OPTIMAL
        theta0,
        SimulationConfig(duration_s=CYCLES * 1e-3),
    )
    return controller, log


@pytest.fixture
def sigint_watch() -> Any:
    """Python's default SIGINT handler with the solvers' watch on it, whatever ran before."""
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    _SigintWatch.installed = False
    _SigintWatch.install()
    yield
    signal.signal(signal.SIGINT, previous)


MISBEHAVIOURS = {
    "status-string": "Status member",
    "status-int": "Status member",
    "u-complex": "complex",
    "u-none": "NoneType",
    "u-short": "shape (5,)",
    "u-strings": "list",
    "system-exit": "SystemExit(0)",
    "keyboard-interrupt": "KeyboardInterrupt raised inside solve() without Ctrl-C",
    "returns-dict": "not a SolveResult",
    "builds-status-string": "Status member",  # refused by SolveResult itself, inside _solve
    "builds-u-complex": "complex128",
}


@pytest.mark.usefixtures("sigint_watch")
@pytest.mark.parametrize("how", sorted(MISBEHAVIOURS))
def test_a_misbehaving_plugin_is_an_error_and_the_fallback(how: str) -> None:
    direct = _plugin(how).solve(VelocityQP(**_arrays()))
    assert direct.status is Status.ERROR
    assert MISBEHAVIOURS[how] in direct.extras[SOLVER_ERROR]
    assert direct.u.shape == (6,) and np.isnan(direct.u).all()  # nothing to apply
    controller, log = _run(_plugin(how))
    assert log.cycles == CYCLES  # the run is not ended
    assert controller.solver_error_count == CYCLES
    assert controller.fallback_count == CYCLES and log.fallback.all()
    assert MISBEHAVIOURS[how] in controller.first_solver_error
    assert np.isfinite(log.u).all() and log.box_violation.max() <= 1e-12


def test_the_same_plugin_behaving_is_applied() -> None:
    """The control of the cases above: the well-behaved plugin is never the fallback."""
    controller, log = _run(_plugin(""))
    assert controller.fallback_count == 0 and controller.solver_error_count == 0
    assert log.cycles == CYCLES


class _DuckStatusString:
    """Not a BaseSolver: returns the exact optimum with the status as the string "optimal"."""

    name = "duck"
    continuous = False

    def solve(self, qp: VelocityQP, warm_start: Any = None) -> Any:
        result = ExactSolver().solve(qp)
        result.status = "optimal"
        print("duck prints on stdout")
        return result

    def reset(self) -> None:
        """Nothing carried."""


def test_a_duck_typed_solver_is_checked_by_the_controller(
    capsys: pytest.CaptureFixture[str],
) -> None:
    controller, _ = _run(_DuckStatusString())
    assert controller.solver_error_count == CYCLES == controller.fallback_count
    assert "Status member" in controller.first_solver_error
    captured = capsys.readouterr()
    assert "duck prints" not in captured.out and "duck prints" in captured.err


def test_a_plugin_printing_never_reaches_stdout(capsys: pytest.CaptureFixture[str]) -> None:
    result = _plugin("prints").solve(VelocityQP(**_arrays()))
    assert result.status is Status.OPTIMAL  # printing is no error; it just goes to stderr
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "plugin says hello" in captured.err
    print("after the solve")  # stdout is stdout again
    assert capsys.readouterr().out == "after the solve\n"


@pytest.mark.usefixtures("sigint_watch")
def test_a_real_ctrl_c_inside_a_solve_still_stops_the_run() -> None:
    """SIGINT delivered while a plugin solves: the KeyboardInterrupt propagates (not an error)."""

    class Slow(BaseSolver):
        name = "slow"

        def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):  # the handler runs at the next bytecode boundary
                time.sleep(0.001)
            raise AssertionError("SIGINT was not delivered")

    solver = Slow()
    assert _SigintWatch.watching()
    with pytest.raises(KeyboardInterrupt):
        solver.solve(VelocityQP(**_arrays()))
    robot = load_robot("jaco2")
    controller = Controller(robot, Slow())
    theta = robot.default_theta
    with pytest.raises(KeyboardInterrupt):
        controller.step(theta, robot.position(theta), np.array([0.3, 0.4, 0.4]), np.zeros(3))


def test_a_plugin_validate_raising_is_one_clear_error() -> None:
    class Broken(BaseSolver):
        name = "broken"

        def validate(self) -> None:
            raise RuntimeError("my backend's config file is missing")

    class Exits(BaseSolver):
        name = "exits"

        def validate(self) -> None:
            raise SystemExit(3)

    with pytest.raises(
        RRToolkitError, match="'broken' could not be built.*RuntimeError.*config file"
    ):
        Broken()
    with pytest.raises(RRToolkitError, match="'exits' could not be built.*SystemExit"):
        Exits()


@pytest.mark.parametrize(
    ("gamma", "says"),
    [(0.5 + 1j, "complex"), ("0.5", "strings"), ([1.0, 2.0], "a number or 6 numbers")],
)
def test_the_adaptation_gain_is_real_and_sized(robot: Any, gamma: Any, says: str) -> None:
    with pytest.raises(InvalidInputError, match=says):
        Controller(robot, get_solver("exact"), ControllerConfig(gamma=gamma))
