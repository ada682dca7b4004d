"""The JMPI/DLS baselines' compiled answer equals its NumPy reference (pinv, solve, certificate).

The reference is the baselines' former NumPy code: ``numpy.linalg.pinv(J) @ b`` (JMPI),
``Jᵀ numpy.linalg.solve(JJᵀ + μ²I, b)`` (DLS), ``VelocityQP.project``, and
:func:`rr_toolkit.qp.kernels.infeasibility_certificate` on ``[b − J u_raw, b − J u, b]``.

Tolerances: the Cholesky path with one refinement step has a forward error of about
``eps · κ(J)`` relative to ``‖u‖`` (as the SVD's), so on the random matrices below
(κ(J) ≤ 1e3 by construction) the two agree to ``1e-12 · ‖u‖∞``; with κ(J) = 1e4 (still on
the Cholesky path) to ``1e-10 · ‖u‖∞``.  A rank-deficient J takes the pinv path itself, so the
answer is the reference's bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from rr_toolkit.solvers import jmpi as jmpi_module

from rr_toolkit.qp.kernels import infeasibility_certificate
from rr_toolkit.qp.problem import VelocityQP
from rr_toolkit.qp.registry import get_solver
from rr_toolkit.qp.result import Status

SHAPES = [(3, 6), (3, 7), (6, 6), (6, 7)]
#: Relative agreement with the reference on well-conditioned J (κ ≤ 1e3; module docstring).
RTOL_WELL = 1e-12
#: Relative agreement with κ(J) = 1e4 (module docstring).
RTOL_ILL = 1e-10


def _matrix(rng: np.random.Generator, m: int, n: int, cond: float) -> np.ndarray:
    """A random m×n matrix with singular values from 1 down to 1/cond (log-spaced)."""
    left, _ = np.linalg.qr(rng.standard_normal((m, m)))
    right, _ = np.linalg.qr(rng.standard_normal((n, n)))
    sigma = np.zeros((m, n))
    np.fill_diagonal(sigma, np.logspace(0, -np.log10(cond), m))
    return left @ sigma @ right.T


def _qp(J: np.ndarray, b: np.ndarray, limit: float) -> VelocityQP:
    n = J.shape[1]
    return VelocityQP(J, b, np.full(n, -limit), np.full(n, limit))


def _reference(qp: VelocityQP, u_raw: np.ndarray, can_be_exact: bool) -> dict[str, object]:
    """The former NumPy ``baseline_result``: status (``None``: either, see below), extras."""
    u = qp.project(u_raw)
    outside = (u_raw < qp.lb) | (u_raw > qp.ub)
    residual = qp.equality_residual(u)
    certificate = None
    if can_be_exact and not outside.any() and residual <= jmpi_module.EXACT_TOL:
        status = Status.OPTIMAL
    else:
        candidates = [qp.b - qp.J @ u_raw, qp.b - qp.J @ u, qp.b.copy()]
        certificate = infeasibility_certificate(qp, candidates)
        status = Status.INFEASIBLE if certificate is not None else Status.INACCURATE
        if certificate is not None and infeasibility_certificate(qp, candidates[1:]) is None:
            status = None  # proved only along b − J u_raw, round-off here: either answer
    return {
        "u": u,
        "scale": max(1.0, float(np.max(np.abs(u_raw)))),
        "status": status,
        "clipped": int(outside.sum()),
        "clip_amount": float(np.max(np.abs(u - u_raw))),
        "raw_equality_residual": qp.equality_residual(u_raw),
        "infeasibility_certificate": certificate,
    }


def _proves_infeasibility(qp: VelocityQP, d: np.ndarray) -> bool:
    """``dᵀb > max_{u∈Ω} dᵀJu`` with the certificate's margin, d of unit length."""
    c = qp.J.T @ d
    support = float(np.sum(np.where(c > 0, c * qp.ub, np.where(c < 0, c * qp.lb, 0.0))))
    reach = float(d @ qp.b)
    unit = abs(float(np.linalg.norm(d)) - 1.0) <= 1e-12
    return unit and reach - support > 1e-9 * max(1.0, abs(reach))


def _assert_matches(
    qp: VelocityQP, result: object, expected: dict[str, object], rtol: float
) -> None:
    u = expected["u"]
    assert isinstance(u, np.ndarray)
    scale = float(expected["scale"])  # type: ignore[arg-type]  # ‖u_raw‖∞ ≥ ‖u‖∞, ≥ 1
    np.testing.assert_allclose(result.u, u, rtol=0, atol=rtol * scale)  # type: ignore[attr-defined]
    status = result.status  # type: ignore[attr-defined]
    if expected["status"] is None:
        assert status in (Status.INFEASIBLE, Status.INACCURATE)
    else:
        assert status is expected["status"]
    extras = result.extras  # type: ignore[attr-defined]
    assert extras["clipped"] == expected["clipped"]
    assert extras["clip_amount"] == pytest.approx(expected["clip_amount"], abs=rtol * scale)
    # The first candidate, b − J u_raw, is round-off when J u_raw = b: whether it proves
    # infeasibility, and which candidate does first, is then chance, in the reference too
    # (status None above); every proof given is checked instead of compared.
    proof = extras["infeasibility_certificate"]
    assert (proof is not None) == (status is Status.INFEASIBLE)
    assert proof is None or _proves_infeasibility(qp, proof)


