"""No input layout makes numba compile a kernel again.

numba specialises a compiled kernel by its arguments' types, an array's memory layout and
writability among them: a strided view (a column of a matrix, ``q[::2]``), a read-only array
or an integer array that reached a kernel compiled for contiguous writable float64 vectors
would make numba compile it anew, seconds of stall on the first such call (11 s for
``Controller.step`` on this project's machine).  The rule
(:func:`rr_toolkit.core._validation.contiguous`): every check that lets a user's array through
to a kernel makes it a C-contiguous, aligned, writable float64 array first (``flags.carray``),
or sends it the uncompiled way.

Each case calls a public entry point once with ordinary arrays (loading its kernels), records
every kernel's compiled signatures, calls it with strided, read-only and integer arrays of the same
values and asserts that no kernel gained a signature and that the answers are the same (to
round-off where the odd array takes the Pinocchio path instead of the compiled chain).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
import pytest
from odd_arrays import readonly, strided
from tolerances import CHAIN_VS_PINOCCHIO

from rr_toolkit.loop.controller import Controller
from rr_toolkit.loop.scenarios import load_scenario
from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.registry import get_solver
from rr_toolkit.qp.result import SolveResult, Status

numba = pytest.importorskip("numba")


def _signatures() -> dict[str, tuple[Any, ...]]:
    """Every loaded rr_toolkit kernel's compiled signatures, by its module and name."""
    found: dict[str, tuple[Any, ...]] = {}
    for name, module in list(sys.modules.items()):
        if not name.startswith("rr_toolkit") or module is None:
            continue
        for attr, value in list(vars(module).items()):
            # a module's kernels, and those kept in a module's dict (core.compiled's cache)
            held = value.items() if type(value) is dict else [("", value)]
            for key, item in list(held):
                if isinstance(item, numba.core.dispatcher.Dispatcher):
                    found[f"{name}.{attr}{'[' + str(key) + ']' if key else ''}"] = tuple(
                        item.signatures
                    )
    return found


def _variants(values: np.ndarray) -> list[np.ndarray]:
    """Strided and read-only views of ``values``, an integer copy when they are whole numbers."""
    reversed_view = values[::-1].copy()[::-1]  # negative stride
    out = [strided(values), reversed_view, readonly(values)]
    if np.all(values == np.round(values)):
        out.append(values.astype(np.int64))
    return out


def _no_new_kernels(call: Callable[[], Any], *, again: Callable[[], Any]) -> tuple[Any, Any]:
    """``call()`` first (kernels loaded), then ``again()``: no kernel gained a signature."""
    first = call()
    before = _signatures()
    second = again()
    after = _signatures()
    grown = {k: set(after[k]) - set(before.get(k, ())) for k in after}
    grown = {k: v for k, v in grown.items() if v}
    assert not grown, f"kernels compiled again for new argument types: {grown}"
    return first, second


@pytest.fixture(scope="module")
def chapter() -> Any:
    return load_scenario("circle")


THETA = np.array([0.1, 0.5, 1.0, 0.3, -0.2, 0.4])
U = np.array([0.1, -0.2, 0.05, 0.3, 0.0, -0.1])


@pytest.mark.parametrize("method", ["position", "jacobian"])
def test_robot_kinematics_take_any_layout(chapter: Any, method: str) -> None:
    robot = chapter.build_robot()
    call = getattr(robot, method)
    for theta in _variants(THETA) + _variants(np.array([0.0, 1.0, 2.0, -1.0, 0.0, 1.0])):
        want = call(np.ascontiguousarray(theta, dtype=float))  # the compiled chain
        # a list takes the Pinocchio path (its kernels loaded on contiguous arrays), then
        _, got = _no_new_kernels(partial(call, theta.tolist()), again=partial(call, theta))
        np.testing.assert_allclose(got, want, rtol=0, atol=CHAIN_VS_PINOCCHIO)


def test_robot_regressor_takes_any_layout(chapter: Any) -> None:
    robot = chapter.build_robot()
    want = robot.regressor(THETA, U)
    for theta, u in zip(_variants(THETA), _variants(U), strict=True):
        _, got = _no_new_kernels(
            partial(robot.regressor, THETA.tolist(), U.tolist()),
            again=partial(robot.regressor, theta, u),
        )
        np.testing.assert_allclose(got, want, rtol=0, atol=CHAIN_VS_PINOCCHIO)


