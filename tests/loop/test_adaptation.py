"""Adaptation laws: each one's defining property, in isolation and in the loop."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

from rr_toolkit import InvalidInputError, UnknownNameError, load_robot
from rr_toolkit.loop import adaptation as adaptation_module
from rr_toolkit.loop.adaptation import (
    ADAPTATION_LAWS,
    AdaptationLaw,
    ProjectionLaw,
    adaptation_names,
    make_adaptation,
)
from rr_toolkit.loop.controller import Controller, ControllerConfig
from rr_toolkit.loop.simulator import SimulationConfig, SimulationLog, simulate
from rr_toolkit.loop.trajectories import FixedPoint
from rr_toolkit.qp.registry import get_solver

L = 6
DT = 1e-3
GAMMA = np.full(L, 0.5)
A0 = np.array([0.25, 0.2, 0.0, -0.2, -0.1, -0.2])
#: Relative tolerance of comparisons between two float64 evaluations of the same formula.
RTOL = 1e-12


def _law(name: str, **settings: object) -> AdaptationLaw:
    return make_adaptation(name, GAMMA, A0, settings)


def _inputs(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.normal(size=L), rng.normal(scale=0.01, size=3)


# ------------------------------------------------------------------------------ registry
def test_registry_has_every_law() -> None:
    assert adaptation_names() == [
        "chapter",
        "dead-zone",
        "feasible-only",
        "off",
        "projection",
        "sigma",
    ]
    for name in ADAPTATION_LAWS:
        cls = ADAPTATION_LAWS.get(name)
        assert cls.name == name and cls.__doc__


def test_unknown_law_and_setting_name_the_choices() -> None:
    with pytest.raises(UnknownNameError, match="valid adaptation laws are: chapter, dead-zone"):
        _law("chapters")
    with pytest.raises(UnknownNameError, match="threshold_m"):
        _law("dead-zone", treshold_m=1e-3)
    with pytest.raises(UnknownNameError, match=r"\(none\)"):
        _law("chapter", sigma=0.1)
    with pytest.raises(UnknownNameError, match="adaptation law"):
        ControllerConfig(adaptation="sigma-mod")


@pytest.mark.parametrize(
    ("name", "settings", "match"),
    [
        ("dead-zone", {"threshold_m": -1e-3}, "threshold_m.*>= 0"),
        ("dead-zone", {"threshold_m": "abc"}, "threshold_m"),
        ("sigma", {"sigma": float("nan")}, "sigma"),
        ("projection", {"radius_m": 0.0}, "radius_m must be > 0"),
        ("projection", {"radius_m": [0.1, 0.2]}, "radius_m"),
        ("projection", {"lower_m": 0.3, "upper_m": 0.1}, "lower_m must be < upper_m"),
    ],
)
def test_bad_settings_are_clear_errors(name: str, settings: dict, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        _law(name, **settings)


def test_settings_given_as_strings_are_parsed() -> None:
    """What ``--adaptation-setting KEY=VALUE`` hands over: text."""
    assert _law("dead-zone", threshold_m="2e-3").settings["threshold_m"] == 2e-3
    law = ProjectionLaw(GAMMA, A0, {"radius_m": "0.1,0.1,0.1,0.1,0.1,0.2"})
    np.testing.assert_allclose(law.upper - A0, np.array([0.1] * 5 + [0.2]), rtol=RTOL)


def test_adapt_false_is_off() -> None:
    assert ControllerConfig(adapt=False, adaptation="sigma").adaptation_law == "off"
    assert ControllerConfig().adaptation_law == "chapter"


# ------------------------------------------------------------------------ each law alone
def test_chapter_is_equation_2_9() -> None:
    yte, e = _inputs()
    a_hat = A0.copy()
    assert _law("chapter").update(a_hat, yte, e, DT, solved=False)
    np.testing.assert_allclose(a_hat, A0 - DT * GAMMA * yte, rtol=RTOL)


def test_feasible_only_skips_unsolved_cycles() -> None:
    yte, e = _inputs()
    law = _law("feasible-only")
    a_hat = A0.copy()
    assert not law.update(a_hat, yte, e, DT, solved=False)
    np.testing.assert_array_equal(a_hat, A0)
    assert law.update(a_hat, yte, e, DT, solved=True)
    np.testing.assert_allclose(a_hat, A0 - DT * GAMMA * yte, rtol=RTOL)


def test_dead_zone_skips_small_errors() -> None:
    yte, _ = _inputs()
    law = _law("dead-zone", threshold_m=1e-3)
    a_hat = A0.copy()
    small = np.array([5e-4, -5e-4, 5e-4])  # ‖e‖ = 0.87 mm
    assert not law.update(a_hat, yte, small, DT, solved=True)
    np.testing.assert_array_equal(a_hat, A0)
    assert law.update(a_hat, yte, 3 * small, DT, solved=True)  # 2.6 mm
    np.testing.assert_allclose(a_hat, A0 - DT * GAMMA * yte, rtol=RTOL)


def test_projection_never_leaves_its_box() -> None:
    rng = np.random.default_rng(1)
    law = _law("projection", radius_m=0.05)
    a_hat = A0.copy()
    clipped = 0
    for _ in range(2000):
        law.update(a_hat, rng.normal(scale=50.0, size=L), np.zeros(3), DT, solved=True)
        assert np.all(a_hat >= A0 - 0.05) and np.all(a_hat <= A0 + 0.05)
        clipped += int(np.any(np.isclose(np.abs(a_hat - A0), 0.05)))
    assert clipped > 100  # the walk did reach the bounds: the box was exercised
    bounds = _law("projection", lower_m=[0.0] * L, upper_m=[0.01] * L)
    a_hat = np.full(L, 0.005)
    bounds.update(a_hat, np.full(L, -1e3), np.zeros(3), DT, solved=True)
    np.testing.assert_array_equal(a_hat, np.full(L, 0.01))


def test_sigma_decays_toward_a0_when_e_is_zero() -> None:
    sigma = 2.0
    law = _law("sigma", sigma=sigma)
    start = A0 + np.array([0.1, -0.2, 0.05, 0.0, 0.3, -0.1])
    a_hat = start.copy()
    steps = 1500
    for _ in range(steps):
        law.update(a_hat, np.zeros(L), np.zeros(3), DT, solved=True)
    expected = A0 + np.exp(-GAMMA * sigma * steps * DT) * (start - A0)  # e^{-1.5}
    np.testing.assert_allclose(a_hat, expected, rtol=1e-9)  # 1500 products of exp() factors
    assert np.linalg.norm(a_hat - A0) < 0.25 * np.linalg.norm(start - A0)


def test_off_never_changes_a_hat() -> None:
    law = _law("off")
    assert not law.adapts
    a_hat = A0.copy()
    for seed in range(20):
        yte, e = _inputs(seed)
        assert not law.update(a_hat, yte, e, DT, solved=seed % 2 == 0)
    np.testing.assert_array_equal(a_hat, A0)


# ---------------------------------------------------------------------- in the closed loop
def _run(
    law: str, settings: dict | None = None, duration_s: float = 0.5, engine: str = "compiled"
) -> SimulationLog:
    robot = load_robot("jaco2")
    config = ControllerConfig(adaptation=law, adaptation_settings=settings or {})
    controller = Controller(robot, get_solver("exact"), config, engine=engine)
    return simulate(
        controller,
        FixedPoint(np.array([0.3, 0.4, 0.4])),
        robot.default_theta,
        SimulationConfig(duration_s=duration_s),
    )


def _a_hat_before(log: SimulationLog) -> np.ndarray:
    """â in force at each cycle (the log holds â after the cycle's update)."""
    a0 = load_robot("jaco2").nominal_parameters
    return np.vstack([a0, log.a_hat[:-1]])


@pytest.mark.parametrize("law", adaptation_names())
def test_every_law_closes_the_chapter_regulation(law: str) -> None:
    """0.5 s of the chapter's regulation (it claims convergence in about 0.5 s)."""
    log = _run(law)
    norm = log.error_norm()
    assert not log.diverged and log.cycles == 500
    assert norm[-1] < 0.05 * norm[0]  # 0.43 m to below 2 cm in 0.5 s, whatever the law
    moved = np.any(log.a_hat != log.a_hat[0])
    assert moved == (law != "off")


def test_the_compiled_chapter_update_equals_the_law_update_in_the_loop() -> None:
    """The controller runs (2.9) as one compiled pass over dJ when the law says it may
    (``euler_gain``); a law with the same update but no such gain takes the generic path
    (Yᵀe, then ``update``).  The same operations in the same order: bit for bit (both on the
    Python engine; the compiled one's Ĵ and Y come from the compiled chain, 1e-16 apart)."""

    class SameAsChapter(adaptation_module.ChapterLaw):
        def update(
            self, a_hat: np.ndarray, yte: np.ndarray, e: np.ndarray, dt_s: float, solved: bool
        ) -> bool:
            return super().update(a_hat, yte, e, dt_s, solved)

    law = _law("chapter")
    assert law.euler_gain(DT) is not None
    np.testing.assert_array_equal(law.euler_gain(DT), DT * GAMMA)
    for name in ("feasible-only", "dead-zone", "projection", "sigma", "off"):
        assert _law(name).euler_gain(DT) is None, name
    fused = _run("chapter", engine="python")
    robot = load_robot("jaco2")
    controller = Controller(robot, get_solver("exact"), ControllerConfig(), engine="python")
    controller.adaptation = SameAsChapter(controller.gamma, robot.nominal_parameters)
    assert controller.adaptation.euler_gain(DT) is None
    generic = simulate(
        controller,
        FixedPoint(np.array([0.3, 0.4, 0.4])),
        robot.default_theta,
        SimulationConfig(duration_s=0.5),
    )
    assert np.any(fused.a_hat != fused.a_hat[0])
    np.testing.assert_array_equal(fused.a_hat, generic.a_hat)
    np.testing.assert_array_equal(fused.theta, generic.theta)


def test_feasible_only_holds_a_hat_on_fallback_cycles_in_the_loop() -> None:
    log = _run("feasible-only")
    change = np.any(log.a_hat != _a_hat_before(log), axis=1)
    assert log.fallback.sum() > 100  # the start of the regulation is infeasible
    assert not change[log.fallback].any()
    assert change[~log.fallback].all()
    chapter = _run("chapter")
    assert np.any(chapter.a_hat != _a_hat_before(chapter), axis=1)[chapter.fallback].all()


def test_dead_zone_holds_a_hat_inside_the_zone_in_the_loop() -> None:
    threshold = 0.05  # [m]: the 0.5 s run crosses it
    log = _run("dead-zone", {"threshold_m": threshold})
    change = np.any(log.a_hat != _a_hat_before(log), axis=1)
    inside = log.error_norm() <= threshold
    assert inside.any() and (~inside).any()
    assert not change[inside].any()


def test_projection_stays_in_its_box_in_the_loop() -> None:
    radius = 0.01
    log = _run("projection", {"radius_m": radius})
    a0 = load_robot("jaco2").nominal_parameters
    assert np.all(log.a_hat >= a0 - radius) and np.all(log.a_hat <= a0 + radius)
    assert np.isclose(np.abs(log.a_hat - a0).max(), radius)  # the bound was reached


def test_reset_moves_the_projection_box() -> None:
    robot = load_robot("jaco2")
    config = ControllerConfig(adaptation="projection", adaptation_settings={"radius_m": 0.01})
    controller = Controller(robot, get_solver("exact"), config)
    controller.reset(robot.true_parameters)
    law = controller.adaptation
    assert isinstance(law, ProjectionLaw)
    np.testing.assert_allclose(law.upper, robot.true_parameters + 0.01, rtol=RTOL)


def test_center_setting_moves_the_sigma_target() -> None:
    center = A0 + 0.1
    law = make_adaptation("sigma", GAMMA, A0, {"sigma": 4.0, "center_m": center.tolist()})
    a_hat = A0.copy()  # â(0) = A0, but the leakage pulls toward ``center``
    for _ in range(3000):
        law.update(a_hat, np.zeros(L), np.zeros(3), DT, solved=True)
    np.testing.assert_allclose(a_hat, center + np.exp(-6.0) * (A0 - center), rtol=1e-9)
    with pytest.raises(InvalidInputError, match="6 entries"):
        make_adaptation("projection", GAMMA, A0, {"center_m": [0.0, 0.1]})


def test_module_names_exist_and_are_documented() -> None:
    for name in adaptation_module.__all__:
        obj = getattr(adaptation_module, name)
        if inspect.isclass(obj) or inspect.isfunction(obj):
            assert inspect.getdoc(obj), name
