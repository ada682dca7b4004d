"""docs/contributing.md in practice: one robot, one solver, one trajectory and one study added
from inside the test suite (one file plus one registration each), then used together."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from distributions import write_distribution
from study_runs import docs_study
from test_plugins import DEMO
from test_robot_registry import install_two_link

from rr_toolkit import Scenario, available_solvers, robot_names, run_scenario
from rr_toolkit.loop.trajectories import TRAJECTORY_KINDS, Key, number, register_trajectory
from rr_toolkit.qp.solver import ENTRY_POINT_GROUP


@pytest.fixture
def plugins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """A robot and a solver as installed distributions, a trajectory kind registered."""
    install_two_link(tmp_path)
    write_distribution(
        tmp_path, "rr_plugin_kkt", DEMO, ENTRY_POINT_GROUP, "kkt = rr_plugin_kkt:DemoSolver"
    )
    monkeypatch.syspath_prepend(str(tmp_path))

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


def test_a_new_robot_solver_and_trajectory_run_a_closed_loop_together(plugins: None) -> None:
    assert "twolink" in robot_names() and "kkt" in available_solvers()
    scenario = Scenario(
        name="contrib",
        robot="twolink",
        trajectory={"kind": "hover", "reach_m": 0.4},
        duration_s=1.0,
        speed_limit_rad_s=1.5,
        k=4.0,
    )
    log, summary = run_scenario(scenario, "kkt")
    assert summary["cycles"] == 1000 and not summary["diverged"]
    assert np.linalg.norm(log.e[-1]) < 0.05 * np.linalg.norm(log.e[0])  # exp(-k t) ≈ 0.018


def test_a_new_study_runs_on_the_shared_runner(
    plugins: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The study of docs/studies.md, run with the new solver: one file, the shared flags."""
    module = docs_study(monkeypatch)
    out = tmp_path / "study"
    assert module.main(["--quick", "--no-progress", "--out", str(out)]) == 0
    assert (out / "damping.csv").read_text().startswith("run_key,")
    args: Any = module.build_parser().parse_args(["--out", str(out), "--resume"])
    assert args.resume
