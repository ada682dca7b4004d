"""Kind 5 of the hostile cases: solvers that misbehave during a closed-loop run.

Rule: an exception or a malformed result becomes status ``error`` and the fallback, counted
(with the first message kept); an answer outside Ω is clipped onto Ω and counted (or, with
``outside_omega="fallback"``, replaced by the fallback) and never reaches the plant as it is;
an OPTIMAL claim that fails the QP's checks is status ``error``; the JMPI/DLS baselines apply
their own answer every cycle unless ``fallback_for_baselines`` is set.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from rr_toolkit import load_robot
from rr_toolkit.loop.controller import Controller, ControllerConfig
from rr_toolkit.loop.simulator import SimulationConfig, simulate
from rr_toolkit.loop.trajectories import FixedPoint
from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.registry import get_solver
from rr_toolkit.qp.result import SolveResult, Status

CYCLES = 40


class Raises:
    """Not a BaseSolver: a duck-typed object whose solve raises."""

    name = "raises"
    continuous = False

    def solve(self, qp: VelocityQP, warm_start: Any = None) -> Any:
        raise RuntimeError("the plugin's backend crashed")

    def reset(self) -> None:
        """Nothing to forget."""


class ReturnsNone(Raises):
    name = "none"

    def solve(self, qp: VelocityQP, warm_start: Any = None) -> Any:
        return None


class WrongLength(Raises):
    name = "short"

    def solve(self, qp: VelocityQP, warm_start: Any = None) -> Any:
        return SolveResult(np.zeros(qp.n - 1), None, Status.OPTIMAL)


class NaNOptimal(Raises):
    name = "nan"

    def solve(self, qp: VelocityQP, warm_start: Any = None) -> Any:
        return SolveResult(np.full(qp.n, np.nan), None, Status.OPTIMAL)


class OutsideOmega(Raises):
    """Claims OPTIMAL for 3 × the upper bound (no BaseSolver check in between)."""

    name = "outside"

    def solve(self, qp: VelocityQP, warm_start: Any = None) -> Any:
        return SolveResult(3.0 * qp.ub, None, Status.OPTIMAL)


class CheckedOutside(BaseSolver):
    """A BaseSolver that claims OPTIMAL for an answer outside Ω: its own check catches it."""

    name = "checked-outside"

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        self._backend_s = 1e-9
        return SolveResult(3.0 * qp.ub, None, Status.OPTIMAL)


def _run(solver: Any, **config: Any) -> tuple[Controller, Any]:
    robot = load_robot("jaco2")
    controller = Controller(robot, solver, ControllerConfig(**config))
    log = simulate(
        controller,
        FixedPoint(np.array([0.3, 0.4, 0.4])),
        robot.default_theta,
        SimulationConfig(duration_s=CYCLES * 1e-3),
    )
    return controller, log


@pytest.mark.parametrize(
    ("solver", "message"),
    [
        (Raises(), "the plugin's backend crashed"),
        (ReturnsNone(), "not a SolveResult"),
        (WrongLength(), "shape"),
    ],
    ids=["raises", "returns-none", "wrong-length"],
)
def test_a_crashing_or_malformed_solver_falls_back_every_cycle(solver: Any, message: str) -> None:
    controller, log = _run(solver)
    assert log.cycles == CYCLES  # the run is not lost
    assert controller.solver_error_count == CYCLES
    assert message in controller.first_solver_error
    assert log.fallback.all()
    assert np.all(log.status == list(Status).index(Status.ERROR))
    assert np.isfinite(log.u).all() and log.box_violation.max() <= 1e-12


def test_a_nan_answer_marked_optimal_falls_back() -> None:
    controller, log = _run(NaNOptimal())
    assert controller.fallback_count == CYCLES and controller.solver_error_count == 0
    assert np.isfinite(log.u).all()


def test_an_answer_outside_omega_is_clipped_and_counted() -> None:
    controller, log = _run(OutsideOmega())
    assert controller.clipped_count == CYCLES
    assert controller.fallback_count == 0
    assert np.all(np.abs(log.u) <= 2.0)  # the plant received u inside Ω
    np.testing.assert_allclose(log.box_violation, 4.0)  # what the solver returned: 6 vs 2 rad/s


def test_an_answer_outside_omega_can_be_sent_to_the_fallback_instead() -> None:
    controller, log = _run(OutsideOmega(), outside_omega="fallback")
    assert controller.clipped_count == 0
    assert controller.fallback_count == CYCLES
    assert log.box_violation.max() <= 1e-12


def test_an_optimal_claim_failing_the_qp_checks_is_an_error() -> None:
    controller, log = _run(CheckedOutside())
    assert controller.fallback_count == CYCLES
    result = CheckedOutside().solve(VelocityQP(np.eye(3, 6), [0.1, 0, 0], -np.ones(6), np.ones(6)))
    assert result.status is Status.ERROR
    assert "acceptance tolerance" in result.extras["check_failed"]


@pytest.mark.parametrize("name", ["jmpi", "dls"])
def test_baselines_apply_their_own_answer_unless_told_otherwise(name: str) -> None:
    """At the chapter's θ(0) the QP is infeasible for ≈ 0.3 s: JMPI/DLS still answer."""
    own, own_log = _run(get_solver(name))
    infeasible = list(Status).index(Status.INFEASIBLE)
    assert own.fallback_count == 0
    assert np.sum(own_log.status == infeasible) > 0  # they said so, and applied their u
    behind, behind_log = _run(get_solver(name), fallback_for_baselines=True)
    assert behind.fallback_count == np.sum(behind_log.status == infeasible) > 0


def test_exact_hands_its_least_squares_point_to_the_fallback() -> None:
    """On an infeasible QP the fallback u is the exact solver's own least-squares point."""
    robot = load_robot("jaco2")
    exact = get_solver("exact")
    controller = Controller(robot, exact)
    x = robot.position(robot.default_theta)
    out = controller.step(robot.default_theta, x, np.array([0.3, 0.4, 0.4]), np.zeros(3))
    assert out.result.status is Status.INFEASIBLE and out.fallback_used
    np.testing.assert_array_equal(out.u, out.result.extras["least_squares_u"])
