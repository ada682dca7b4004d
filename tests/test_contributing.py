"""docs/contributing.md in practice: one robot, one solver, one trajectory, one plant, one
adaptation law and one study added from inside the test suite (one file plus one registration
each), then used together."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from distributions import write_distribution
from rr_toolkit.studies import STUDIES, STUDY_ENTRY_POINT_GROUP
from study_runs import docs_study

from rr_toolkit import PLANTS, Scenario, available_solvers, robot_names, run_scenario
from rr_toolkit.loop import setting_kinds
from rr_toolkit.loop.adaptation import ADAPTATION_ENTRY_POINT_GROUP, adaptation_names
from rr_toolkit.loop.plant import PLANT_ENTRY_POINT_GROUP
from rr_toolkit.loop.trajectories import TRAJECTORY_KINDS, Key, number, register_trajectory
from rr_toolkit.qp.registry import ENTRY_POINT_GROUP

# The robot's and the solver's fixtures live beside their own tests (found when run alone too).
sys.path[:0] = [str(Path(__file__).parent / layer) for layer in ("solvers", "model")]
from test_plugins import DEMO  # noqa: E402
from test_robot_registry import install_two_link  # noqa: E402

#: docs/contributing.md's plant: θ̇ follows u through a first-order lag of ``tau_s``.
LAGGED_PLANT = """
    import numpy as np

    from rr_toolkit import PlantStatistics


    class LaggedPlant:
        name = "lagged"
        dynamics = True  # θ̇ is not u: the simulator logs ‖θ̇ − u‖

        def __init__(self, robot, *, tau_s=0.01, estimate=None):
            self.robot, self.tau_s = robot, tau_s
            self.reset(robot.default_theta)

        def reset(self, theta0):
            self.theta = np.array(theta0, dtype=float)
            self.velocity = np.zeros(self.robot.n)
            self.periods = 0

        def check_run(self, dt_s, cycles):
            pass

        def set_estimate(self, params):
            pass

        def step(self, u, dt_s):
            self.velocity = self.velocity + (u - self.velocity) * min(dt_s / self.tau_s, 1.0)
            self.theta = self.theta + self.velocity * dt_s
            self.periods += 1
            return self.theta.copy()

        def statistics(self):
            zeros = (0.0,) * self.robot.n
            return PlantStatistics(self.periods, self.periods, 0.0, 0.0, zeros, zeros)
"""

#: docs/contributing.md's adaptation law: (2.9) at half the gain.
HALF_GAIN_LAW = """
    from rr_toolkit.loop.adaptation import AdaptationLaw


    class HalfGainLaw(AdaptationLaw):
        \"\"\"(2.9) at half the gain: a <- a - dt Gamma Y^T e / 2.\"\"\"

        name = "half-gain"

        def update(self, a_hat, yte, e, dt_s, solved):
            a_hat -= 0.5 * dt_s * self.gamma * yte
            return True
"""


@pytest.fixture
def plugins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """A robot and a solver as installed distributions, a trajectory kind registered."""
    install_two_link(tmp_path)
    write_distribution(
        tmp_path, "rr_plugin_kkt", DEMO, ENTRY_POINT_GROUP, "kkt = rr_plugin_kkt:DemoSolver"
    )
    write_distribution(
        tmp_path,
        "rr_plugin_plant",
        LAGGED_PLANT,
        PLANT_ENTRY_POINT_GROUP,
        "lagged = rr_plugin_plant:LaggedPlant",
    )
    write_distribution(
        tmp_path,
        "rr_plugin_law",
        HALF_GAIN_LAW,
        ADAPTATION_ENTRY_POINT_GROUP,
        "half-gain = rr_plugin_law:HalfGainLaw",
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    setting_kinds._adaptation_names.cache_clear()  # the scenario check's list of laws

    @register_trajectory
    class Hover:
        """Hold a point in the plane z = 0, at a distance ``reach_m`` along x."""

        KIND: ClassVar[str] = "hover"
        KEYS: ClassVar[dict[str, Key]] = {"reach_m": Key(number, "distance along x [m]")}

        def __init__(self, reach_m: float) -> None:
            self.point = np.array([reach_m, 0.1, 0.0])

        @classmethod
        def from_keys(cls, reach_m: float) -> Hover:
            return cls(reach_m)

        def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
            return self.point, np.zeros(3)

    yield
    TRAJECTORY_KINDS.pop("hover")
    setting_kinds._adaptation_names.cache_clear()


def _hover_run(**settings: Any) -> tuple[Any, dict[str, Any]]:
    """The new robot holding the new trajectory with the new solver, for 1 s (1000 cycles)."""
    scenario = Scenario(
        name="contrib",
        robot="twolink",
        trajectory={"kind": "hover", "reach_m": 0.4},
        duration_s=1.0,
        speed_limit_rad_s=1.5,
        k=4.0,
        **settings,
    )
    log, summary = run_scenario(scenario, "kkt")
    assert summary["cycles"] == 1000 and not summary["diverged"]
    assert np.linalg.norm(log.e[-1]) < 0.05 * np.linalg.norm(log.e[0])  # exp(-k t) ≈ 0.018
    return log, summary


def test_a_new_robot_solver_and_trajectory_run_a_closed_loop_together(plugins: None) -> None:
    assert "twolink" in robot_names() and "kkt" in available_solvers()
    _hover_run()


def test_a_new_plant_and_adaptation_law_run_a_closed_loop_together(plugins: None) -> None:
    """One file and one entry point each: listed, then driven by the simulator like a built-in."""
    assert "lagged" in PLANTS and "half-gain" in adaptation_names()
    log, _ = _hover_run(plant="lagged", adaptation="half-gain")
    assert log.meta["plant"] == "lagged" and log.velocity_error[:10].max() > 0.0
    assert not np.array_equal(log.a_hat[-1], log.a_hat[0])  # the law moved the estimate


def test_a_new_study_runs_on_the_shared_runner(
    plugins: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The study of docs/studies.md, run with the new solver: one file, the shared flags, and
    one entry point (here naming the module the page's code became)."""
    docs_study(monkeypatch)
    write_distribution(
        tmp_path, "rr_plugin_study", "", STUDY_ENTRY_POINT_GROUP, "damping = damping"
    )
    module = STUDIES.get("damping")
    out = tmp_path / "study"
    assert module.main(["--quick", "--no-progress", "--out", str(out)]) == 0
    assert (out / "damping.csv").read_text().startswith("run_key,")
    args: Any = module.build_parser().parse_args(["--out", str(out), "--resume"])
    assert args.resume


def test_every_study_file_is_registered() -> None:
    """Each study module in studies/ (public, with ``main``) is an entry point of the group."""
    folder = Path(__file__).parents[1] / "studies"
    files = {
        path.stem
        for path in folder.glob("[a-z]*.py")
        if "\nmain = " in path.read_text(encoding="utf-8")
    }
    assert files == set(STUDIES.names())
