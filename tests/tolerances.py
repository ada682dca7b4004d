"""The ONE tolerance table of the solver tests: how close to u* each solver must come.

Distances are ``‖u − u*‖∞`` [rad/s] with u* from the ``exact`` solver, on the seeded family of
:func:`rr_toolkit.qp.families.qp_family` (speed boxes of ±0.6…±2.6 rad/s).  ``well_conditioned``
applies to the ``box_inactive`` and ``box_active`` categories, ``near_singular`` to that one
(σ_min/σ_max < 5e-3: a residual r in J u = b moves u by up to about r/σ_min).  A solver must
report OPTIMAL on every category in ``optimal_on``; wherever it reports OPTIMAL, the distance
must be within the bound (an OPTIMAL claim is checked everywhere).  ``tight`` is a set of
settings under which the iterative methods must reach ``tight_tol`` on the well-conditioned
categories: it checks the adapter (signs, updates, warm starts), not the backend's defaults.
Every entry says why its numbers are what they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["FEASIBLE", "TOLERANCES", "Tolerance", "tolerance"]

FEASIBLE = ("box_inactive", "box_active", "near_singular")


@dataclass(frozen=True)
class Tolerance:
    """Bounds on ``‖u − u*‖∞`` [rad/s] for one solver, and why."""

    well_conditioned: float
    near_singular: float
    why: str
    optimal_on: tuple[str, ...] = FEASIBLE
    tight: dict[str, Any] | None = None
    tight_tol: float = 1e-6
    skip: str | None = None

    def bound(self, category: str) -> float:
        """The distance bound for a family category."""
        return self.near_singular if category == "near_singular" else self.well_conditioned


_DIRECT = Tolerance(
    1e-8,
    1e-7,
    "active-set / exact KKT solves: round-off times cond(J) (≤ ~1e4 on near_singular)",
)

TOLERANCES: dict[str, Tolerance] = {
    "exact": Tolerance(1e-12, 1e-12, "it is the reference: u* is its own answer"),
    "rnn": Tolerance(
        1e-6,
        1e-6,
        "default track use integrates one 1 ms period, not to convergence: not a plain solver",
        skip="cross-validated in tests/solvers/test_rnn.py",
    ),
    "qpsolvers:daqp": _DIRECT,
    # Direct adapters (solvers/daqp_.py ...): measured on the family at their defaults,
    # ‖u − u*‖∞ ≤ 1.6e-9 (daqp, quadprog, highs: active-set KKT solves, the largest on
    # near_singular), 9.4e-7 (piqp), 5.9e-7 (clarabel); at tight settings 9.9e-9 / 5.9e-9.
    "daqp": Tolerance(
        1e-8,
        1e-7,
        "dual active set: exact KKT solve on the final working set, round-off times cond(J)",
        tight={"primal_tol": 1e-9, "dual_tol": 1e-9},
    ),
    "quadprog": _DIRECT,
    "highs": Tolerance(
        1e-8,
        1e-7,
        "HiGHS QP active set: exact on the final active set (its duals: ≤ 2.6e-7 dual residual)",
        tight={"primal_feasibility_tolerance": 1e-9, "dual_feasibility_tolerance": 1e-9},
    ),
    "piqp": Tolerance(
        1e-5,
        1e-5,
        "proximal interior point at PIQP's default eps_abs = 1e-8, eps_rel = 1e-9 (9.4e-7 seen)",
        tight={"eps_abs": 1e-10, "eps_rel": 0.0},
    ),
    "clarabel": Tolerance(
        1e-5,
        1e-5,
        "interior point at Clarabel's default tol_feas = tol_gap = 1e-8 (5.9e-7 seen)",
        tight={"tol_feas": 1e-10, "tol_gap_abs": 1e-10, "tol_gap_rel": 0.0},
    ),
    "qpsolvers:quadprog": _DIRECT,
    "qpsolvers:highs": _DIRECT,
    "jmpi": Tolerance(
        1e-8,
        1e-7,
        "pinv via SVD: exact where J⁺b ∈ Ω; optimal by construction only on box_inactive",
        optimal_on=("box_inactive",),
    ),
    "dls": Tolerance(
        1e-8,
        1e-7,
        "μ > 0 is never exact, so never OPTIMAL; box_inactive is checked against the DLS bound",
        optimal_on=(),
    ),
    "qpsolvers:clarabel": Tolerance(
        1e-5, 1e-5, "interior point at Clarabel's default tolerances (1e-8 gap, scaled)"
    ),
    "qpsolvers:piqp": Tolerance(
        1e-5, 1e-5, "proximal interior point at PIQP's default eps_abs = 1e-8 (relative parts)"
    ),
    "proxsuite": Tolerance(
        1e-2,
        1e-2,
        "ProxQP default eps_abs = 1e-5 (eps_rel = 0), duality-gap check on; warm-started"
        " solves stop with a bound not quite active (≤ 3e-3 seen)",
        tight={"eps_abs": 1e-9},
    ),
    "qpsolvers:proxqp": Tolerance(
        1e-3,
        0.2,
        "ProxQP eps_abs = 1e-5 and no duality-gap check: OPTIMAL with wrong-sign box duals",
        tight={"eps_abs": 1e-9},
    ),
    "osqp": Tolerance(
        0.1,
        1.0,
        "ADMM at OSQP's default eps_abs = eps_rel = 1e-3, no polishing: ~1e-3 / σ_min;"
        " near-singular QPs may end 'solved inaccurate'",
        optimal_on=("box_inactive", "box_active"),
        tight={"eps_abs": 1e-9, "eps_rel": 0.0, "polishing": True},
    ),
    "qpsolvers:osqp": Tolerance(
        0.1,
        1.0,
        "same OSQP defaults as 'osqp', one-shot set-up through qpsolvers",
        optimal_on=("box_inactive", "box_active"),
        tight={"eps_abs": 1e-9, "eps_rel": 0.0, "polishing": True},
    ),
    # Interior point methods stop on the duality gap, so their distance to u* is bounded by
    # it, not by their feasibility tolerance: ½‖u − u*‖² <= f(u) − f(u*) <= gap (f = ½uᵀu is
    # 1-strongly convex and u* is optimal), and each stops once gap <= abstol or gap <=
    # reltol·f, with f* <= 14.3 on the family (13.3 on test_pose's m = 6 family).
    "qpsolvers:cvxopt": Tolerance(
        6e-3,
        6e-3,
        "CVXOPT's defaults abstol 1e-7, reltol 1e-6: √(2·1e-6·14.3) = 5.3e-3 guaranteed;"
        " measured 1.6e-4 (box_active, where its gap is 4e-6), 1.0e-5 at m = 6, 1.6e-9"
        " (near_singular), 6e-15 (box_inactive)",
        tight={"abstol": 1e-10, "reltol": 1e-10, "feastol": 1e-10},  # 1.6e-8 measured
    ),
    "qpsolvers:ecos": Tolerance(
        1e-3,
        1e-3,
        "ECOS's defaults abstol = reltol = feastol = 1e-8 on qpsolvers' SOCP form (t >= ½uᵀu):"
        " √(2·1e-8·14.3) = 5.3e-4, and f(u) − f(u*) measured up to 1.45 x ECOS's gap (the cone"
        " not tight, equality residual 3e-10): 6.4e-4; measured 2.7e-4 (box_active), 2.7e-5"
        " (box_inactive), 1.5e-5 (near_singular), 7.3e-6 at m = 6.  No tight entry: at 1e-10"
        " it still ends 2.5e-5 from u* on box_active",
    ),
    "qpsolvers:qpalm": Tolerance(
        0.1,
        1.0,
        "augmented Lagrangian at QPALM's default eps_abs = eps_rel = 1e-4: ~1e-4 / σ_min;"
        " measured 9.9e-3 (box_active), 1.4e-3 (box_inactive), 1.5e-3 at m = 6, 0.62"
        " (near_singular); 5.3e-7 at the tight settings",
        tight={"eps_abs": 1e-9, "eps_rel": 0.0},
    ),
    "qpsolvers:scs": Tolerance(
        0.1,
        1.0,
        "conic ADMM at SCS's default eps_abs = eps_rel = 1e-4: ~1e-4 / σ_min; measured"
        " 7.3e-4 (box_active), 5e-9 (box_inactive), 5.2e-4 at m = 6, 0.21 (near_singular);"
        " 2.1e-9 at the tight settings",
        tight={"eps_abs": 1e-9, "eps_rel": 0.0},
    ),
    # Not installable from PyPI, so not measured here (it shows as skipped): a bound from its
    # documented default tolerance.
    "qpsolvers:hpipm": Tolerance(1e-5, 1e-4, "interior point, default tol 1e-8 (not measured)"),
}

#: For a solver without an entry (a plugin): the direct-solver bound, i.e. "be exact".
DEFAULT = _DIRECT


def tolerance(name: str) -> Tolerance:
    """The entry for ``name`` (``DEFAULT`` when the table has none)."""
    return TOLERANCES.get(name, DEFAULT)


#: The compiled serial chain's kinematics against Pinocchio's: the chain is checked against
#: Pinocchio at model build to this (issue 29.1); a float64 FK/Jacobian differs by round-off,
#: ~1e-16 per operation over a 6-7 joint chain (5.6e-17 measured on the jaco2's Jacobian).
CHAIN_VS_PINOCCHIO = 1e-12

# --- tests/solvers/test_exact.py and tests/solvers/test_rnn.py (the exact/RNN work) ---
#: exact vs quadprog.solve_qp, box_inactive/box_active: two direct KKT solves, round-off only.
EXACT_VS_QUADPROG_WELL = 1e-9
#: exact vs quadprog on near_singular: quadprog's round-off residual r moves u by ~r/σ_min
#: (σ_min/σ_max < 5e-3); 1.6e-9 measured, exact's own KKT residual there is ≤ 2e-13.
EXACT_VS_QUADPROG_NEAR_SINGULAR = 1e-8
#: RNN converge use vs u* on the well-conditioned categories: the client's cross-validation level.
RNN_CONVERGE_DIST = 1e-6
#: RNN converge use on near_singular after its step cap: the error left off the slowest right
#: singular direction of J (2.1e-5 measured at 20000 Euler steps; that mode itself needs > 5e5).
RNN_NEAR_SINGULAR_FAST_MODES = 1e-4

# --- tests/loop/test_closed_loop.py ------------------------------------------------------------
#: RNN track use in the closed loop, default RK4 with one 1 ms step per period (h/ε = 0.125):
#: RK4 is not a convex combination, so u may overshoot a bound by the stage error; the bound in
#: solvers/rnn.py is ν(h/ε)·max(ub − lb); 1e-6 rad/s leaves margin over what the chapter's three
#: scenarios show (0 measured on regulation/square at 2 s).
RNN_BOX_TOL_RAD_S = 1e-6


#: The time limit [s] the correctness tests give every solver that has one (conftest's
#: ``make_solver``, and the tests that build an RNN in converge use themselves).  The adapters'
#: default (200 ms) bounds a control cycle; a correctness test asks for the answer, and on a
#: loaded shared machine HiGHS has hit 200 ms on a well-conditioned 3x6 QP, and the RNN's NumPy
#: reference 200 ms after 1 350 of its 1 500 RK4 steps.  The tests of the limit itself pass
#: ``time_limit`` explicitly.
CORRECTNESS_TIME_LIMIT_S = 30.0
