"""Serial-chain kinematics compiled with numba: the kernels of :mod:`rr_toolkit.model.chain`.

Imported lazily (the first compiled kinematics call, or the chain's check against Pinocchio):
importing numba costs about 0.3 s, which the CLI must not pay at start-up.  ``cache=True``:
compiled once per install (:func:`rr_toolkit.core.compiled.jit`).  Pinocchio is the reference:
:class:`rr_toolkit.model.chain.SerialChain` holds every kernel equal to it at random
configurations before it is used, and tests/model/test_chain.py on every built-in robot.

A chain is one float64 array ``chain`` of ``WIDTH`` columns (built by
:meth:`rr_toolkit.model.chain.SerialChain.from_model`; column numbers in ``_chain_layout``; one
array, because each array argument adds about 0.1 µs to a compiled call's dispatch):

* rows ``j = 1 … nj−1``, one per Pinocchio joint: the placement's rotation in its parent
  (columns 0–8, row major), the joint's unit axis in its own frame (9–11), the placement's
  translation [m] (12–14: where the uncertain parameters live), the parent joint (15), the kind
  (16: ``REVOLUTE`` or ``PRISMATIC``) and the joint's index in θ (17);
* row ``nj`` (the frame row, ``F = chain[0, 15]``): the end-effector frame's placement on its
  parent joint, kind ``FIXED``;
* rows ``F + 1 + c``, one per parameter c: the body p whose axes it is expressed in (15), the
  axis j (16), for the regressor's column ``ω_p × R_p e_j``, and the row whose translation
  component j holds its value (17: a joint's row, or F).

Row 0 is the universe (identity; its column 15 holds F).  The kernels index arrays by these
numbers without bounds checks (as every kernel of :mod:`rr_toolkit.core.compiled`): callers pass
θ and u of length n and outputs of matching shapes.  Each returns whether θ (and u) were all
finite, so that the checked entry points test finiteness inside the call.
"""

from __future__ import annotations

import math

import numpy as np

from rr_toolkit.core.compiled import jit
from rr_toolkit.model._chain_layout import (
    AXIS,
    FIXED,
    KIND,
    PARENT,
    PRISMATIC,
    REVOLUTE,
    THETA,
    TRANSLATION,
)

__all__ = [
    "forward",
    "frame_jacobian",
    "jacobian_columns",
    "pose_jacobian",
    "poses",
    "position",
    "regressor",
    "regressor_checked",
    "regressor_columns",
    "write_parameters",
]


@jit
def forward(
    theta: np.ndarray, chain: np.ndarray, rotations: np.ndarray, origins: np.ndarray
) -> bool:
    """World poses of every joint frame (after its motion) and of the frame, in place.

    ``rotations`` (F + 1, 3, 3), ``origins`` (F + 1, 3): ``oMi = oMi[parent] · placement ·
    M_joint(θ)`` (revolute: ``R = c I + s [a]× + (1 − c) a aᵀ``; prismatic: ``p = θ a``).
    Returns False if a coordinate of θ is not finite (the poses are then not meaningful).
    """
    finite = True
    for i in range(theta.size):
        if not math.isfinite(theta[i]):
            finite = False
    for i in range(3):
        origins[0, i] = 0.0
        for k in range(3):
            rotations[0, i, k] = 1.0 if i == k else 0.0
    m = np.empty((3, 3))  # the joint's own motion M_joint(q), in the placement's frame
    for j in range(1, int(chain[0, PARENT]) + 1):
        par = int(chain[j, PARENT])
        kind = int(chain[j, KIND])
        q = theta[int(chain[j, THETA])] if kind != FIXED else 0.0
        ax, ay, az = chain[j, AXIS], chain[j, AXIS + 1], chain[j, AXIS + 2]
        s0 = s1 = s2 = 0.0
        if kind == REVOLUTE:
            c, s = math.cos(q), math.sin(q)
            t = 1.0 - c
            m[0, 0], m[0, 1], m[0, 2] = c + t * ax * ax, t * ax * ay - s * az, t * ax * az + s * ay
            m[1, 0], m[1, 1], m[1, 2] = t * ax * ay + s * az, c + t * ay * ay, t * ay * az - s * ax
            m[2, 0], m[2, 1], m[2, 2] = t * ax * az - s * ay, t * ay * az + s * ax, c + t * az * az
        else:
            for i in range(3):
                for k in range(3):
                    m[i, k] = 1.0 if i == k else 0.0
            if kind == PRISMATIC:
                s0, s1, s2 = q * ax, q * ay, q * az
        for i in range(3):
            # row i of the placement in world axes, R_par · R_pl, and the origin
            r0 = r1 = r2 = 0.0
            p = origins[par, i]
            for k in range(3):
                r = rotations[par, i, k]
                r0 += r * chain[j, 3 * k]
                r1 += r * chain[j, 3 * k + 1]
                r2 += r * chain[j, 3 * k + 2]
                p += r * chain[j, TRANSLATION + k]
            origins[j, i] = p + r0 * s0 + r1 * s1 + r2 * s2
            for k in range(3):
                rotations[j, i, k] = r0 * m[0, k] + r1 * m[1, k] + r2 * m[2, k]
    return finite


