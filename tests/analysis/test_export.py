"""Recording closed-loop QPs and exporting them as a qpbenchmark test set."""

from __future__ import annotations

import abc
import csv
import importlib.util
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from rr_toolkit.analysis.qp_export import (
    TEST_SET_CLASS,
    TEST_SET_MODULE,
    export_qps,
    load_exported,
    to_qpsolvers,
)
from rr_toolkit.analysis.recording import RecordedQP, load_records, record_qps, save_records
from rr_toolkit.cli import main as cli_main
from rr_toolkit.core.errors import InvalidInputError
from rr_toolkit.loop.scenarios import load_scenario, run_scenario
from rr_toolkit.qp.problem import VelocityQP

EVERY = 50
DURATION_S = 0.5

PANDA_TOML = """
name = "panda-point"
robot = "panda"
duration_s = 0.5
speed_limit_rad_s = 1.5
[trajectory]
kind = "fixed"
point = [0.45, 0.1, 0.4]
"""


def _same_qp(a: VelocityQP, b: VelocityQP) -> bool:
    same_w = (a.W is None and b.W is None) or (
        a.W is not None and b.W is not None and np.array_equal(a.W, b.W)
    )
    return (
        same_w
        and np.array_equal(a.J, b.J)
        and np.array_equal(a.b, b.b)
        and np.array_equal(a.lb, b.lb)
        and np.array_equal(a.ub, b.ub)
    )


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[RecordedQP]]:
    """``export-qps`` on regulation and a Panda TOML scenario, and the same QPs recorded here."""
    root = tmp_path_factory.mktemp("export")
    toml = root / "panda_point.toml"
    toml.write_text(PANDA_TOML)
    out = root / "qps"
    argv = ["export-qps", "--scenario", "regulation", "--scenario", str(toml)]
    argv += ["--every", str(EVERY), "--duration", str(DURATION_S), "--out", str(out)]
    assert cli_main(argv) == 0
    expected = record_qps(load_scenario("regulation").with_overrides(duration_s=DURATION_S), EVERY)
    expected += record_qps(load_scenario(toml), EVERY)
    return out, expected


def test_the_recorder_does_not_change_the_run() -> None:
    scenario = load_scenario("circle").with_overrides(duration_s=0.2)
    log, _ = run_scenario(scenario, "exact")
    records = record_qps(scenario, every=7)
    assert [r.cycle for r in records] == list(range(0, log.cycles, 7))
    for r in records:
        assert r.t_s == pytest.approx(log.t[r.cycle], abs=1e-12)
        assert np.array_equal(r.qp.b, log.b0[r.cycle])
        assert np.array_equal(r.qp.lb, log.lb[r.cycle])
        assert np.array_equal(r.qp.ub, log.ub[r.cycle])
    assert len({r.name for r in records}) == len(records)


def test_saved_records_load_back_identical(tmp_path: Path) -> None:
    records = record_qps(load_scenario("square").with_overrides(duration_s=0.1), every=10)
    weighted = records[0].qp
    records.append(
        RecordedQP(
            "weighted",
            "jaco2",
            3,
            0.003,
            VelocityQP(weighted.J, weighted.b, weighted.lb, weighted.ub, np.arange(1.0, 7.0)),
        )
    )
    back = load_records(save_records(tmp_path / "r.npz", records))
    assert len(back) == len(records)
    for a, b in zip(records, back, strict=True):
        assert (a.scenario, a.robot, a.cycle, a.t_s) == (b.scenario, b.robot, b.cycle, b.t_s)
        assert _same_qp(a.qp, b.qp)
    assert back[-1].qp.W is not None and back[0].qp.W is None


def test_export_writes_files_that_load_back_into_the_same_qps(
    exported: tuple[Path, list[RecordedQP]],
) -> None:
    out, expected = exported
    loaded = load_exported(out)
    assert [name for name, _ in loaded] == sorted(r.name for r in expected)
    by_name = {r.name: r.qp for r in expected}
    for name, qp in loaded:
        assert _same_qp(qp, by_name[name]), name
    assert {r.robot for r in expected} == {"jaco2", "panda"}
    with (out / "index.csv").open(newline="") as handle:
        index = list(csv.DictReader(handle))
    assert [row["name"] for row in index] == [r.name for r in expected]
    assert [int(row["n"]) for row in index] == [r.qp.n for r in expected]
    assert (out / f"{TEST_SET_MODULE}.py").is_file()
    assert "qpbenchmark" in (out / "README.md").read_text()


