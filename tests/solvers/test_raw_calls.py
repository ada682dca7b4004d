"""Each adapter's ``raw_calls``: the bare backend call(s) ``studies/bench_cycle.py`` times.

The reference of an adapter's overhead ratio must solve the same QP as the adapter: every raw
call of every adapter that has them gives the ``exact`` solver's u on the family's well-posed
QPs (one robot's, so one size (m, n) as in a recorded run).  A backend that is not installed
shows as skipped with its install command.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import Any

import numpy as np
import pytest

from rr_toolkit.qp.families import FamilyQP
from rr_toolkit.qp.registry import get_solver

#: Adapter module -> the backend module it imports.
MODULES = {
    "daqp_": "daqp",
    "quadprog_": "quadprog",
    "piqp_": "piqp",
    "clarabel_": "clarabel",
    "highs_": "highspy",
    "osqp_": "osqp",
    "proxsuite_": "proxsuite",
}
#: |u − u*|∞ [rad/s]: OSQP's ADMM at its defaults is the loosest (eps_abs 1e-3).
TOL = {"osqp_": 5e-2, "proxsuite_": 1e-3, "clarabel_": 1e-5, "piqp_": 1e-5}


def _primal(answer: Any) -> np.ndarray:
    """The primal u in a raw call's answer (the first array of the right kind found)."""
    if isinstance(answer, np.ndarray):
        return answer
    for item in answer:
        if isinstance(item, tuple):
            return _primal(item)
        if isinstance(item, np.ndarray) or isinstance(item, list):
            return np.asarray(item, dtype=float)
    raise AssertionError(f"no primal in {answer!r}")


def _qps(family: list[FamilyQP]) -> list[Any]:
    chosen = [f for f in family if f.category == "box_inactive"]
    robot = chosen[0].robot
    return [f.qp.copy() for f in chosen if f.robot == robot][:5]  # as the bench records them


@pytest.mark.parametrize("module", sorted(MODULES))
def test_raw_calls_solve_the_adapters_qp(module: str, family: list[FamilyQP]) -> None:
    if importlib.util.find_spec(MODULES[module]) is None:
        pytest.skip(f"{MODULES[module]} not installed (pip install {MODULES[module]})")
    adapter = importlib.import_module(f"rr_toolkit.solvers.{module}")
    qps = _qps(family)
    exact = get_solver("exact")
    calls = adapter.raw_calls(qps)
    assert calls and all(isinstance(label, str) for label, _ in calls)
    for label, call in calls:
        for i, qp in enumerate(qps):
            u = _primal(call(i))
            gap = float(np.max(np.abs(u - exact.solve(qp).u)))
            assert gap <= TOL.get(module, 1e-6), f"{module} {label} QP {i}: {gap:.2e}"


@pytest.mark.parametrize("backend", ["quadprog", "daqp"])
def test_qpsolvers_raw_call_solves_the_adapters_qp(family: list[FamilyQP], backend: str) -> None:
    """Also on read-only arrays (the bench's recorded QPs): DAQP refuses a read-only buffer."""
    pytest.importorskip("qpsolvers", reason="pip install qpsolvers")
    pytest.importorskip(backend, reason=f"pip install {backend}")
    from rr_toolkit.solvers import qpsolvers_

    qps = _qps(family)
    for qp in qps:
        for array in (qp.J, qp.b, qp.lb, qp.ub):
            array.flags.writeable = False
    ((label, call),) = qpsolvers_.raw_calls(backend, qps)
    assert label == "qpsolvers.solve_qp"
    for i, qp in enumerate(qps):
        assert np.max(np.abs(call(i) - get_solver("exact").solve(qp).u)) <= 1e-6
