"""The solver contract: the :class:`Solver` protocol and :class:`BaseSolver`, timed and checked.

Every solver — built-in or third-party — subclasses :class:`BaseSolver` and implements
:meth:`BaseSolver._solve`; :meth:`BaseSolver.solve` times the whole call, turns a backend's
exception (:class:`BackendFailure`) into status ``ERROR``, demotes an ``OPTIMAL`` answer that
fails the QP's own checks, and refuses a malformed result.  Settings are checked where a solver
is built, by the rules of :mod:`rr_toolkit.qp.solver_settings` (a setting's type from its
default's, its range from its name).  :data:`CONTRACT` lists the members the registry
(:mod:`rr_toolkit.qp.registry`) requires of a registered class.
"""

from __future__ import annotations

import importlib.util
import math
import signal
import sys
import threading
from collections.abc import Callable, Mapping
from time import perf_counter
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from rr_toolkit.core._validation import FLOAT64, contiguous
from rr_toolkit.core.compiled import compiled
from rr_toolkit.core.errors import RRToolkitError, UnknownNameError
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.result import MalformedResultError, SolveResult, Status, malformed
from rr_toolkit.qp.solver_settings import check_numeric_name, check_setting

__all__ = [
    "CONTRACT",
    "SOLVER_ERROR",
    "BackendFailure",
    "BaseSolver",
    "Solver",
]


@runtime_checkable
class Solver(Protocol):
    """Every member the controller, the studies and the tests rely on (the solver contract).

    :class:`BaseSolver` implements all of them but :meth:`BaseSolver._solve`; a registered
    solver class must subclass it (checked when its entry point is loaded), so the timing
    contract and the answer checks of :meth:`BaseSolver.solve` hold for plugins too.

    * ``name`` — the registry name (set by :func:`get_solver`); ``description``, ``requires``
      (import names of the backend), ``install`` (the command that installs it),
      ``defaults`` (every accepted setting and its default), ``continuous`` (a dynamical
      system whose state is the command: the RNN in track use), ``always_answers`` (a method
      with a command even for an infeasible QP: the JMPI/DLS baselines);
    * ``settings`` — the instance's settings; ``settings_label()`` — them as ``k=v;...``;
    * ``missing_backend()`` — the first backend module not importable, or ``None``;
    * ``tolerance_settings(tol)`` — this solver's own settings that make it solve to ``tol``
      (qpbenchmark's tiers 1e-3/1e-6/1e-9), or ``None`` if it has no tolerance setting;
    * ``acceptance_tolerance(qp)`` — the equality residual and box violation an OPTIMAL answer
      may have on ``qp`` (derived from the solver's tolerance settings);
    * ``solve(qp, warm_start)`` → :class:`SolveResult`; ``warm_start`` is a previous result
      whose ``u``/``lam`` seed the solve; with ``None`` a persistent solver warm-starts from
      its own previous call when its ``warm_start`` setting is on; ``reset()`` forgets all
      carried state (RNN state, backend objects, previous active sets).
    """

    name: str
    description: str
    requires: tuple[str, ...]
    install: str
    defaults: Mapping[str, Any]
    continuous: bool
    always_answers: bool
    settings: dict[str, Any]

    def settings_label(self) -> str:
        """Settings as ``key=value;...``."""
        ...

    @classmethod
    def missing_backend(cls) -> str | None:
        """The first backend module that is not importable, or ``None``."""
        ...

    @classmethod
    def tolerance_settings(cls, tolerance: float) -> dict[str, Any] | None:
        """Settings that make the solver solve to ``tolerance``; ``None`` if it has none."""
        ...

    def acceptance_tolerance(self, qp: VelocityQP) -> float:
        """Largest equality residual / box violation an OPTIMAL answer may have."""
        ...

    def solve(self, qp: VelocityQP, warm_start: SolveResult | None = None) -> SolveResult:
        """Solve ``qp``."""
        ...

    def reset(self) -> None:
        """Forget carried state."""
        ...


