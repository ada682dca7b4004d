"""The simulator samples the desired path before its loop: the samples are the calls' values."""

from __future__ import annotations

import numpy as np
import pytest

from rr_toolkit.loop.trajectories import (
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
    from rr_toolkit.core.errors import InvalidInputError

    def path(t: float) -> tuple[np.ndarray, np.ndarray]:
        if t > 0.5:
            raise ValueError("no path after 0.5 s")
        return np.array([0.3, 0.3, 0.3]), np.zeros(3)

    with pytest.raises(InvalidInputError, match=r"path failed at t = 0\.501 s: ValueError"):
        sample_path(FunctionTrajectory(path), TIMES)


class _Returns:
    """A plain trajectory object (no checks of its own) returning ``value`` at t > 0.1 s."""

    def __init__(self, value: object) -> None:
        self.value = value

    def __call__(self, t: float) -> object:
        return self.value if t > 0.1 else (np.zeros(3), np.zeros(3))


class _Samples:
    """A trajectory whose vectorised ``sample`` gives ``shape``-shaped arrays, NaN at row 5."""

    def __init__(self, shape: tuple[int, ...]) -> None:
        self.shape = shape

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(3), np.zeros(3)

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.zeros(self.shape)
        if x.shape == (t.size, 3):
            x[5, 1] = np.nan
        return x, np.zeros((t.size, 3))


@pytest.mark.parametrize(
    ("trajectory", "message"),
    [
        (_Returns((np.zeros(2), np.zeros(3))), r"x_d at t = 0\.101 s must have 3 entries"),
        (_Returns((np.zeros(3), np.zeros((3, 1)))), r"xd_dot at t = 0\.101 s must have 3"),
        (_Returns(np.zeros(3)), r"returns \(x_d, xd_dot\); at t = 0\.101 s it returned"),
        (_Samples((10, 3)), r"sample\(\) must give x_d of shape \(2300, 3\)"),
        (_Samples((2300, 3)), r"x_d is not finite at t = 0\.005 s"),
    ],
    ids=["short-x", "matrix-v", "not-a-pair", "sample-shape", "sample-nan"],
)
def test_a_bad_path_is_one_clear_error_before_the_run(trajectory: object, message: str) -> None:
    from rr_toolkit.core.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=message):
        sample_path(trajectory, TIMES)  # type: ignore[arg-type]
