"""``Robot.regressor``'s compiled call checks its own inputs (issue 29.5's ≤ 1.5× raw).

The compiled regressor is strict (:func:`rr_toolkit.core.compiled.strict`): its dispatcher
takes only float64 C-contiguous writable vectors and refuses any other type, its kernel checks
the lengths.  The rule held here: whatever ``Robot.regressor`` is handed, the answer is the
checked Pinocchio path's — the same Y to the chain's tolerance, or the same named error — no
kernel gains a signature, and after a refused type the next calls take the checked path until
the back-off (16, 64, ... calls) lets the compiled call try again.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from odd_arrays import ODD, WRONG, signatures
from tolerances import CHAIN_VS_PINOCCHIO

from rr_toolkit.core.compiled import Refusals
from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.model.registry import load_robot

numba = pytest.importorskip("numba")


@pytest.fixture(scope="module")
def arm() -> Any:
    robot = load_robot("jaco2")
    robot.regressor(robot.default_theta, np.zeros(robot.n))  # the strict kernel made
    return robot


def _reference(arm: Any, theta: Any, u: Any) -> np.ndarray:
    """The checked Pinocchio path's Y (the one Robot.regressor falls back to)."""
    return arm._regressor(arm.check_theta(theta), arm.check_velocity(u))


def _signatures() -> int:
    from rr_toolkit.model import _chain_kernels

    return signatures(_chain_kernels, "regressor_checked")


@pytest.mark.parametrize("which", [0, 1])
@pytest.mark.parametrize("kind", ODD)
def test_an_odd_input_gets_the_checked_paths_answer(arm: Any, which: int, kind: str) -> None:
    inputs = [arm.default_theta + 0.3, np.linspace(-0.4, 0.5, arm.n)]
    if "whole numbers" in kind:
        inputs[which] = np.round(inputs[which])
    odd: list[Any] = list(inputs)
    odd[which] = ODD[kind](inputs[which])
    before = _signatures()
    got = arm.regressor(*odd)
    np.testing.assert_allclose(got, _reference(arm, *inputs), rtol=0, atol=CHAIN_VS_PINOCCHIO)
    assert _signatures() == before
    arm._fast._refusals = Refusals()  # the next case starts without a back-off


@pytest.mark.parametrize("which", [0, 1])
@pytest.mark.parametrize("kind", WRONG)
def test_a_wrong_input_gets_the_checked_paths_error(arm: Any, which: int, kind: str) -> None:
    inputs: list[Any] = [arm.default_theta + 0.3, np.linspace(-0.4, 0.5, arm.n)]
    bad = list(inputs)
    bad[which] = WRONG[kind](inputs[which])
    with pytest.raises(InvalidInputError) as checked:
        _reference(arm, *bad)
    with pytest.raises(InvalidInputError) as ours:
        arm.regressor(*bad)
    assert str(ours.value) == str(checked.value)
    arm._fast._refusals = Refusals()


def test_after_a_refused_type_the_checked_path_runs_for_a_while(arm: Any) -> None:
    theta, u = arm.default_theta + 0.1, np.linspace(-0.2, 0.3, arm.n)
    fast = arm._fast
    fast._refusals = Refusals()
    assert fast.regressor(theta, u) is not None  # the compiled call answers
    assert fast.regressor(theta.tolist(), u) is None  # refused: the caller's checked path
    skipped = 0
    while fast.regressor(theta, u) is None:  # ordinary inputs wait out the back-off
        skipped += 1
    assert skipped == 16
    fast.regressor(theta.tolist(), u)  # refused again: a longer wait
    skipped = 0
    while fast.regressor(theta, u) is None:
        skipped += 1
    assert skipped == 64
    np.testing.assert_allclose(
        arm.regressor(theta, u), _reference(arm, theta, u), rtol=0, atol=CHAIN_VS_PINOCCHIO
    )