#: Members a registered solver class must provide (see :class:`Solver`).
CONTRACT = (
    "description",
    "requires",
    "install",
    "defaults",
    "continuous",
    "always_answers",
    "settings_label",
    "missing_backend",
    "tolerance_settings",
    "acceptance_tolerance",
    "solve",
    "reset",
)


#: ``extras`` key of a result whose solver misbehaved (a malformed result, ``SystemExit`` or a
#: ``KeyboardInterrupt`` without Ctrl-C raised inside it): the reason; status ``ERROR``.  The
#: controller counts such cycles in ``solver_error_count``.
SOLVER_ERROR = "solver_error"


class _SigintWatch:
    """Counts SIGINTs delivered to the process, chaining to Python's own handler.

    Installed once (from the main thread, only while SIGINT has Python's default handler) by
    the first solver built.  A ``KeyboardInterrupt`` raised inside a solve while the count did
    not move was raised by the solver's code, not by the user's Ctrl-C: it becomes status
    ``ERROR``.  Without the watch (another handler installed, or built off the main thread) a
    ``KeyboardInterrupt`` is always taken as the user's and stops the run.
    """

    count = 0
    installed = False

    @classmethod
    def install(cls) -> None:
        if cls.installed or threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
            return
        signal.signal(signal.SIGINT, cls._handle)
        cls.installed = True

    @classmethod
    def _handle(cls, signum: int, frame: Any) -> None:
        cls.count += 1
        signal.default_int_handler(signum, frame)

    @classmethod
    def watching(cls) -> bool:
        """Whether SIGINTs are being counted right now (the watch is the active handler)."""
        return cls.installed and signal.getsignal(signal.SIGINT) == cls._handle


class BackendFailure(RRToolkitError):
    """An exception raised inside a backend call (:meth:`BaseSolver.backend_call`).

    :meth:`BaseSolver.solve` turns it into a result with status ``ERROR`` and the message in
    ``extras["exception"]``: a backend that fails on a QP is an outcome, not a crash.  An
    exception anywhere else in an adapter is a bug and propagates.
    """


#: Module prefix of the toolkit's own adapters (the only ones ``trusted_results`` applies to).
_BUILT_IN_ADAPTERS = "rr_toolkit.solvers."


def _shaped_u(result: Any, n: int) -> bool:
    """``result`` is a SolveResult whose u is a C-contiguous float64 vector of shape (n,)."""
    if type(result) is not SolveResult:
        return False
    u = result.u
    return type(u) is np.ndarray and u.dtype is FLOAT64 and u.shape == (n,) and u.flags.carray


def _answer_check_loop(
    J: np.ndarray,
    u: np.ndarray,
    b: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    a: float,
    r: float,
    floor: float,
) -> tuple[float, float, float]:
    """``(‖J u − b‖∞, box violation, a + r · max(floor, ‖b‖∞))`` in one pass (NaN propagates).

    The residuals of :func:`~rr_toolkit.core.compiled.residuals_reference` and the acceptance
    tolerance of :meth:`BaseSolver.acceptance_terms`.
    """
    m, n = J.shape
    eq = b_inf = 0.0
    for i in range(m):
        s = -b[i]
        for j in range(n):
            s += J[i, j] * u[j]
        if not abs(s) <= eq:
            eq = abs(s)
        if not abs(b[i]) <= b_inf:
            b_inf = abs(b[i])
    box = 0.0
    for j in range(n):
        below = lb[j] - u[j]
        above = u[j] - ub[j]
        if not below <= box:
            box = below
        if not above <= box:
            box = above
    return eq, box, a + r * max(floor, b_inf)


class _LazyAnswerCheck:
    """The compiled :func:`_answer_check_loop`, put on the class at first access."""

    def __get__(self, instance: object, owner: type) -> Callable[..., Any]:
        fn = compiled("solver_answer_check", _answer_check_loop)
        BaseSolver._answer_check = staticmethod(fn)  # type: ignore[assignment]
        return fn


