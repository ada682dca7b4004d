"""Every built-in adaptation law inside the compiled period (rr_toolkit.loop.compiled_step).

The closed loops of tests/loop/test_compiled_step.py (its helpers, the same 1e-12 on â and the
estimate every period) with each law and settings that bite: a dead zone that holds â on some
periods, a projection box that clips, σ > 0, ``feasible-only`` on the ``exact`` solver and on
the baselines (whose compiled status decides whether the QP was solved).  Each asserts that
the compiled call ran the periods (so a law that silently fell back to the Python path fails),
and that the estimate's Pinocchio placements change exactly on the periods the law updated â
and then carry â (written by the compiled period itself, ``period_stored``).  A user's subclass
with its own ``update`` runs on the Python path, and is still right.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest
from test_compiled_step import PERIODS, _pair, closed_loop

from rr_toolkit import load_robot
from rr_toolkit.loop._step_layout import ADAPT, LAW_CODES
from rr_toolkit.loop.adaptation import (
    ChapterLaw,
    DeadZoneLaw,
    ProjectionLaw,
    SigmaLaw,
    make_adaptation,
)
from rr_toolkit.loop.controller import Controller

#: Case -> (robot, solver, solver settings, law, law settings, least compiled periods).  The
#: exact solver's far start hands ~20 % of the periods to the Python path (infeasible QPs),
#: the baselines ~50 % on jaco2 (a clipped answer: its status rests on round-off).
CASES: dict[str, tuple[str, str, dict[str, Any], str, dict[str, Any], int]] = {
    "chapter": ("panda", "exact", {}, "chapter", {}, 300),
    "off": ("panda", "exact", {}, "off", {}, 300),
    "feasible-only": ("panda", "exact", {}, "feasible-only", {}, 300),
    "feasible-only-jmpi": ("jaco2", "jmpi", {}, "feasible-only", {}, 160),
    # damped DLS is never optimal: feasible-only holds â on every period, as the Python path
    "feasible-only-dls": ("panda", "dls", {}, "feasible-only", {}, 250),
    "dead-zone": ("panda", "exact", {}, "dead-zone", {"threshold_m": 0.02}, 300),
    "dead-zone-dls": ("panda", "dls", {"damping": 0.0}, "dead-zone", {"threshold_m": 0.02}, 250),
    "sigma": ("panda", "exact", {}, "sigma", {"sigma": 5.0}, 300),
    "sigma-centre": ("jaco2", "jmpi", {}, "sigma", {"sigma": 2.0, "center_m": "a0 + 0.01"}, 160),
    "projection": ("panda", "exact", {}, "projection", {"radius_m": 1e-3}, 300),
    "projection-bounds": (
        "panda",
        "dls",
        {"damping": 0.0},
        "projection",
        {"lower_m": -1.0, "upper_m": 0.1},
        250,
    ),
}


def _placements_of(model: Any) -> np.ndarray:
    """Every joint and frame translation of a KinematicModel's Pinocchio model (where â is
    written), read from Pinocchio."""
    pinocchio = model.pinocchio()[0]
    joints = [p.translation for p in pinocchio.jointPlacements]
    return np.concatenate(joints + [f.placement.translation for f in pinocchio.frames])


def _placements(controller: Controller) -> np.ndarray:
    return _placements_of(controller.estimate)


def _counting_writes(controller: Controller) -> list[bool]:
    """Per compiled period: did it write â into the estimate's placements (they changed)."""
    fast = controller.compiled_step
    assert fast is not None
    writes: list[bool] = []
    advance = fast.advance

    def watched(*args: Any) -> Any:
        before = _placements(controller)
        done = advance(*args)
        if done is not None:
            writes.append(not np.array_equal(before, _placements(controller)))
            # the placements carry â itself, as the Python store would write it
            twin = copy.deepcopy(controller.estimate)
            twin._store_parameters(controller.a_hat.copy())
            np.testing.assert_array_equal(_placements(controller), _placements_of(twin))
            np.testing.assert_array_equal(controller.estimate.parameters, controller.a_hat)
        return done

    fast.advance = watched  # type: ignore[method-assign,assignment]
    return writes


@pytest.mark.parametrize("case", CASES)
def test_every_law_runs_compiled_and_equals_the_python_path(case: str) -> None:
    """Every period: the same â and estimate (1e-12) as engine="python"; most periods compiled."""
    robot_name, solver, options, law, settings, least = CASES[case]
    if settings.get("center_m") == "a0 + 0.01":  # a centre away from â(0)
        centre = load_robot(robot_name).nominal_parameters + 0.01
        settings = {**settings, "center_m": centre.tolist()}
    config = {"task": "position", "adaptation": law, "adaptation_settings": settings}
    robot, python, compiled = _pair(robot_name, config, solver, options)
    a0 = python.a_hat.copy()
    writes = _counting_writes(compiled)
    held: list[bool] = []  # per compiled period: â unchanged by it
    fast = compiled.compiled_step
    assert fast is not None
    advance = fast.advance

    def watched(*args: Any) -> Any:
        before = compiled.a_hat.copy()
        done = advance(*args)
        if done is not None:
            held.append(bool(np.array_equal(before, compiled.a_hat)))
        return done

    fast.advance = watched  # type: ignore[method-assign,assignment]
    ran = closed_loop(robot, python, compiled, PERIODS)
    assert sum(ran) == fast.periods == len(writes) >= least, (sum(ran), fast.periods)
    updated = [not h for h in held]
    if law == "dead-zone" or case == "feasible-only-dls":
        assert writes == updated  # the estimate is written exactly when the law updated â
    elif law == "off":
        assert not any(writes)
    else:
        assert all(writes)
    if law == "dead-zone":
        assert 0 < sum(held) < len(held)  # the dead zone held â on some periods, not all
    if case == "feasible-only-dls":
        assert all(held) and np.array_equal(python.a_hat, a0)
    if law == "projection":
        box = python.adaptation
        assert isinstance(box, ProjectionLaw)
        on_bound = np.isclose(python.a_hat, box.lower) | np.isclose(python.a_hat, box.upper)
        assert on_bound.any()  # the box clipped
        assert np.all((box.lower <= compiled.a_hat) & (compiled.a_hat <= box.upper))
    if law in ("chapter", "sigma", "projection"):
        assert not any(held)


