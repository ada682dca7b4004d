"""The simulator samples the desired path before its loop: the samples are the calls' values."""

from __future__ import annotations

import numpy as np
import pytest

from rr_toolkit.trajectories import (
    Circle,
    FixedPoint,
    FunctionTrajectory,
    OrientationPath,
    PoseTrajectory,
    chapter_square,
    sample_path,
)

#: 2.3 s at 1 kHz: more than one corner of the square, a third of a circle's lap.
TIMES = np.arange(2300) * 1e-3


def _called(trajectory: object, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pairs = [trajectory(t) for t in times.tolist()]  # type: ignore[operator]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def _circle() -> Circle:
    return Circle(np.array([0.3, -0.1, 0.45]), 0.12, 0.8, 0.3)


@pytest.mark.parametrize(
    "trajectory",
    [
        _circle(),
        FixedPoint(np.array([0.3, 0.4, 0.4])),
        PoseTrajectory(_circle(), OrientationPath(np.eye(3))),
        chapter_square(),  # no sample(): one call per time
        FunctionTrajectory(lambda t: (np.array([t, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))),
    ],
    ids=["circle", "fixed", "pose", "square", "function"],
)
def test_samples_are_the_values_of_the_calls(trajectory: object) -> None:
    """Bit for bit: the vectorised kinds evaluate the same formulas in the same order."""
    x_d, xd_dot = sample_path(trajectory, TIMES)  # type: ignore[arg-type]
    expected_x, expected_v = _called(trajectory, TIMES)
    assert x_d.shape == xd_dot.shape == (TIMES.size, 3)
    np.testing.assert_array_equal(x_d, expected_x)
    np.testing.assert_array_equal(xd_dot, expected_v)
    assert np.ptp(x_d, axis=0).max() > 0 or isinstance(trajectory, FixedPoint)


def test_a_path_that_fails_later_is_one_clear_error_naming_the_time() -> None:
    """Sampled before the loop, a user path that raises at t = 0.5 s stops the run before it
    starts, as a bad input (not a traceback from the middle of the run)."""
    from rr_toolkit.errors import InvalidInputError

    def path(t: float) -> tuple[np.ndarray, np.ndarray]:
        if t > 0.5:
            raise ValueError("no path after 0.5 s")
        return np.array([0.3, 0.3, 0.3]), np.zeros(3)

    with pytest.raises(InvalidInputError, match=r"path failed at t = 0\.501 s: ValueError"):
        sample_path(FunctionTrajectory(path), TIMES)