class BaseSolver:
    """The base class of every solver: the contract of :class:`Solver`, timed and checked.

    An adapter implements :meth:`_solve` (and usually ``reset``); :meth:`solve` wraps it:

    * it times the whole call (``SolveResult.solve_time_s``, the timing contract of
      :class:`SolveResult`); the adapter times its backend calls with :meth:`backend_call`
      (or sets ``backend_time_s`` itself for the toolkit's own kernels);
    * an exception inside :meth:`backend_call` becomes status ``ERROR`` (message in
      ``extras["exception"]``);
    * an ``OPTIMAL`` answer must pass the QP's own checks (finite u, equality residual and box
      violation ≤ :meth:`acceptance_tolerance`); otherwise the status becomes ``ERROR`` with
      the reason in ``extras["check_failed"]``;
    * a result that is not well formed (:func:`~rr_toolkit.qp.result.malformed`: a status that is
      not a :class:`Status` member, u not a float64 vector of shape (n,), ...), a
      ``MalformedResultError`` raised while building one, ``SystemExit``, or a
      ``KeyboardInterrupt`` raised by the solver's own code (not the user's Ctrl-C, see
      :class:`_SigintWatch`) becomes status ``ERROR`` with the reason in
      ``extras["solver_error"]`` (:data:`SOLVER_ERROR`; the controller counts it);
    * ``print()`` inside :meth:`_solve` writes to stderr: stdout carries a run's summary.

    A plugin's :meth:`validate` raising anything but an rr-toolkit error is one
    :class:`RRToolkitError` naming the solver.

    Class attributes: ``defaults`` (every accepted setting and its default; values are checked
    against the default's type by :func:`check_setting`, and :meth:`validate` adds an
    adapter's own range checks), ``requires`` (import names of the backend), ``install`` (the
    pip command), ``description``, ``check_tolerance`` (the default acceptance tolerance,
    relative to ``1 + ‖b‖∞``).  ``passthrough = True`` forwards settings not in ``defaults`` to
    the backend; the adapter then validates them in :meth:`validate` (by default: finite
    numbers, tolerances >= 0).
    """

    name: ClassVar[str] = ""
    description: ClassVar[str] = ""
    requires: ClassVar[tuple[str, ...]] = ()
    install: ClassVar[str] = ""
    defaults: ClassVar[Mapping[str, Any]] = {}
    passthrough: ClassVar[bool] = False
    #: Acceptance tolerance of an OPTIMAL answer (equality residual and box violation),
    #: relative to ``1 + ‖b‖∞`` (resp. ``1 + max |finite bound|``).  Adapters of iterative
    #: backends derive theirs from their tolerance settings in ``__init__``.
    check_tolerance: float = 1e-6
    #: True for a solver that is a dynamical system whose state *is* the command (the RNN in
    #: track use): the controller applies its u every period and never substitutes a fallback,
    #: and scenarios hand it their ε and control period.  Instances may override it.
    continuous: bool = False
    #: True for a method that always produces a command, even when the QP is infeasible (the
    #: JMPI/DLS baselines clip their answer to Ω): the controller applies it as published
    #: unless ``ControllerConfig.fallback_for_baselines`` puts it behind the fallback policy.
    always_answers: bool = False

    #: Declared ``True`` by the toolkit's own adapters (modules under ``rr_toolkit.solvers``),
    #: whose results are built well formed by their code: :meth:`solve` then checks only the
    #: answer's u (a float64 vector of shape (n,)), not the whole of :func:`malformed`.  Not
    #: inherited, and ignored outside the toolkit: a plugin's results are always checked.
    trusted_results: ClassVar[bool] = False

    #: Whether :meth:`acceptance_tolerance` is this base class's (then the answer check takes
    #: :meth:`acceptance_terms` into its one compiled pass instead of calling it); per subclass.
    _relative_tolerance: ClassVar[bool] = True
    #: ``trusted_results`` as it applies to this very class (declared here, a built-in).
    _trusted: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls._relative_tolerance = cls.acceptance_tolerance is BaseSolver.acceptance_tolerance
        cls._trusted = cls.__dict__.get("trusted_results") is True and cls.__module__.startswith(
            _BUILT_IN_ADAPTERS
        )

    def __init__(self, **settings: Any) -> None:
        label = self.name or type(self).__name__
        unknown = set(settings) - set(self.defaults)
        if unknown and not self.passthrough:
            raise UnknownNameError(
                f"setting of solver {label!r}", sorted(unknown)[0], self.defaults
            )
        for key, value in settings.items():
            if key in self.defaults:
                check_setting(label, key, value, self.defaults[key])
            else:
                check_numeric_name(label, key, value)
        self.settings: dict[str, Any] = {**self.defaults, **settings}
        self._backend_s = 0.0
        _SigintWatch.install()
        try:
            self.validate()
        except RRToolkitError:
            raise
        except (Exception, SystemExit) as exc:  # noqa: BLE001 - a plugin's bug, one clear line
            raise RRToolkitError(
                f"solver {label!r} could not be built: its validate() raised "
                f"{type(exc).__name__}: {exc}"
            ) from exc

    def validate(self) -> None:
        """Adapter-specific checks of ``self.settings`` (raise :class:`InvalidInputError`)."""

    @classmethod
    def missing_backend(cls) -> str | None:
        """Name of the first backend module that is not importable, or ``None``."""
        for module in cls.requires:
            if importlib.util.find_spec(module) is None:
                return module
        return None

    @classmethod
    def tolerance_settings(cls, tolerance: float) -> dict[str, Any] | None:
        """Settings that make this solver solve to ``tolerance`` (default: none exist)."""
        del tolerance
        return None

    def acceptance_terms(self) -> tuple[float, float, float]:
        """``(a, r, floor)``: :meth:`acceptance_tolerance` is ``a + r · max(floor, ‖b‖∞)``.

        By default ``(check_tolerance, check_tolerance, 0)``: ``check_tolerance · (1 + ‖b‖∞)``.
        An adapter whose tolerance has this form overrides this method (not
        :meth:`acceptance_tolerance`), so the answer check computes it in its compiled pass.
        """
        return self.check_tolerance, self.check_tolerance, 0.0

    def acceptance_tolerance(self, qp: VelocityQP) -> float:
        """The residual an OPTIMAL answer may have: ``a + r · max(floor, ‖b‖∞)`` (acceptance_terms).

        The default is ``check_tolerance · (1 + ‖b‖∞)``.
        """
        a, r, floor = self.acceptance_terms()
        return a + r * max(floor, max(map(abs, qp.b.tolist())))

    def settings_label(self) -> str:
        """Settings as a compact ``key=value;...`` string for CSV columns."""
        return ";".join(f"{k}={v}" for k, v in sorted(self.settings.items()))

    def reset(self) -> None:
        """Forget carried state (default: nothing carried)."""

    # --------------------------------------------------------------------------- the call
    def backend_call(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """Call the backend library's ``fn``; time it into ``backend_time_s``.

        An exception raised by ``fn`` is re-raised as :class:`BackendFailure` (→ status ERROR).
        """
        t0 = perf_counter()
        try:
            return fn(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - a backend failure is an outcome (status error)
            raise BackendFailure(f"{type(exc).__name__}: {exc}") from exc
        finally:
            self._backend_s += perf_counter() - t0

    def solve(self, qp: VelocityQP, warm_start: SolveResult | None = None) -> SolveResult:
        """Solve ``qp``: :meth:`_solve`, timed and checked (see the class docstring)."""
        start = perf_counter()
        self._backend_s = 0.0
        sigints = _SigintWatch.count
        stdout = sys.stdout
        sys.stdout = sys.stderr  # a solver's print() never reaches stdout (the run's summary)
        try:
            result: Any = self._solve(qp, warm_start)
        except BackendFailure as exc:
            result = SolveResult.failed(qp.n, Status.ERROR, exception=str(exc))
            self.reset()  # a backend that raised may hold a broken state: start afresh
        except MalformedResultError as exc:  # the adapter built a SolveResult it cannot be
            result = self._aborted(qp, str(exc))
        except SystemExit as exc:
            result = self._aborted(qp, f"SystemExit({exc.code!r}) raised inside solve()")
        except KeyboardInterrupt:
            if _SigintWatch.count != sigints or not _SigintWatch.watching():
                raise  # the user's Ctrl-C (or it cannot be told apart): the run stops
            result = self._aborted(qp, "KeyboardInterrupt raised inside solve() without Ctrl-C")
        finally:
            sys.stdout = stdout
        if self._trusted and _shaped_u(result, qp.n):
            defect = None  # a built-in adapter's result: only its u needed checking
        else:
            defect = malformed(result, qp.n, qp.m)
            if defect is None:  # a strided u or λ would compile the answer check anew
                result.u = contiguous(result.u)
                if result.lam is not None:
                    result.lam = contiguous(result.lam)
        if defect is not None:
            result = SolveResult.failed(qp.n, Status.ERROR, **{SOLVER_ERROR: defect})
        elif result.status is Status.OPTIMAL:
            failure = self._check(qp, result)
            if failure is not None:
                result.status = Status.ERROR
                result.extras["check_failed"] = failure
        if self._backend_s > 0.0:
            result.backend_time_s = self._backend_s
        result.solve_time_s = perf_counter() - start
        return result

    def _aborted(self, qp: VelocityQP, reason: str) -> SolveResult:
        """Status ERROR for a solve that raised SystemExit / KeyboardInterrupt; state dropped."""
        self.reset()
        return SolveResult.failed(qp.n, Status.ERROR, **{SOLVER_ERROR: reason})

    def _check(self, qp: VelocityQP, result: SolveResult) -> str | None:
        """Why an OPTIMAL answer fails the QP's checks, or ``None`` if it passes.

        The residuals it computes are kept in ``result.residuals`` (the controller reuses them).
        """
        u = result.u
        if u.shape != (qp.n,):
            return f"u has shape {u.shape}, the QP has n = {qp.n}"
        if self._relative_tolerance and "acceptance_tolerance" not in self.__dict__:
            # the base formula: the tolerance from ‖b‖∞ in the same compiled pass
            a, r, floor = self.acceptance_terms()
            eq, box, tol = self._answer_check(qp.J, u, qp.b, qp.lb, qp.ub, a, r, floor)
        else:
            eq, box, _ = qp._residuals(qp.J, u, qp.b, qp.lb, qp.ub)  # u's shape checked above
            tol = self.acceptance_tolerance(qp)
        result.residuals = (eq, box)
        if eq <= tol and box <= tol:  # the common case (False for NaN too)
            return None
        if not (math.isfinite(eq) and math.isfinite(box)):
            return "u is not finite"
        if eq > tol:
            return f"equality residual {eq:.3g} > acceptance tolerance {tol:.3g}"
        if box > tol and box > tol * (1.0 + qp.bound_scale()):
            return f"box violation {box:.3g} > acceptance tolerance {tol:.3g}"
        return None

    #: :func:`_answer_check_loop`, compiled on first use (then a plain static attribute).
    _answer_check = _LazyAnswerCheck()

    def _solve(self, qp: VelocityQP, warm_start: SolveResult | None) -> SolveResult:
        """The adapter's solve (every subclass implements it)."""
        raise NotImplementedError(f"{type(self).__name__} does not implement _solve()")