def test_sigma_leaks_toward_its_centre_in_the_compiled_period() -> None:
    """σ > 0 differs from ``chapter`` (the leakage runs), σ = 0 is ``chapter`` exactly."""
    ends = {}
    for sigma in (0.0, 5.0):
        config = {
            "task": "position",
            "adaptation": "sigma",
            "adaptation_settings": {"sigma": sigma},
        }
        robot, python, compiled = _pair("panda", config)
        closed_loop(robot, python, compiled, 100)
        ends[sigma] = compiled.a_hat.copy()
    config = {"task": "position", "adaptation": "chapter"}
    robot, python, compiled = _pair("panda", config)
    closed_loop(robot, python, compiled, 100)
    np.testing.assert_allclose(ends[0.0], compiled.a_hat, rtol=0, atol=1e-12)
    assert np.max(np.abs(ends[5.0] - compiled.a_hat)) > 1e-6


class _HalvedChapter(ChapterLaw):
    """A user's law: (2.9) at half the gain, its own ``update``."""

    name = "halved"

    def update(
        self, a_hat: np.ndarray, yte: np.ndarray, e: np.ndarray, dt_s: float, solved: bool
    ) -> bool:
        a_hat -= 0.5 * dt_s * self.gamma * yte
        return True


class _KeptDeadZone(DeadZoneLaw):
    """A user's subclass that keeps the built-in ``update``."""

    name = "kept"


def test_a_subclass_with_its_own_update_runs_on_the_python_path() -> None:
    """Its own update: every period on the Python path, and the two engines agree."""
    robot, python, compiled = _pair("panda", {"task": "position"})
    for controller in (python, compiled):
        controller.adaptation = _HalvedChapter(controller.gamma, controller.a_hat)
    a0 = python.a_hat.copy()
    ran = closed_loop(robot, python, compiled, 100)
    fast = compiled.compiled_step
    assert fast is not None
    assert not any(ran) and fast.periods == 0
    assert np.max(np.abs(compiled.a_hat - a0)) > 1e-6  # its update ran


def test_the_compiled_form_of_each_law() -> None:
    """Rule and numbers as the layout reads them; kept until reset; None for its own update."""
    gamma, a0 = np.array([0.5, 0.25]), np.array([0.1, 0.2])
    dt = 1e-3
    rule, numbers = make_adaptation("dead-zone", gamma, a0, {"threshold_m": 0.02}).compiled_form(
        dt
    ) or ("", None)
    assert rule == "dead-zone"
    np.testing.assert_array_equal(numbers, [dt * 0.5, dt * 0.25, 0.02])
    sigma = make_adaptation("sigma", gamma, a0, {"sigma": 2.0})
    form = sigma.compiled_form(dt)
    assert form is not None and form[0] == "sigma" and form is sigma.compiled_form(dt)
    np.testing.assert_array_equal(form[1][2:4], np.exp(-dt * gamma * 2.0))
    np.testing.assert_array_equal(form[1][4:], a0)
    assert isinstance(sigma, SigmaLaw)
    sigma.reset(a0 + 1.0)
    moved = sigma.compiled_form(dt)
    assert moved is not None and moved is not form
    np.testing.assert_array_equal(moved[1][4:], a0 + 1.0)
    box = make_adaptation("projection", gamma, a0, {"radius_m": 0.1}).compiled_form(dt)
    assert box is not None and box[0] == "projection"
    np.testing.assert_allclose(box[1][2:], np.r_[a0 - 0.1, a0 + 0.1])
    for name in ("chapter", "feasible-only"):
        form = make_adaptation(name, gamma, a0).compiled_form(dt)
        assert form is not None and form[0] == name and form[1].size == 2
    off = make_adaptation("off", gamma, a0).compiled_form(dt)
    assert off is not None and off[0] == "off" and off[1].size == 0
    assert _HalvedChapter(gamma, a0).compiled_form(dt) is None
    kept = _KeptDeadZone(gamma, a0).compiled_form(dt)
    assert kept is not None and kept[0] == "dead-zone"


def test_feasible_only_runs_compiled_only_where_the_kernel_knows_solved() -> None:
    """Another kind's kernel (``_adapt``: solved assumed) hands feasible-only to Python."""
    config = {"task": "position", "adaptation": "feasible-only"}
    _, _, compiled = _pair("panda", config)
    fast = compiled.compiled_step
    assert fast is not None and fast.kind == "exact"
    fast.kind = "another"
    assert not fast._adaptation()
    fast.kind = "exact"
    assert fast._adaptation() and fast._settings[ADAPT] == LAW_CODES["feasible-only"]
