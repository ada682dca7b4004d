"""A robot's home pose θ(0): the documented default start of every run that gives none.

Rule, in order:

1. ``registered``: a registered robot whose
   :class:`~rr_toolkit.model.definition.RobotDefinition` gives ``default_theta``
   (the JACO2's is the chapter's [0.5, 0, 1.5, 0, 0, 0] rad).
2. ``srdf:<state>``: the first ``<group_state>`` of the SRDF shipped with the URDF (same stem,
   beside it or in ``../srdf/``, example-robot-data's layout) that names every joint of the arm,
   lies inside the angle limits shrunk by :data:`LIMIT_MARGIN` of each range, and is far from a
   singularity: the smallest singular value of J_s at least :data:`SRDF_MIN_SIGMA`.  A state such
   as xArm7's ``home`` (all zero, the arm straight up) is singular and skipped.
3. ``manipulability search``: the θ inside the shrunk limits, within [−π, π], that
   maximises :func:`manipulability_score`, found by a seeded search (:data:`SEARCH_STARTS`
   uniform draws, then Nelder-Mead from the :data:`SEARCH_REFINED` best, on a sine
   parametrisation that keeps every joint inside its range), rounded to 1e-4 rad.  It is
   deterministic and cached per URDF digest (with the frame and locked joints) in
   ``$XDG_CACHE_HOME/rr-toolkit/home_pose/`` (default ``~/.cache``); the cache is written
   atomically, and an unreadable or malformed entry is ignored and rewritten.

The score is Yoshikawa's manipulability of the dimensionless task Jacobian, in logarithms:
Σ log σ_i(J_s) = ½ log det(J_s J_sᵀ), with J_s = [J_v / L; J_ω] (n ≥ 6, so the pose task is
well conditioned too) or J_v / L (n < 6), L the arm's reach (:func:`reach_m`).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from rr_toolkit.model.definition import Limits

if TYPE_CHECKING:
    import pinocchio as pin

__all__ = [
    "Arm",
    "HomePose",
    "LIMIT_MARGIN",
    "SRDF_MIN_SIGMA",
    "scaled_jacobian",
    "home_pose",
    "home_pose_cache_dir",
    "manipulability_score",
    "reach_m",
    "srdf_states",
]

#: Fraction of each joint's angle range kept free at both ends of the home pose's box.
LIMIT_MARGIN = 0.15
#: An SRDF state is taken only if the smallest singular value of its dimensionless task
#: Jacobian J_s (:func:`scaled_jacobian`) is at least this: 0.05 is 5 % of the reach per radian
#: along the weakest task direction (the searched homes of UR5/UR10/xArm7 have 0.2-0.4).
SRDF_MIN_SIGMA = 0.05
#: Uniform draws of the manipulability search, and how many of the best are refined.
SEARCH_STARTS = 96
SEARCH_REFINED = 3
#: Version of the search, part of the cache key (bump it when the rule changes).
_SEARCH_VERSION = 2


class Arm(Protocol):
    """What the home pose reads of a robot: a :class:`~rr_toolkit.model.robot.Robot` is one.

    Declared here, not imported, so that the robot can ask for its home pose while it is built
    without this module depending on it.
    """

    n: int
    frame: str
    joint_limits: Limits

    @property
    def joint_names(self) -> list[str]:
        """Names of the n joints, in θ's order."""
        ...

    @property
    def pinocchio_model(self) -> pin.Model:
        """The nominal Pinocchio model (its placements: the URDF's)."""
        ...

    @property
    def frame_id(self) -> int:
        """Pinocchio index of the end-effector frame."""
        ...

    def frame_jacobian(self, theta: np.ndarray) -> np.ndarray:
        """(6, n) frame Jacobian [J_v; J_ω] in world-aligned axes at ``theta``."""
        ...


@dataclass(frozen=True)
class HomePose:
    """A home pose: the angles [rad] and how they were chosen (see the module's rule)."""

    theta: tuple[float, ...]
    source: str


def reach_m(robot: Arm) -> float:
    """The arm's reach L [m]: the sum of the joint-to-joint and last-joint-to-frame distances.

    An upper bound on the distance from the first joint to the end effector (its nominal
    placements), the length the robot-relative scenarios are sized by.
    """
    model, frame_id = robot.pinocchio_model, robot.frame_id
    joint = int(model.frames[frame_id].parentJoint)
    total = float(np.linalg.norm(model.frames[frame_id].placement.translation))
    while joint > 1:
        total += float(np.linalg.norm(model.jointPlacements[joint].translation))
        joint = int(model.parents[joint])
    return total


def scaled_jacobian(robot: Arm, theta: np.ndarray, length_m: float | None = None) -> np.ndarray:
    """J_s = [J_v / L; J_ω] (n ≥ 6) or J_v / L (n < 6) at ``theta``: dimensionless [1/rad]."""
    length = reach_m(robot) if length_m is None else length_m
    jac = np.reshape(robot.frame_jacobian(theta), (6, robot.n))
    return np.vstack([jac[:3] / length, jac[3:]]) if robot.n >= 6 else jac[:3] / length


def manipulability_score(robot: Arm, theta: np.ndarray, length_m: float | None = None) -> float:
    """Σ log σ_i of the dimensionless task Jacobian at ``theta`` (−inf if singular).

    The sum runs over its min(m, n) singular values: ½ log det(J_s J_sᵀ) when m ≤ n.
    """
    sigma = np.linalg.svd(scaled_jacobian(robot, theta, length_m), compute_uv=False)
    if sigma.size == 0:
        return 0.0
    return float(np.sum(np.log(sigma))) if sigma[-1] > 0 else -math.inf


