"""The compiled serial-chain kinematics (rr_toolkit.model.chain) against Pinocchio, to 1e-12.

Every built-in robot, every URDF example-robot-data ships (by path: every file Pinocchio reads,
its last frame on its last joint, every joint-placement translation a parameter; branched
models included), and hand-built chains of every supported joint type; a model with a joint the
chain does not take, and a chain that disagrees with Pinocchio, keep the Pinocchio path and say
why.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from rr_toolkit.robots import example_robot_data_dir

from rr_toolkit import load_robot, robot_names
from rr_toolkit.core.errors import RRToolkitError
from rr_toolkit.model.chain import (
    AXIS,
    CHAIN_TOLERANCE,
    PARENT,
    SUPPORTED_JOINTS,
    THETA,
    SerialChain,
    pinocchio_configuration,
)

#: Random configurations per model in these tests (another seed than the build's check).
CONFIGURATIONS = 5


@dataclass(frozen=True)
class _Slot:
    """A parameter slot: translation ``axis`` of joint ``index``'s placement (or the frame's)."""

    is_frame: bool
    index: int
    axis: int
    parent_joint: int


def _every_translation(model: pin.Model, frame_id: int) -> list[_Slot]:
    """Every joint placement's translation components, then the frame's (as by path)."""
    slots = [
        _Slot(False, j, k, int(model.parents[j])) for j in range(1, model.njoints) for k in range(3)
    ]
    parent = int(model.frames[frame_id].parentJoint)
    return slots + [_Slot(True, frame_id, k, parent) for k in range(3)]


def _close(mine: np.ndarray, reference: np.ndarray) -> None:
    """Equal to :data:`CHAIN_TOLERANCE` (absolute)."""
    np.testing.assert_allclose(mine, reference, rtol=0, atol=CHAIN_TOLERANCE)


def _pinocchio_answers(
    model: pin.Model, frame_id: int, theta: np.ndarray, u: np.ndarray, chain: SerialChain
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Position, rotation, 6-row frame Jacobian and Y (from body velocities) by Pinocchio."""
    data = model.createData()
    q = pinocchio_configuration(model, theta)
    pin.computeJointJacobians(model, data, q)
    pin.forwardKinematics(model, data, q, u)
    placement = pin.updateFramePlacement(model, data, frame_id)
    jac = pin.getFrameJacobian(model, data, frame_id, pin.LOCAL_WORLD_ALIGNED)
    y = np.zeros((6, chain.l))
    rows = chain.array[chain.frame_row + 1 :, PARENT:THETA].astype(int).tolist()
    for c, (body, axis) in enumerate(rows):
        rotation = data.oMi[body].rotation
        y[:3, c] = np.cross(rotation @ data.v[body].angular, rotation[:, axis])
    return placement.translation.copy(), placement.rotation.copy(), jac, y


def _assert_equal_to_pinocchio(model: pin.Model, frame_id: int, chain: SerialChain) -> None:
    """The chain's four answers equal Pinocchio's at random θ, u (nominal placements)."""
    rng = np.random.default_rng(7)
    for _ in range(CONFIGURATIONS):
        theta = rng.uniform(-np.pi, np.pi, model.nv)
        u = rng.uniform(-1.0, 1.0, model.nv)
        x, rotation, jac, y = _pinocchio_answers(model, frame_id, theta, u, chain)
        mine_x, mine_r, mine_j = chain.pose_and_jacobian(theta)
        _close(mine_x, x)
        _close(chain.position(theta), x)
        _close(mine_r, rotation)
        _close(mine_j, jac)
        _close(chain.jacobian(theta), jac[:3])
        _close(chain.regressor(theta, u, 6), y)


# ------------------------------------------------------------------------ the built-in robots
@pytest.mark.parametrize("name", robot_names())
def test_every_built_in_robot_is_a_compiled_chain_equal_to_the_robot(name: str) -> None:
    """FK, rotation, both Jacobians and both regressors equal the Robot's Pinocchio path.

    With the true parameters and with perturbed ones (written into both paths).
    """
    robot = load_robot(name)
    chain = SerialChain.from_model(robot.pinocchio_model, robot.frame_id, robot._slots)
    assert chain.reason == ""
    rng = np.random.default_rng(3)
    for params in (robot.true_parameters, robot.true_parameters + rng.normal(0, 0.01, robot.l)):
        array = chain.with_parameters(params)
        np.testing.assert_array_equal(chain.parameters(array), params)
        for _ in range(CONFIGURATIONS):
            theta = rng.uniform(-np.pi, np.pi, robot.n)
            u = rng.uniform(-2.0, 2.0, robot.n)
            x, rotation, jac = chain.pose_and_jacobian(theta, array)
            _close(x, robot.position(theta, params))
            _close(rotation, robot.rotation(theta, params))
            _close(jac, robot.frame_jacobian(theta, params))
            _close(chain.jacobian(theta, array), robot.jacobian(theta, params))
            _close(chain.regressor(theta, u), robot.regressor(theta, u))
            _close(chain.regressor(theta, u, 6), robot.pose_regressor(theta, u))
            # (2.3): J(θ, a) u = Y(θ, u) a
            _close(chain.jacobian(theta, array) @ u, chain.regressor(theta, u) @ params)