@jit
def poses(theta: np.ndarray, chain: np.ndarray) -> tuple[bool, np.ndarray, np.ndarray]:
    """:func:`forward` into fresh work arrays: ``(finite, rotations, origins)``."""
    rows = int(chain[0, PARENT]) + 1
    rotations = np.empty((rows, 3, 3))
    origins = np.empty((rows, 3))
    finite = forward(theta, chain, rotations, origins)
    return finite, rotations, origins


@jit
def position(theta: np.ndarray, chain: np.ndarray, out: np.ndarray) -> bool:
    """The frame's origin x(θ, a) [m] in the base frame into ``out`` (3,); False: θ not finite."""
    finite, _, origins = poses(theta, chain)
    frame = int(chain[0, PARENT])
    for i in range(3):
        out[i] = origins[frame, i]
    return finite


@jit
def jacobian_columns(
    chain: np.ndarray, rotations: np.ndarray, origins: np.ndarray, jac: np.ndarray
) -> None:
    """The frame's ``LOCAL_WORLD_ALIGNED`` Jacobian rows (``jac.shape[0]``: 3 or 6), in place.

    Joint ``k`` on the frame's support, axis ``z = R_k a_k`` in world axes: revolute
    ``[z × (x_f − p_k); z]``, prismatic ``[z; 0]``; every other column is zero.
    """
    frame = int(chain[0, PARENT])
    jac[:, :] = 0.0
    k = int(chain[frame, PARENT])
    while k > 0:
        col = int(chain[k, THETA])
        z0 = z1 = z2 = 0.0
        for i in range(3):
            z0 += rotations[k, 0, i] * chain[k, AXIS + i]
            z1 += rotations[k, 1, i] * chain[k, AXIS + i]
            z2 += rotations[k, 2, i] * chain[k, AXIS + i]
        if int(chain[k, KIND]) == REVOLUTE:
            dx = origins[frame, 0] - origins[k, 0]
            dy = origins[frame, 1] - origins[k, 1]
            dz = origins[frame, 2] - origins[k, 2]
            jac[0, col] = z1 * dz - z2 * dy
            jac[1, col] = z2 * dx - z0 * dz
            jac[2, col] = z0 * dy - z1 * dx
            if jac.shape[0] == 6:
                jac[3, col], jac[4, col], jac[5, col] = z0, z1, z2
        else:
            jac[0, col], jac[1, col], jac[2, col] = z0, z1, z2
        k = int(chain[k, PARENT])