def _shrunk(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Finite ranges shrunk by LIMIT_MARGIN of their span at both ends (infinite ones kept)."""
    span = np.where(np.isfinite(upper - lower), np.maximum(upper - lower, 0.0), 0.0)
    return lower + LIMIT_MARGIN * span, upper - LIMIT_MARGIN * span


def _box(robot: Arm) -> tuple[np.ndarray, np.ndarray]:
    """The search box: the shrunk angle limits within [−π, π] (continuous joints: [−π, π])."""
    lower, upper = _shrunk(robot.joint_limits.lower, robot.joint_limits.upper)
    return np.maximum(lower, -math.pi), np.minimum(upper, math.pi)


def srdf_states(urdf: Path) -> list[tuple[str, dict[str, float]]]:
    """The ``group_state``s of the SRDF shipped with ``urdf``: ``[(name, {joint: value})]``.

    The SRDF has the URDF's stem and sits beside it or in ``../srdf/``; none (or an unreadable
    one): ``[]``.
    """
    for candidate in (urdf.with_suffix(".srdf"), urdf.parent.parent / "srdf" / f"{urdf.stem}.srdf"):
        if candidate.is_file():
            try:
                root = ElementTree.parse(candidate).getroot()
            except ElementTree.ParseError:
                return []
            states = []
            for state in root.iter("group_state"):
                values: dict[str, float] = {}
                for joint in state.iter("joint"):
                    try:
                        values[str(joint.get("name"))] = float(str(joint.get("value")))
                    except ValueError:
                        continue
                states.append((str(state.get("name")), values))
            return states
    return []


def _from_srdf(robot: Arm, urdf: Path, length: float) -> HomePose | None:
    lower, upper = _shrunk(robot.joint_limits.lower, robot.joint_limits.upper)
    for name, values in srdf_states(urdf):
        if not all(joint in values for joint in robot.joint_names):
            continue
        theta = np.array([values[joint] for joint in robot.joint_names])
        inside = bool(np.all(theta >= lower) and np.all(theta <= upper))
        sigma = np.linalg.svd(scaled_jacobian(robot, theta, length), compute_uv=False)
        if inside and sigma.size and sigma[-1] >= SRDF_MIN_SIGMA:
            return HomePose(tuple(theta.tolist()), f"srdf:{name}")
    return None


def _search(robot: Arm, length: float) -> tuple[float, ...]:
    """The seeded manipulability search (deterministic: seed 0, fixed iteration counts)."""
    from scipy.optimize import minimize

    if robot.n == 0:
        return ()
    lower, upper = _box(robot)
    mid, half = 0.5 * (lower + upper), 0.5 * (upper - lower)

    def angles(z: np.ndarray) -> np.ndarray:
        return np.asarray(mid + half * np.sin(z))

    def cost(z: np.ndarray) -> float:
        score = manipulability_score(robot, angles(z), length)
        return -score if math.isfinite(score) else 1e6

    rng = np.random.default_rng(0)
    starts = rng.uniform(-math.pi / 2, math.pi / 2, size=(SEARCH_STARTS, robot.n))
    ranked = sorted(starts, key=cost)[:SEARCH_REFINED]
    best = min(
        (
            minimize(cost, z, method="Nelder-Mead", options={"maxiter": 300 * robot.n}).x
            for z in ranked
        ),
        key=cost,
    )
    return tuple(round(float(v), 4) for v in angles(best))


def home_pose_cache_dir() -> Path:
    """Where searched home poses are cached: ``$XDG_CACHE_HOME/rr-toolkit/home_pose``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "rr-toolkit" / "home_pose"


def _cache_key(urdf: Path, frame: str, locked_joints: tuple[str, ...]) -> str:
    digest = hashlib.sha256(urdf.read_bytes())
    digest.update(json.dumps([frame, list(locked_joints), _SEARCH_VERSION]).encode())
    return digest.hexdigest()


def _read_cache(path: Path, robot: Arm) -> tuple[float, ...] | None:
    """A cached θ (n finite angles inside the joint limits), else ``None``.

    ``None`` for a missing, unreadable, malformed or out-of-range entry.
    """
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        theta = tuple(float(v) for v in data["theta_rad"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if len(theta) != robot.n or not all(math.isfinite(v) for v in theta):
        return None
    limits = robot.joint_limits
    inside = np.all(np.asarray(theta) >= limits.lower) and np.all(np.asarray(theta) <= limits.upper)
    return theta if inside else None


def _write_cache(path: Path, theta: tuple[float, ...], urdf: Path) -> None:
    """Write atomically (a temporary file renamed over the entry); a failure is ignored."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".json")
    except OSError:
        return
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump({"theta_rad": list(theta), "urdf": str(urdf)}, handle)
        os.replace(tmp, path)
    except OSError:
        Path(tmp).unlink(missing_ok=True)


_MEMO: dict[str, tuple[float, ...]] = {}


def home_pose(robot: Arm, urdf: Path, locked_joints: tuple[str, ...] = ()) -> HomePose:
    """The home pose of ``robot`` read from ``urdf`` (rules 2 and 3 of the module docstring)."""
    length = reach_m(robot)
    from_srdf = _from_srdf(robot, urdf, length)
    if from_srdf is not None:
        return from_srdf
    key = _cache_key(urdf, robot.frame, locked_joints)
    theta = _MEMO.get(key)
    if theta is None:
        path = home_pose_cache_dir() / f"{key}.json"
        theta = _read_cache(path, robot)
        if theta is None:
            theta = _search(robot, length)
            _write_cache(path, theta, urdf)
        _MEMO[key] = theta
    return HomePose(theta, "manipulability search")