# ------------------------------------------------------------- example-robot-data by path
def _urdfs() -> list[Path]:
    try:
        root = example_robot_data_dir()
    except RRToolkitError:
        return []
    return sorted(root.rglob("*.urdf"))


URDFS = _urdfs()


@pytest.mark.parametrize("path", URDFS, ids=[f"{p.parent.parent.name}/{p.name}" for p in URDFS])
def test_every_example_robot_data_urdf_is_compiled_or_says_why(path: Path) -> None:
    """Each URDF's last frame: a chain equal to Pinocchio, or a joint type the reason names."""
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (ValueError, RuntimeError) as exc:
        pytest.skip(f"Pinocchio cannot read it: {str(exc).splitlines()[0]}")
    if model.njoints < 2:
        pytest.skip("no joint")
    frame_id = max(f for f in range(len(model.frames)) if model.frames[f].parentJoint > 0)
    chain = SerialChain.from_model(model, frame_id, _every_translation(model, frame_id))
    kinds = {model.joints[j].shortname() for j in range(1, model.njoints)}
    if not kinds <= set(SUPPORTED_JOINTS):
        assert "the compiled chain takes only" in chain.reason
        return
    assert chain.reason == ""
    _assert_equal_to_pinocchio(model, frame_id, chain)


def test_the_urdfs_include_the_arms_and_a_branched_model() -> None:
    """The parametrization is not vacuous: the arms, and a tree (several legs), are there."""
    if not URDFS:
        pytest.skip("example-robot-data is not installed")
    names = {p.name for p in URDFS}
    assert {"ur5_robot.urdf", "panda.urdf", "kinova.urdf", "solo12.urdf"} <= names


# ------------------------------------------------------------------- hand-built models
def _hand_built(joints: list[tuple[int, pin.JointModel]]) -> tuple[pin.Model, int]:
    """A model of ``(parent, joint)`` pairs with random placements, and a frame on the last."""
    rng = np.random.default_rng(11)
    model = pin.Model()
    for i, (parent, joint) in enumerate(joints):
        placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3) * 0.2)
        model.addJoint(parent, joint, placement, f"j{i}")
    frame = pin.Frame("tool", model.njoints - 1, 0, pin.SE3.Random(), pin.FrameType.OP_FRAME)
    return model, model.addFrame(frame)


def test_every_supported_joint_type_and_a_branch_are_equal_to_pinocchio() -> None:
    """Revolute (aligned, unaligned, continuous), prismatic (aligned, unaligned), a side branch."""
    axis = np.array([0.0, 0.6, 0.8])
    joints = [
        (0, pin.JointModelRX()),
        (1, pin.JointModelRevoluteUnaligned(axis)),
        (2, pin.JointModelPY()),
        (2, pin.JointModelRZ()),  # a side branch off joint 2: zero Jacobian column
        (3, pin.JointModelRUBZ()),
        (5, pin.JointModelPrismaticUnaligned(axis)),
        (6, pin.JointModelRevoluteUnaligned(axis[::-1].copy())),
        (7, pin.JointModelPX()),
        (8, pin.JointModelRUBX()),
        (9, pin.JointModelRY()),
        (10, pin.JointModelPZ()),
    ]
    model, frame_id = _hand_built(joints)
    chain = SerialChain.from_model(model, frame_id, _every_translation(model, frame_id))
    assert chain.reason == ""
    _assert_equal_to_pinocchio(model, frame_id, chain)
    assert not chain.jacobian(np.ones(model.nv))[:, 3].any()  # the branch's column


def test_an_unsupported_joint_keeps_the_pinocchio_path_and_says_why() -> None:
    """A helical joint is 1-DOF but not revolute or prismatic: the chain names it."""
    model, frame_id = _hand_built([(0, pin.JointModelRZ()), (1, pin.JointModelHX(0.1))])
    chain = SerialChain.from_model(model, frame_id)
    assert not chain.supported
    assert "'j1' is a JointModelHX" in chain.reason and "JointModelRZ" in chain.reason


def test_a_chain_that_disagrees_with_pinocchio_says_so() -> None:
    """The check at build compares with Pinocchio: a wrong axis is reported, not used."""
    model, frame_id = _hand_built([(0, pin.JointModelRZ()), (1, pin.JointModelRY())])
    chain = SerialChain.from_model(model, frame_id)
    assert chain.supported
    chain.array[2, AXIS : AXIS + 3] = (0.0, 0.0, 1.0)  # joint 2 turned about z instead of y
    reason = chain.check(model, frame_id)
    assert reason.startswith("the compiled position differs from Pinocchio's by")
