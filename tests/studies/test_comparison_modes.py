"""solver_comparison's modes (cold, hot, warm), its ranking, and answers without multipliers.

A plugin (a tiny installed distribution on ``sys.path``, as in ``tests/solvers/test_plugins.py``)
returns the ``exact`` solver's answers with ``lam = None``: the comparison must judge it by
the primal residual and the distance to u* (success 1 at every tier, like ``exact``), with
its dual columns ``n/a``, not 0 % success.
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from distributions import write_distribution
from rr_toolkit.studies import _comparison_replay as replay
from rr_toolkit.studies import _comparison_report as report
from rr_toolkit.studies import solver_comparison as study

from rr_toolkit.qp.registry import available_solvers
from rr_toolkit.qp.result import SolveResult, Status

NO_LAM = '''
"""The exact solver's answers without the multiplier (a method that has none)."""
from rr_toolkit.solvers.exact import ExactSolver


class NoLambdaSolver(ExactSolver):
    """``exact``, then ``lam`` and ``z_box`` dropped."""

    description = "exact answers with lam=None (test plugin)"
    install = "pip install rr-plugin-nolam"

    def _solve(self, qp, warm_start=None):
        result = super()._solve(qp, warm_start)
        result.lam = None
        result.z_box = None
        return result
'''


@pytest.fixture(scope="module")
def plugin_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One --quick comparison of ``nolam`` and ``exact`` (the plugin on sys.path meanwhile)."""
    root = tmp_path_factory.mktemp("nolam")
    entry = "nolam = rr_plugin_nolam:NoLambdaSolver"
    write_distribution(root, "rr_plugin_nolam", NO_LAM, "rr_toolkit.solvers", entry)
    with pytest.MonkeyPatch.context() as patch:
        patch.syspath_prepend(str(root))
        out = root / "out"
        argv = ["--quick", "--no-progress", "--out", str(out), "--solvers", "nolam", "exact"]
        assert study.main(argv) == 0
    return out


def _rows(folder: Path) -> list[dict[str, str]]:
    with (folder / "solver_comparison.csv").open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_a_solver_without_multipliers_is_judged_by_primal_and_distance(plugin_run: Path) -> None:
    rows = {(r["solver"], r["mode"]): r for r in _rows(plugin_run)}
    assert set(rows) == {(s, m) for s in ("nolam", "exact") for m in ("cold", "hot", "warm")}
    for mode in ("cold", "hot", "warm"):
        mine, exact = rows[("nolam", mode)], rows[("exact", mode)]
        assert int(mine["problems"]) == int(exact["problems"]) > 0
        assert int(mine["no_multiplier"]) == int(mine["problems"])
        assert int(exact["no_multiplier"]) == 0
        assert mine["max_dual_residual"] == mine["max_duality_gap"] == study.NOT_APPLICABLE
        assert float(exact["max_dual_residual"]) <= 1e-9  # exact's multipliers are checked
        for tier in study.TIERS:
            assert float(mine[f"success_rate_{tier}"]) == 1.0, (mode, tier)
        assert float(mine["max_dist_to_exact_rad_s"]) <= 1e-12  # its answers are exact's


def test_the_plugin_is_ranked_beside_exact(plugin_run: Path) -> None:
    text = (plugin_run / "solver_comparison.md").read_text()
    section = text.split("## Tier high")[1].split("##")[0]
    ranked = [line.split("|")[2].strip() for line in section.splitlines() if line[:3] == "| 1"]
    ranked += [line.split("|")[2].strip() for line in section.splitlines() if line[:3] == "| 2"]
    assert sorted(ranked) == ["exact", "nolam"]


def test_a_wrong_answer_without_multiplier_does_not_succeed() -> None:
    """The distance to u* is what fails an answer whose primal residual is fine."""
    answers = replay.Answers()
    config = _config("cold")
    J = np.array([[1.0, 1.0]])
    qp = _qp(J)
    star = np.array([0.5, 0.5])
    off = SolveResult(np.array([1.0, 0.0]), None, Status.OPTIMAL)  # J u = b, but not u*
    answers.add(config, qp, off, star)
    judged = np.array(answers.judged)
    assert judged[0, 0] == 0.0 and judged[0, 1] == 0.5  # primal 0, distance 0.5
    assert replay._success(np.array(answers.found), judged, 1e-3) == 0.0


def _qp(J: np.ndarray) -> Any:
    from rr_toolkit.qp.problem import VelocityQP

    return VelocityQP(J, np.array([1.0]), -np.ones(J.shape[1]), np.ones(J.shape[1]))


def _config(mode: str, data: str = "", explicit: bool = False) -> study.Config:
    return study.Config(
        solver="exact",
        label="stub",
        use="qp",
        tier="default",
        tolerance=1.0,
        mode=mode,
        solver_settings=(),
        explicit_warm=explicit,
        periods_per_solve=1,
        data=data,
    )


@dataclasses.dataclass
class _Stub:
    """A solver that counts its resets and the warm starts it is handed."""

    resets: int = 0
    seeded: int = 0

    def reset(self) -> None:
        self.resets += 1

    def solve(self, qp: Any, warm_start: Any = None) -> SolveResult:
        self.seeded += warm_start is not None
        return SolveResult(np.zeros(qp.n), None, Status.INACCURATE)


@pytest.mark.parametrize(
    ("mode", "explicit", "per_qp_resets", "seeds"),
    [("cold", False, True, False), ("hot", False, False, False), ("warm", True, False, True)],
)
def test_modes_reset_and_seed_as_named(
    plugin_run: Path, mode: str, explicit: bool, per_qp_resets: bool, seeds: bool
) -> None:
    """cold: reset before every QP; hot and warm: once per run; warm: the previous result."""
    data = str(plugin_run / "qps")
    records, _ = replay._load(data)
    runs = len({(r.scenario, r.robot) for r in records})
    stub = _Stub()
    replay._solve_all(_config(mode, data, explicit), stub)
    assert stub.resets == (len(records) if per_qp_resets else runs)
    assert stub.seeded == ((len(records) - runs) if seeds else 0)


@pytest.mark.parametrize(
    ("solver", "modes"),
    [
        ("jmpi", {"cold"}),
        ("dls", {"cold"}),
        ("exact", {"cold", "hot", "warm"}),
        ("rnn", {"cold", "warm"}),
        ("quadprog", {"cold", "hot"}),
        ("piqp", {"cold", "hot"}),
        ("clarabel", {"cold", "hot"}),
        ("daqp", {"cold", "hot", "warm"}),
        ("highs", {"cold", "hot", "warm"}),
        ("osqp", {"cold", "hot", "warm"}),
        ("proxsuite", {"cold", "hot", "warm"}),
        ("qpsolvers:daqp", {"cold", "warm"}),
        ("qpsolvers:quadprog", {"cold"}),
    ],
)
def test_modes_that_apply(solver: str, modes: set[str]) -> None:
    if solver not in available_solvers():
        pytest.skip(f"{solver} not installed")
    applies = {m for m in study.MODES if study.mode_settings(solver, m) is not None}
    assert applies == modes
    hot = study.mode_settings(solver, "hot")
    if solver in study.HOT_SETTINGS:
        assert hot is not None and hot[0]["warm_start"] is True  # the object is kept
    cold = study.mode_settings(solver, "cold")
    assert cold is not None and cold[0].get("warm_start", False) is False


def _rank_row(label: str, mode: str, time_us: float, success: float) -> dict[str, str]:
    return {
        "status": "ok",
        "label": label,
        "tier": "low",
        "mode": mode,
        "success_rate_low": str(success),
        "shgeom_time_us": str(time_us),
        "median_solve_time_us": str(time_us),
        "p95_solve_time_us": str(time_us),
        "max_dist_to_exact_rad_s": "0.0",
        "median_iterations": "1",
    }


def test_ranking_takes_each_solvers_fastest_succeeding_mode() -> None:
    rows = [
        _rank_row("a", "cold", 50.0, 1.0),
        _rank_row("a", "hot", 20.0, 1.0),
        _rank_row("a", "warm", 10.0, 0.5),  # fastest, but fails: not ranked
        _rank_row("b", "cold", 30.0, 1.0),
        _rank_row("b", "warm", 15.0, 1.0),
    ]
    ranked, failed = report.ranking(rows, "low")
    assert [(r.label, r.mode, r.shgeom_time_us) for r in ranked] == [
        ("b", "warm", 15.0),
        ("a", "hot", 20.0),
    ]
    assert [r.cold_shgeom_time_us for r in ranked] == [30.0, 50.0]
    assert ranked[1].modes_succeeding == "cold,hot"
    assert failed == ["a (low, warm): 50.0 %"]