def test_export_rejects_empty_and_duplicate_names(tmp_path: Path) -> None:
    records = record_qps(load_scenario("regulation").with_overrides(duration_s=0.01), every=5)
    with pytest.raises(InvalidInputError, match="no QPs"):
        export_qps([], tmp_path)
    with pytest.raises(InvalidInputError, match="share the name"):
        export_qps([records[0], records[0]], tmp_path)


def _stub_qpbenchmark() -> types.ModuleType:
    """qpbenchmark's documented API (2.x): ``Problem`` and the abstract ``TestSet``."""
    import qpsolvers

    module = types.ModuleType("qpbenchmark")

    class Problem(qpsolvers.Problem):
        def __init__(self, P, q, G, h, A, b, lb, ub, name):  # noqa: ANN001
            super().__init__(P, q, G, h, A, b, lb, ub)
            self.name = name

        @classmethod
        def load(cls, file: str) -> Problem:
            p = qpsolvers.Problem.load(file)
            return cls(p.P, p.q, p.G, p.h, p.A, p.b, p.lb, p.ub, Path(file).stem)

    class TestSet(abc.ABC):
        @abc.abstractmethod
        def __iter__(self):  # noqa: ANN204
            """Yield problems."""

        @property
        @abc.abstractmethod
        def description(self) -> str:
            """Description."""

        @property
        @abc.abstractmethod
        def sparse_only(self) -> bool:
            """Sparse only."""

        @property
        @abc.abstractmethod
        def title(self) -> str:
            """Title."""

    module.Problem = Problem  # type: ignore[attr-defined]
    module.TestSet = TestSet  # type: ignore[attr-defined]
    return module


def _import_test_set(path: Path, name: str) -> types.ModuleType:
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _check_problems(problems: list, expected: list[RecordedQP]) -> None:
    by_name = {r.name: r.qp for r in expected}
    assert sorted(p.name for p in problems) == sorted(by_name)
    for p in problems:
        qp = by_name[p.name]
        assert np.array_equal(p.P, qp.P)
        assert np.array_equal(p.q, np.zeros(qp.n))
        assert p.G is None and p.h is None
        assert np.array_equal(p.A, qp.J) and np.array_equal(p.b, qp.b)
        assert np.array_equal(p.lb, qp.lb) and np.array_equal(p.ub, qp.ub)


def test_generated_test_set_against_qpbenchmarks_documented_api(
    exported: tuple[Path, list[RecordedQP]], monkeypatch: pytest.MonkeyPatch
) -> None:
    out, expected = exported
    monkeypatch.setitem(sys.modules, "qpbenchmark", _stub_qpbenchmark())
    module = _import_test_set(out / f"{TEST_SET_MODULE}.py", "rr_stub_test_set")
    assert TEST_SET_CLASS == TEST_SET_MODULE.title().replace("_", "")  # qpbenchmark's lookup
    test_set = getattr(module, TEST_SET_CLASS)()
    assert test_set.sparse_only is False
    assert str(len(expected)) in test_set.description
    _check_problems(list(test_set), expected)


def test_generated_test_set_loads_in_qpbenchmark(
    exported: tuple[Path, list[RecordedQP]],
) -> None:
    pytest.importorskip("qpbenchmark", reason="qpbenchmark not installed (pip install qpbenchmark)")
    from qpbenchmark.benchmark import load_test_set

    out, expected = exported
    test_set = load_test_set(str(out / f"{TEST_SET_MODULE}.py"))
    assert set(test_set.tolerances) == {"default", "low_accuracy", "mid_accuracy", "high_accuracy"}
    _check_problems(list(test_set), expected)


def test_to_qpsolvers_solution_matches_the_qp() -> None:
    qpsolvers = pytest.importorskip("qpsolvers")
    if "quadprog" not in qpsolvers.available_solvers:
        pytest.skip("quadprog not installed (pip install quadprog)")
    records = record_qps(load_scenario("circle").with_overrides(duration_s=1.0), every=100)
    qp = records[-1].qp
    solution = qpsolvers.solve_problem(to_qpsolvers(qp), solver="quadprog")
    assert solution.found
    assert qp.primal_residual(solution.x) <= 1e-9
    assert qp.dual_residual(solution.x, solution.y, solution.z_box) <= 1e-9