def _controller(chapter: Any) -> Controller:
    return Controller(chapter.build_robot(), get_solver("exact"), chapter.controller_config())


def test_estimate_parameters_take_any_layout(chapter: Any) -> None:
    controller = _controller(chapter)
    estimate, a = controller.estimate, controller.a_hat + 0.01
    estimate.set_parameters(a)
    want = estimate.position(THETA)
    estimate.set_parameters(a - 0.01)
    _no_new_kernels(
        partial(estimate.set_parameters, a), again=partial(estimate.set_parameters, strided(a))
    )
    np.testing.assert_array_equal(estimate.position(THETA), want)


def test_controller_step_takes_any_layout(chapter: Any) -> None:
    plain, odd = _controller(chapter), _controller(chapter)
    x = plain.robot.true_model.position(THETA)
    x_d, xd_dot = x + np.array([1e-3, -1e-3, 5e-4]), np.zeros(3)  # a feasible period
    for _ in range(3):  # plain's step loads the kernels; odd's gets strided views
        want, got = _no_new_kernels(
            lambda: plain.step(THETA, x, x_d, xd_dot),
            again=lambda: odd.step(strided(THETA), strided(x), strided(x_d), strided(xd_dot)),
        )
        np.testing.assert_array_equal(got.u, want.u)
        want, got = _no_new_kernels(
            lambda: plain.step(THETA, x, x_d, xd_dot),
            again=lambda: odd.step(readonly(THETA), readonly(x), readonly(x_d), xd_dot),
        )
        np.testing.assert_array_equal(got.u, want.u)
        np.testing.assert_array_equal(got.a_hat, want.a_hat)
    ran, reference = odd.compiled_step, plain.compiled_step
    assert ran is not None and reference is not None
    assert ran.periods == reference.periods > 0  # the compiled period took the views


def test_kinematic_plant_takes_any_layout(chapter: Any) -> None:
    from rr_toolkit.loop.plant import make_plant

    robot = chapter.build_robot()
    plain, odd = make_plant("kinematic", robot), make_plant("kinematic", robot)
    plain.reset(THETA)
    odd.reset(THETA)
    want, got = _no_new_kernels(
        lambda: plain.step(U, 1e-3), again=lambda: odd.step(strided(U), 1e-3)
    )
    np.testing.assert_array_equal(got, want)


class _StridedAnswer(BaseSolver):
    """A plugin-like solver whose u and λ are strided views (min-norm solve, box ignored)."""

    description = "test: answers as strided views"

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None = None) -> SolveResult:
        u, lam = _min_norm(qp)
        return SolveResult(strided(u), strided(lam), Status.OPTIMAL, iterations=1)


def _min_norm(qp: VelocityQP) -> tuple[np.ndarray, np.ndarray]:
    """u = J⁺b and a λ of length m (any will do): the strided solver's answer, contiguous."""
    u = np.linalg.pinv(qp.J) @ qp.b
    return u, np.linalg.solve(qp.J @ qp.J.T, -qp.J @ u)


def test_a_solver_answer_of_any_layout_is_checked_without_compiling(chapter: Any) -> None:
    robot = chapter.build_robot()
    J = robot.jacobian(THETA)
    qp = VelocityQP(J=J, b=np.array([0.01, -0.02, 0.005]), lb=-np.ones(6), ub=np.ones(6))
    solver = _StridedAnswer()
    exact = get_solver("exact")
    _, got = _no_new_kernels(partial(exact.solve, qp), again=partial(solver.solve, qp))
    assert got.status is Status.OPTIMAL, got.extras  # its answer check ran
    assert got.u.flags.c_contiguous and got.lam is not None and got.lam.flags.c_contiguous
    u, lam = _min_norm(qp)
    np.testing.assert_array_equal(got.u, u)
    np.testing.assert_array_equal(got.lam, lam)


def test_qp_residuals_take_any_layout(chapter: Any) -> None:
    J = chapter.build_robot().jacobian(THETA)
    qp = VelocityQP(J=J, b=np.array([0.01, -0.02, 0.005]), lb=-np.ones(6), ub=np.ones(6))
    for u in _variants(np.array([1.0, 0.0, -1.0, 2.0, 0.0, 1.0])):
        want, got = _no_new_kernels(
            partial(qp.residuals_and_scale, np.array(u, dtype=float)),
            again=partial(qp.residuals_and_scale, u),
        )
        assert got == want
        assert qp.residuals(u) == want[:2]