@jit
def frame_jacobian(theta: np.ndarray, chain: np.ndarray, jac: np.ndarray) -> bool:
    """The frame Jacobian J(θ, a) into ``jac`` (3 or 6 rows, n columns); False: θ not finite."""
    finite, rotations, origins = poses(theta, chain)
    jacobian_columns(chain, rotations, origins, jac)
    return finite


@jit
def pose_jacobian(
    theta: np.ndarray, chain: np.ndarray, x: np.ndarray, rotation: np.ndarray, jac: np.ndarray
) -> bool:
    """Position (3,), rotation (3, 3) and Jacobian (3 or 6, n) of the frame, one pass."""
    finite, rotations, origins = poses(theta, chain)
    frame = int(chain[0, PARENT])
    for i in range(3):
        x[i] = origins[frame, i]
        for k in range(3):
            rotation[i, k] = rotations[frame, i, k]
    jacobian_columns(chain, rotations, origins, jac)
    return finite


@jit
def regressor_columns(
    u: np.ndarray, chain: np.ndarray, rotations: np.ndarray, out: np.ndarray
) -> bool:
    """Y(θ, u) into ``out`` (3 or 6 rows, l) from the poses of :func:`forward`.

    Column ``c`` (row ``F + 1 + c``: body p, axis j) is ``ω_p × (R_p e_j)``, ``ω_p`` the world
    angular velocity of body p under θ̇ = u (the sum of its revolute supports' ``z_k u_k``);
    the angular rows (``out`` of 6 rows) are zero.  False if u is not finite.
    """
    finite = True
    for i in range(u.size):
        if not math.isfinite(u[i]):
            finite = False
    frame = int(chain[0, PARENT])
    omega = np.zeros((frame, 3))
    for j in range(1, frame):
        par = int(chain[j, PARENT])
        if int(chain[j, KIND]) == REVOLUTE:
            speed = u[int(chain[j, THETA])]
            for i in range(3):
                z = 0.0
                for k in range(3):
                    z += rotations[j, i, k] * chain[j, AXIS + k]
                omega[j, i] = omega[par, i] + speed * z
        else:
            for i in range(3):
                omega[j, i] = omega[par, i]
    out[:, :] = 0.0
    for c in range(out.shape[1]):
        p = int(chain[frame + 1 + c, PARENT])
        a = int(chain[frame + 1 + c, KIND])
        w0, w1, w2 = omega[p, 0], omega[p, 1], omega[p, 2]
        e0, e1, e2 = rotations[p, 0, a], rotations[p, 1, a], rotations[p, 2, a]
        out[0, c] = w1 * e2 - w2 * e1
        out[1, c] = w2 * e0 - w0 * e2
        out[2, c] = w0 * e1 - w1 * e0
    return finite


@jit
def write_parameters(params: np.ndarray, chain: np.ndarray) -> None:
    """Write the parameter values a [m] into their placements' translations, in place."""
    frame = int(chain[0, PARENT])
    for c in range(params.size):
        row = chain[frame + 1 + c]
        chain[int(row[THETA]), TRANSLATION + int(row[KIND])] = params[c]


@jit
def regressor(theta: np.ndarray, u: np.ndarray, chain: np.ndarray, out: np.ndarray) -> bool:
    """Y(θ, u) (3 or 6 rows, l) into ``out``; False if θ or u is not finite."""
    finite, rotations, _ = poses(theta, chain)
    return regressor_columns(u, chain, rotations, out) and finite


@jit
def regressor_checked(
    theta: np.ndarray, u: np.ndarray, chain: np.ndarray, out: np.ndarray, n: int
) -> bool:
    """:func:`regressor`, False (``out`` untouched) unless θ and u have n entries each.

    The public ``Robot.regressor``'s call (``FastKinematics.regressor``): made strict
    (:func:`rr_toolkit.core.compiled.strict`), its dispatcher is the type check and this the
    length check.
    """
    if theta.size != n or u.size != n:
        return False
    return regressor(theta, u, chain, out)
