"""The registry seen from outside: third-party solvers through a real entry point.

Each test writes a tiny installed distribution into ``tmp_path`` — a module and a
``<name>-0.1.dist-info/`` with ``METADATA`` and ``entry_points.txt`` declaring the group
``rr_toolkit.solvers`` — and puts ``tmp_path`` on ``sys.path``, exactly what ``pip install``
of a plugin package leaves behind.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from distributions import write_distribution

from rr_toolkit.core.errors import RRToolkitError, SolverUnavailableError, UnknownNameError
from rr_toolkit.qp.families import FamilyQP
from rr_toolkit.qp.registry import available_solvers, get_solver, known_solvers
from rr_toolkit.qp.result import Status

DEMO = '''
"""A third-party solver: a plain KKT solve of the equality-constrained QP (box ignored)."""
import numpy as np

from rr_toolkit.qp.result import SolveResult, Status
from rr_toolkit.qp.contract import BaseSolver


class DemoSolver(BaseSolver):
    """min ½|u|² s.t. J u = b via the KKT system; OPTIMAL only if the answer lies in Ω."""

    description = "demo plugin: KKT solve of the equality-constrained QP"
    requires = ("numpy",)
    install = "pip install rr-plugin-demo"
    defaults = {"regularisation": 0.0}

    def _solve(self, qp, warm_start=None):
        m, n = qp.m, qp.n
        kkt = np.block([[qp.P, qp.J.T], [qp.J, -self.settings["regularisation"] * np.eye(m)]])
        sol = self.backend_call(np.linalg.solve, kkt, np.concatenate([np.zeros(n), qp.b]))
        u, lam = sol[:n], sol[n:]
        inside = qp.box_violation(u) == 0.0
        status = Status.OPTIMAL if inside else Status.INACCURATE
        return SolveResult(u, lam, status, iterations=1)
'''


def _distribution(root: Path, dist: str, module: str, source: str, entry_points: str) -> None:
    assert module == dist  # the helper names the module after the distribution
    write_distribution(root, dist, source, "rr_toolkit.solvers", entry_points)


@pytest.fixture
def demo_plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    _distribution(
        tmp_path, "rr_plugin_demo", "rr_plugin_demo", DEMO, "demo = rr_plugin_demo:DemoSolver"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    return "demo"


def test_plugin_is_listed_available_and_solves(
    demo_plugin: str, family: list[FamilyQP], u_star: dict[str, np.ndarray]
) -> None:
    infos = {info.name: info for info in known_solvers()}
    assert demo_plugin in infos
    assert infos[demo_plugin].available
    assert infos[demo_plugin].entry_point == "rr_plugin_demo:DemoSolver"
    assert infos[demo_plugin].install == "pip install rr-plugin-demo"
    assert demo_plugin in available_solvers()
    solver = get_solver(demo_plugin, regularisation=0.0)
    assert solver.name == demo_plugin
    item = next(f for f in family if f.category == "box_inactive")
    result = solver.solve(item.qp)
    assert result.status is Status.OPTIMAL
    assert np.max(np.abs(result.u - u_star[item.label])) <= 1e-9
    with pytest.raises(UnknownNameError, match="regularisation"):
        get_solver(demo_plugin, regularization=1.0)


BAD_CLASSES = {
    "not_a_base_solver": (
        "class S:\n    def solve(self, qp, warm_start=None):\n        return None\n",
        "must subclass rr_toolkit.BaseSolver",
    ),
    "overrides_solve": (
        "from rr_toolkit.qp.contract import BaseSolver\n"
        "class S(BaseSolver):\n    def solve(self, qp, warm_start=None):\n        return None\n",
        "overrides solve\\(\\); implement _solve\\(\\)",
    ),
    "no_solve_at_all": (
        "from rr_toolkit.qp.contract import BaseSolver\nclass S(BaseSolver):\n    pass\n",
        "lacks _solve",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_CLASSES))
def test_a_plugin_breaking_the_contract_is_refused_at_registration(
    case: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    source, message = BAD_CLASSES[case]
    _distribution(
        tmp_path, f"rr_plugin_{case}", f"rr_plugin_{case}", source, f"{case} = rr_plugin_{case}:S"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(RRToolkitError, match=message):
        get_solver(case)


def test_plugin_disappears_with_its_distribution() -> None:
    assert "demo" not in {info.name for info in known_solvers()}


def test_broken_plugin_raises_instead_of_vanishing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    source = 'raise ImportError("rr_plugin_broken: its author forgot a dependency")\n'
    _distribution(
        tmp_path, "rr_plugin_broken", "rr_plugin_broken", source, "broken = rr_plugin_broken:S"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(RRToolkitError, match="'broken'.*forgot a dependency"):
        known_solvers()
    with pytest.raises(RRToolkitError, match="forgot a dependency"):
        get_solver("broken")


def test_unknown_name_lists_the_available_solvers() -> None:
    with pytest.raises(UnknownNameError) as caught:
        get_solver("osq")
    message = str(caught.value)
    assert "'osq'" in message
    for name in available_solvers():
        assert name in message
    assert "rr-toolkit solvers" in message


def test_known_but_unavailable_solver_gives_the_install_command(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    source = """
        from rr_toolkit.qp.contract import BaseSolver

        class GhostSolver(BaseSolver):
            \"\"\"A solver whose backend module is not installed.\"\"\"

            description = "needs a backend that is not installed"
            requires = ("rr_ghost_backend_not_installed",)
            install = "pip install rr-ghost-backend"

            def _solve(self, qp, warm_start=None):
                raise AssertionError("never called: the backend is not installed")
    """
    _distribution(
        tmp_path,
        "rr_plugin_ghost",
        "rr_plugin_ghost",
        source,
        "ghost = rr_plugin_ghost:GhostSolver",
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    info = {i.name: i for i in known_solvers()}["ghost"]
    assert not info.available
    assert info.missing == "rr_ghost_backend_not_installed"
    assert "ghost" not in available_solvers()
    with pytest.raises(SolverUnavailableError, match="pip install rr-ghost-backend"):
        get_solver("ghost")


def test_every_unavailable_builtin_names_its_module_and_install_hint() -> None:
    for info in known_solvers():
        assert info.description, info.name
        if not info.available:
            assert info.missing and info.install, info.name
            with pytest.raises(SolverUnavailableError, match=info.missing):
                get_solver(info.name)


def test_qpsolvers_entry_points_match_the_backend_table() -> None:
    from rr_toolkit.solvers.qpsolvers_ import BACKENDS

    listed = {i.name: i for i in known_solvers() if i.name.startswith("qpsolvers:")}
    assert set(listed) == {f"qpsolvers:{name}" for name in BACKENDS}
    for name, spec in BACKENDS.items():
        info = listed[f"qpsolvers:{name}"]
        assert info.entry_point == f"rr_toolkit.solvers.qpsolvers_:{name.upper()}"
        assert info.install == spec.install


def test_adapters_import_without_their_backends() -> None:
    """With osqp, proxsuite and qpsolvers unimportable, the adapters still import and list."""
    code = textwrap.dedent(
        """
        import sys
        for blocked in ("osqp", "proxsuite", "qpsolvers", "scipy"):
            sys.modules[blocked] = None  # any import of it raises ImportError
        import rr_toolkit.solvers.osqp_ as a
        import rr_toolkit.solvers.proxsuite_ as b
        import rr_toolkit.solvers.qpsolvers_ as c
        print(a.OSQPSolver.requires, b.ProxSuiteSolver.requires, c.DAQP.requires)
        """
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert "('osqp',) ('proxsuite',) ('daqp',)" in done.stdout