@pytest.mark.parametrize(("m", "n"), SHAPES)
@pytest.mark.parametrize("limit", [10.0, 0.3, 0.01])  # box inactive, active, infeasible
def test_jmpi_equals_pinv_on_random_full_rank_j(m: int, n: int, limit: float) -> None:
    rng = np.random.default_rng(100 * m + n)
    solver = get_solver("jmpi")
    for cond in (1.0, 10.0, 1e3):
        J = _matrix(rng, m, n, cond)
        qp = _qp(J, rng.uniform(-0.5, 0.5, m), limit)
        expected = _reference(qp, np.linalg.pinv(J) @ qp.b, can_be_exact=True)
        _assert_matches(qp, solver.solve(qp), expected, RTOL_WELL)


def test_the_three_statuses_are_all_exercised() -> None:
    """The cases above are not all one status (the test could not fail otherwise)."""
    seen = set()
    for m, n in SHAPES:
        rng = np.random.default_rng(100 * m + n)  # the same draws as the test above
        for limit in (10.0, 0.3, 0.01):
            for cond in (1.0, 10.0, 1e3):
                qp = _qp(_matrix(rng, m, n, cond), rng.uniform(-0.5, 0.5, m), limit)
                seen.add(get_solver("jmpi").solve(qp).status)
    assert seen == {Status.OPTIMAL, Status.INACCURATE, Status.INFEASIBLE}


@pytest.mark.parametrize(("m", "n"), SHAPES)
def test_jmpi_equals_pinv_near_rank_loss(m: int, n: int) -> None:
    rng = np.random.default_rng(7 * m + n)
    J = _matrix(rng, m, n, 1e4)
    qp = _qp(J, rng.uniform(-0.5, 0.5, m), 1e6)
    expected = _reference(qp, np.linalg.pinv(J) @ qp.b, can_be_exact=True)
    _assert_matches(qp, get_solver("jmpi").solve(qp), expected, RTOL_ILL)


@pytest.mark.parametrize(("m", "n"), SHAPES)
@pytest.mark.parametrize("reachable", [True, False])
def test_jmpi_on_rank_deficient_j_is_pinv_with_its_cut_off(m: int, n: int, reachable: bool) -> None:
    rng = np.random.default_rng(11 * m + n)
    J = rng.standard_normal((m, n))
    J[-1] = 2.0 * J[0]  # rank m − 1: JJᵀ singular, the Cholesky path refuses it
    b = J @ rng.uniform(-0.2, 0.2, n) if reachable else rng.uniform(-0.5, 0.5, m)
    qp = _qp(J, b, 0.5)
    u_raw = np.empty(n)
    checks = jmpi_module.answer(qp, 0.0, True, u_raw, np.empty(n), np.empty(m))
    assert checks[0] is False  # refused: pinv runs
    result = get_solver("jmpi").solve(qp)
    _assert_matches(qp, result, _reference(qp, np.linalg.pinv(J) @ b, can_be_exact=True), 0.0)
    assert (result.status is Status.OPTIMAL) == reachable  # J J⁺ b = b only if b ∈ range(J)


@pytest.mark.parametrize(("m", "n"), SHAPES)
@pytest.mark.parametrize("damping", [0.05, 0.5, 0.0])
def test_dls_equals_the_linear_solve(m: int, n: int, damping: float) -> None:
    rng = np.random.default_rng(13 * m + n)
    solver = get_solver("dls", damping=damping)
    for cond, limit in ((1.0, 10.0), (30.0, 0.3), (1e3, 0.01)):
        J = _matrix(rng, m, n, cond)
        qp = _qp(J, rng.uniform(-0.5, 0.5, m), limit)
        if damping == 0.0:  # the solve of JJᵀ would lose κ(J)² · eps itself: pinv is exact
            u_raw = np.linalg.pinv(J) @ qp.b
        else:  # κ(JJᵀ + μ²I) ≤ (1 + μ²) / μ² ≤ 401 here
            u_raw = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(m), qp.b)
        expected = _reference(qp, u_raw, can_be_exact=damping == 0)
        result = solver.solve(qp)
        _assert_matches(qp, result, expected, RTOL_WELL)
        assert result.extras["damping"] == damping


def test_dls_without_damping_on_singular_jjt_is_an_error() -> None:
    J = np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    result = get_solver("dls", damping=0.0).solve(_qp(J, np.array([1.0, 2.0]), 5.0))
    assert result.status is Status.ERROR
    assert "singular" in result.extras["reason"]


def test_baseline_result_keeps_its_contract() -> None:
    """The public helper (a given u_raw) gives the reference's status and extras."""
    rng = np.random.default_rng(3)
    J = _matrix(rng, 3, 6, 10.0)
    qp = _qp(J, rng.uniform(-0.5, 0.5, 3), 0.3)
    u_raw = rng.uniform(-1.0, 1.0, 6)
    for exact in (True, False):
        result = jmpi_module.baseline_result(qp, u_raw, exact, tag=1)
        _assert_matches(qp, result, _reference(qp, u_raw, exact), 0.0)
        assert result.extras["tag"] == 1 and result.lam is None
