"""ProxSuite's ProxQP, dense backend with native box constraints, persistent and warm-started.

One ``proxsuite.proxqp.dense.QP(n, n_eq=m, n_in=0, box_constraints=True)`` per problem size,
``init`` once, then ``update(H, g, A, b, C, l, u, l_box, u_box)`` and ``solve`` each call.

Multipliers: ProxQP's stationarity is ``H x + g + Aᵀy + z = 0`` (box part of z positive at the
upper bound), the convention of :mod:`rr_toolkit.qp.problem`: ``lam = results.y``,
``z_box = results.z`` (with ``n_in = 0`` the whole of z is the box multiplier).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from rr_toolkit.core.errors import InvalidInputError, UnknownNameError
from rr_toolkit.qp.contract import BaseSolver
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import SolveResult, Status
from rr_toolkit.qp.solver_settings import check_setting

from ._backend import RawCall, StatusNames, StatusTable, proxqp_caps, settings_of
from ._persistent import reusable_slot, seed_multipliers, seed_u
from .osqp_ import TIME_LIMIT_S

__all__ = ["ProxSuiteSolver", "raw_calls"]

#: ProxSuite's initial-guess modes by their setting value (lower-case enum names).
INITIAL_GUESSES = (
    "no_initial_guess",
    "equality_constrained_initial_guess",
    "warm_start_with_previous_result",
    "warm_start",
    "cold_start_with_previous_result",
)
_CARRYING = ("warm_start_with_previous_result", "cold_start_with_previous_result")


class _Slot:
    __slots__ = ("backend", "last", "identity_h")

    def __init__(self, backend: Any, identity_h: bool) -> None:
        self.backend = backend
        self.last: SolveResult | None = None
        self.identity_h = identity_h  # H holds the identity (W = I)


def _update(backend: Any, H: np.ndarray | None, qp: VelocityQP, options: dict[str, Any]) -> None:
    """ProxQP's ``update(H, g, A, b, C, l, u, l_box, u_box, **options)`` with (2.10)'s data."""
    backend.update(H, None, qp.J, qp.b, None, None, None, qp.lb, qp.ub, **options)


def _update_and_solve(
    backend: Any, H: np.ndarray | None, qp: VelocityQP, options: dict[str, Any]
) -> None:
    """ProxQP's two calls of one period (timed together as the backend call)."""
    backend.update(H, None, qp.J, qp.b, None, None, None, qp.lb, qp.ub, **options)
    backend.solve()


