"""The one table of the QP backends qpsolvers reaches: name, module, install, tolerance tiers, caps.

Shared by the ``qpsolvers:<backend>`` adapters (:mod:`rr_toolkit.solvers.qpsolvers_`, which
re-exports :data:`BACKENDS`) and by the direct adapters' tolerance tiers
(:func:`rr_toolkit.solvers._direct.tier_settings`), so a backend's settings are declared once.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ._backend import iteration_budget

__all__ = ["BACKENDS", "CVXOPT_ITERATION_S", "ECOS_ITERATION_S", "Backend"]


@dataclass(frozen=True)
class Backend:
    """One qpsolvers backend: its qpsolvers name, import module, install command and traits.

    ``initvals``: qpsolvers' interface uses a primal warm start for it.  ``sparse``: the
    backend wants CSC matrices (passed as such, so qpsolvers does not convert and warn).
    ``tolerance``: its settings at a tolerance ``tol``, named as qpbenchmark's
    ``SolverSettings`` names them (``set_eps_abs(tol)``, ``set_eps_rel(0)``); ``None`` when the
    backend has no tolerance setting (quadprog).  ``default_tol``: the acceptance tolerance of
    an OPTIMAL answer at the backend's defaults (10 × its documented default feasibility
    tolerance).
    """

    solver: str
    module: str
    install: str
    initvals: bool
    sparse: bool
    description: str
    tolerance: Callable[[float], dict[str, Any]] | None
    default_tol: float
    #: Name of the setting through which the backend takes a time limit [s], or "".
    time_limit: str = ""
    #: For a backend without a time limit: its iteration caps for a time limit [s] and a QP
    #: size (n, m), so that a solve that never converges still ends within the limit.
    caps: Callable[[float, int, int], dict[str, Any]] | None = None
    #: Name of the backend's iteration-cap setting when ``caps`` sets it: a failure after
    #: exactly that many iterations is :attr:`Status.MAX_ITER` (CVXOPT says only "unknown").
    max_iter: str = ""
    #: The backend crashes the process (a segmentation fault, after a RuntimeError "Internal
    #: problem occurred in ECOS while setting up the problem") on an equality matrix with no
    #: stored entry (embotech/ecos#167, #199): a J of zeros is passed with its zeros stored.
    no_empty_matrix: bool = False


def _eps_abs_rel(tol: float) -> dict[str, Any]:
    return {"eps_abs": tol, "eps_rel": 0.0}


def _eps_with_gap(tol: float) -> dict[str, Any]:
    return {**_eps_abs_rel(tol), "eps_duality_gap_abs": tol, "eps_duality_gap_rel": 0.0}


def _tol_clarabel(tol: float) -> dict[str, Any]:
    return {"tol_feas": tol, "tol_gap_abs": tol, "tol_gap_rel": 0.0}


def _tol_daqp(tol: float) -> dict[str, Any]:
    return {"primal_tol": tol, "dual_tol": tol}


def _tol_highs(tol: float) -> dict[str, Any]:
    return {"primal_feasibility_tolerance": tol, "dual_feasibility_tolerance": tol}


def _tol_hpipm(tol: float) -> dict[str, Any]:
    return {"tol_dual_gap": tol, "tol_eq": tol, "tol_ineq": tol, "tol_stat": tol}


def _tol_gap_checked(tol: float) -> dict[str, Any]:
    return {**_eps_with_gap(tol), "check_duality_gap": True}


def _tol_feastol(tol: float) -> dict[str, Any]:
    return {"feastol": tol}


def _caps_proxqp(time_limit_s: float, n: int, m: int) -> dict[str, Any]:
    """ProxQP's ``max_iter`` for a time limit: qpsolvers passes no ``max_iter_in`` (1 500).

    A solve that never converges costs up to ``max_iter·1501`` inner iterations; the cap is
    the :func:`~rr_toolkit.solvers._backend.iteration_budget` over that, but at least 50 (the
    QP family needs up to 19 at ProxQP's tolerances, 26 at the 1e-9 tier; with 20 two of its
    240 statuses changed at 1e-6 and 1e-9).  Measured on an infeasible lb = ub QP: ProxQP's
    default 10 000 ran 7.1 M iterations (20 s), 50 ran 112 (1 ms).
    """
    return {"max_iter": max(50, iteration_budget(time_limit_s, n, m) // 1501)}


#: Bounds on one iteration [s] at n + m <= 9 for the caps of CVXOPT and ECOS, which take no
#: time limit.  Measured on the QP family (backend time / iterations, 2-core x86-64 under
#: load): CVXOPT's iterations are Python code around its C kernels, 113 µs median and 1.1 ms
#: at the 99th percentile; ECOS's are C, 12 µs median, 0.5 ms at the 99th percentile (its
#: set-up included).  About twice the worst seen.
CVXOPT_ITERATION_S = 2e-3
ECOS_ITERATION_S = 1e-3
#: Fewest iterations a derived cap allows: the feasible QP family needs at most 8 (CVXOPT) and
#: 17 (ECOS) at the defaults and at the 1e-3/1e-6/1e-9 tiers.
_MIN_INTERIOR_POINT_ITER = 30


def _caps_cvxopt(time_limit_s: float, n: int, m: int) -> dict[str, Any]:
    """CVXOPT's ``maxiters`` for a time limit: its default 100 or what fits in the limit.

    At the default 0.2 s limit 100 iterations fit (100 at the 2 ms bound); shorter limits cut
    it, to no fewer than 30.  On the infeasible family CVXOPT stops after 5-80 iterations.
    """
    budget = iteration_budget(time_limit_s, n, m, CVXOPT_ITERATION_S)
    return {"maxiters": min(100, max(_MIN_INTERIOR_POINT_ITER, budget))}


def _caps_ecos(time_limit_s: float, n: int, m: int) -> dict[str, Any]:
    """ECOS's ``max_iters`` for a time limit: its default 100 or what fits in the limit.

    At the default 0.2 s limit 100 iterations fit (200 at the 1 ms bound); shorter limits cut
    it, to no fewer than 30.  On the infeasible family ECOS proves infeasibility in <= 8.
    """
    budget = iteration_budget(time_limit_s, n, m, ECOS_ITERATION_S)
    return {"max_iters": min(100, max(_MIN_INTERIOR_POINT_ITER, budget))}


#: The one table of qpsolvers backends (``solver`` is qpsolvers' name for it).
BACKENDS: dict[str, Backend] = {
    b.solver: b
    for b in (
        Backend(
            "clarabel",
            "clarabel",
            "pip install clarabel",
            False,
            True,
            "interior point",
            _tol_clarabel,
            1e-6,
            "time_limit",
        ),
        Backend(
            "cvxopt",
            "cvxopt",
            "pip install cvxopt",
            True,
            False,
            "interior point",
            _tol_feastol,
            1e-5,
            caps=_caps_cvxopt,
            max_iter="maxiters",
        ),
        Backend(
            "daqp",
            "daqp",
            "pip install daqp",
            True,
            False,
            "dual active set",
            _tol_daqp,
            1e-5,
            "time_limit",
        ),
        Backend(
            "ecos",
            "ecos",
            "pip install ecos",
            False,
            True,
            "conic interior point",
            _tol_feastol,
            1e-6,
            caps=_caps_ecos,
            max_iter="max_iters",
            no_empty_matrix=True,
        ),
        Backend(
            "highs",
            "highspy",
            "pip install highspy",
            False,
            True,
            "active set",
            _tol_highs,
            1e-6,
            "time_limit",
        ),
        Backend(
            "hpipm",
            "hpipm_python",
            "not on PyPI: build HPIPM and hpipm_python from source",
            True,
            False,
            "interior point",
            _tol_hpipm,
            1e-6,
        ),
        Backend(
            "osqp",
            "osqp",
            "pip install osqp",
            True,
            True,
            "ADMM, one-shot set-up",
            _eps_abs_rel,
            4e-2,
            "time_limit",
        ),
        Backend(
            "piqp",
            "piqp",
            "pip install piqp",
            False,
            False,
            "proximal interior point",
            _tol_gap_checked,
            1e-6,
        ),
        Backend(
            "proxqp",
            "proxsuite",
            "pip install proxsuite",
            True,
            False,
            "ProxQP, one-shot",
            _tol_gap_checked,
            1e-4,
            caps=_caps_proxqp,
        ),
        Backend(
            "qpalm",
            "qpalm",
            "pip install qpalm",
            True,
            True,
            "proximal augmented Lagrangian",
            _eps_abs_rel,
            1e-3,
            "time_limit",
        ),
        Backend(
            "quadprog",
            "quadprog",
            "pip install quadprog",
            False,
            False,
            "Goldfarb-Idnani",
            None,
            1e-8,
        ),
        Backend(
            "scs",
            "scs",
            "pip install scs",
            True,
            True,
            "conic ADMM",
            _eps_abs_rel,
            1e-3,
            "time_limit_secs",
        ),
    )
}