class ProxSuiteSolver(BaseSolver):
    """ProxQP (proximal augmented Lagrangian), dense, box constraints native, warm-started.

    Settings:
        warm_start: ``True`` (default): one persistent object per (m, n), updated in place and
            solved with ``initial_guess`` (default ``"warm_start_with_previous_result"``: x, y, z,
            the proximal step sizes and the factorisation carry over).  ``False``: every solve
            is cold, on a freshly initialised object, with ``initial_guess`` defaulting to
            ProxSuite's own default ``"equality_constrained_initial_guess"``.
        initial_guess: one of :data:`INITIAL_GUESSES` or ``None`` (derived from
            ``warm_start`` as above).  A mode that carries the previous result contradicts
            ``warm_start=False`` and is rejected.
        update_preconditioner: re-run the Ruiz equilibration on every ``update`` (ProxSuite's
            default ``False`` keeps the one computed at ``init``).
        reset_proximal: ``True`` (default) passes ProxSuite's default ρ, μ_eq, μ_in to every
            ``update`` (the iterate still carries over).  ProxSuite's own behaviour
            (``False``) keeps the last μ, which shrinks solve after solve (1e-3 → 1e-9 over ~40
            unrelated QPs); with it ProxQP then declares feasible QPs primal infeasible and
            stops "solved" at non-KKT points.  On a sequence of nearby QPs ``False`` is much
            faster (2 iterations per solve instead of ~9): a study may choose it.
        check_duality_gap: ``True`` here (ProxSuite's default is ``False``): without it ProxQP
            reports solved at points whose box multipliers have the wrong sign (‖u − u*‖∞ up to
            0.08 rad/s on the test family); the duality gap rules them out.
        Any other setting (``eps_abs``, ``eps_rel``, ``max_iter``, ``verbose``, ...) is set on
        ``QP.settings`` unchanged; ProxSuite's defaults apply otherwise (``eps_abs = 1e-5``,
        ``eps_rel = 0``).

    A previous result that is not optimal/inaccurate (after an infeasible QP the iterate has
    diverged, |y| ~ 1e9, and re-detecting infeasibility from there takes 10 000 iterations) is
    not carried: that one call starts cold on a fresh object.

    A ``warm_start`` result passed to :meth:`solve` seeds (x, y, z) explicitly in every mode
    (ProxSuite's ``solve(x, y, z)``; its box multipliers are written to ``results.z`` first,
    because ProxSuite 0.8 sizes the z argument by ``n_in`` only).

        time_limit: [s], :data:`~rr_toolkit.solvers.osqp_.TIME_LIMIT_S` by default.  ProxSuite
            has no time limit of its own: ProxQP's ``max_iter`` and ``max_iter_in`` are derived
            from it per problem size (:func:`~rr_toolkit.solvers._backend.proxqp_caps`: 99 and
            100 at 0.2 s for n + m = 9, instead of ProxQP's 10 000 and 1 500, with which an
            infeasible lb = ub QP ran 7.1 M iterations, 20 s), so that a solve that never
            converges ends within it (status max_iter).  An explicit ``max_iter`` or
            ``max_iter_in`` replaces the derived one (and the bound is then yours to keep).

    Timing (the contract of :class:`~rr_toolkit.SolveResult`): ``solve_time_s`` is the whole
    call; ``backend_time_s`` ProxSuite's ``init``/``update``/``solve`` calls.  An exception
    raised by ProxSuite becomes status error.

    Acceptance of an OPTIMAL answer: 10 × (``eps_abs`` + ``eps_rel``·scale).

    Status: solved → optimal, max iterations → max_iter, primal infeasible → infeasible,
    solved-closest-primal-feasible (only with ``primal_infeasibility_solving``) → infeasible
    (the QP itself has no solution; u is the closest feasible point), dual infeasible / not run
    → error.
    """

    name = "proxsuite"
    description = "ProxSuite ProxQP dense with box constraints, persistent, warm-started"
    requires = ("proxsuite",)
    install = "pip install proxsuite"
    trusted_results = True  # results built well formed here (BaseSolver.solve)
    defaults = {
        "warm_start": True,
        "initial_guess": None,
        "update_preconditioner": False,
        "reset_proximal": True,
        "check_duality_gap": True,
        "time_limit": TIME_LIMIT_S,
    }
    passthrough = True
    #: ProxQP's ``QPSolverOutput`` members by the Status they mean (any other: error).
    statuses: ClassVar[StatusNames] = {
        Status.OPTIMAL: ("PROXQP_SOLVED",),
        Status.MAX_ITER: ("PROXQP_MAX_ITER_REACHED",),
        Status.INFEASIBLE: ("PROXQP_PRIMAL_INFEASIBLE", "PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE"),
    }

    def validate(self) -> None:
        """Initial-guess mode, and every backend setting a ProxSuite setting of the right type."""
        from proxsuite import proxqp

        self._proxqp = proxqp
        warm = self.settings["warm_start"]
        guess = self.settings["initial_guess"]
        if guess is None:
            guess = (
                "warm_start_with_previous_result" if warm else "equality_constrained_initial_guess"
            )
        if guess not in INITIAL_GUESSES:
            raise UnknownNameError("proxsuite initial_guess", str(guess), INITIAL_GUESSES)
        if not warm and guess in _CARRYING:
            raise InvalidInputError(
                f"proxsuite initial_guess={guess!r} carries the previous result, which "
                "contradicts warm_start=False; use warm_start=True or another initial_guess"
            )
        self._guess = getattr(proxqp.InitialGuess, guess.upper())
        self.settings["initial_guess"] = self._guess_name = guess
        self._warm = bool(warm)
        self._backend_settings = {
            k: v
            for k, v in self.settings.items()
            if k not in self.defaults or k == "check_duality_gap"
        }
        reference = settings_of(proxqp.dense.QP(1, 0, 0).settings)
        for key, value in self._backend_settings.items():
            if key not in reference:
                raise UnknownNameError("ProxSuite setting", key, list(reference))
            default = reference[key]
            if isinstance(default, (bool, int, float)):
                check_setting("proxsuite", key, value, default)
        self.check_tolerance = 10.0 * float(self.settings.get("eps_abs", 1e-5))
        self._eps_rel = 10.0 * float(self.settings.get("eps_rel", 0.0))
        self._slots: dict[tuple[int, int], _Slot] = {}
        self._status = StatusTable(proxqp.QPSolverOutput, self.statuses)

    @classmethod
    def tolerance_settings(cls, tolerance: float) -> dict[str, Any] | None:
        """``eps_abs``/``eps_rel`` and the duality-gap tolerances (qpbenchmark's ProxQP)."""
        return {
            "eps_abs": tolerance,
            "eps_rel": 0.0,
            "eps_duality_gap_abs": tolerance,
            "eps_duality_gap_rel": 0.0,
        }

    def acceptance_terms(self) -> tuple[float, float, float]:
        """10 × ProxQP's primal criterion ``eps_abs + eps_rel·max(1, ‖b‖∞)``."""
        return self.check_tolerance, self._eps_rel, 1.0

    def reset(self) -> None:
        """Drop every persistent ProxQP object and the results carried for warm starts."""
        self._slots.clear()

    def caps(self, n: int, m: int) -> tuple[int, int]:
        """ProxQP's ``(max_iter, max_iter_in)`` for a QP of size (m, n): see ``time_limit``."""
        derived = proxqp_caps(float(self.settings["time_limit"]), n, m)
        return (
            int(self.settings.get("max_iter", derived[0])),
            int(self.settings.get("max_iter_in", derived[1])),
        )

    def _new(self, qp: VelocityQP) -> Any:
        backend = self._proxqp.dense.QP(qp.n, qp.m, 0, True)
        backend.settings.max_iter, backend.settings.max_iter_in = self.caps(qp.n, qp.m)
        for key, value in self._backend_settings.items():
            setattr(backend.settings, key, value)
        backend.settings.initial_guess = self._guess
        self.backend_call(backend.init, qp.P, None, qp.J, qp.b, None, None, None, qp.lb, qp.ub)
        s = backend.settings
        reset = self.settings["reset_proximal"]
        self._update_options = {
            "update_preconditioner": self.settings["update_preconditioner"],
            "rho": s.default_rho if reset else None,
            "mu_eq": s.default_mu_eq if reset else None,
            "mu_in": s.default_mu_in if reset else None,
        }
        return backend

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        """Solve ``qp`` with the persistent object of its size (see the class docstring)."""
        slot = reusable_slot(self._slots, qp, self._warm)
        call = self.backend_call
        set_up = slot is None
        seed = self._seed(qp, warm_start)
        if slot is None:
            slot = _Slot(self._new(qp), qp.W is None)
            if self._warm:
                self._slots[(qp.m, qp.n)] = slot
        elif seed is None:  # the common case: update and solve in one timed backend call
            H = None if qp.W is None and slot.identity_h else qp.P  # H = I stays as it is
            call(_update_and_solve, slot.backend, H, qp, self._update_options)
            slot.identity_h = qp.W is None
        else:
            H = None if qp.W is None and slot.identity_h else qp.P
            call(_update, slot.backend, H, qp, self._update_options)
            slot.identity_h = qp.W is None
        backend = slot.backend
        if seed is not None:
            backend.results.z = seed[2]
            call(backend.solve, seed[0], seed[1], None)
            backend.settings.initial_guess = self._guess  # solve(x, y, z) switched it
        elif set_up:
            call(backend.solve)

        res = backend.results
        info = res.info  # each binding access converts: read every field once
        raw_status = info.status
        result = SolveResult(
            u=res.x.copy(),  # views into ProxQP's workspace: the next solve overwrites them
            lam=res.y.copy(),
            status=self._status[raw_status],
            iterations=int(info.iter),
            z_box=res.z[-qp.n :].copy(),
            extras={
                "raw_status": raw_status,
                "initial_guess": "explicit warm_start" if seed is not None else self._guess_name,
                "set_up": set_up,
            },
        )
        slot.last = result
        return result

    @staticmethod
    def _seed(
        qp: VelocityQP, source: SolveResult | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        if source is None:
            return None
        x = seed_u(qp, source)
        if not np.all(np.isfinite(x)):
            return None
        lam, z = seed_multipliers(qp, source, x)
        return x, lam, z


def raw_calls(qps: Sequence[VelocityQP]) -> list[RawCall]:
    """The adapter's raw backend call(s), timed beside it by ``studies/bench_cycle.py``.

    ProxQP ``update`` + ``solve`` on a persistent dense QP, warm-started from the previous
    result, on inputs already in the library's format (prepared before timing), reading the
    answer the adapter reads; ``raw+conv`` (where listed) adds the conversion a direct user
    would write inside the loop.  Returns ``[(label, call(i))]``, ``call(i)`` solving
    ``qps[i]``.
    """
    from proxsuite import proxqp

    qp0 = qps[0]
    solver = proxqp.dense.QP(qp0.n, qp0.m, 0, True)
    solver.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
    solver.settings.check_duality_gap = True
    solver.init(np.eye(qp0.n), None, qp0.J, qp0.b, None, None, None, qp0.lb, qp0.ub)
    s = solver.settings
    proximal = {"rho": s.default_rho, "mu_eq": s.default_mu_eq, "mu_in": s.default_mu_in}

    def native(i: int) -> Any:
        qp = qps[i]
        box = {"l_box": qp.lb, "u_box": qp.ub}
        solver.update(A=qp.J, b=qp.b, **box, update_preconditioner=False, **proximal)
        solver.solve()
        res = solver.results
        return res.x, res.y, res.z, res.info.status

    return [("ProxQP update+solve", native)]
