"""--plant mujoco: MuJoCo's model of the true arm against Pinocchio's, and the same closed loop
on both engines."""

from __future__ import annotations

import dataclasses
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

import rr_toolkit
from rr_toolkit.core.errors import SolverUnavailableError
from rr_toolkit.loop.dynamic_plant import DynamicPlant
from rr_toolkit.loop.plant import make_plant
from rr_toolkit.loop.scenarios import load_scenario, run_scenario
from rr_toolkit.model.registry import load_robot
from rr_toolkit.model.robot import Robot

mujoco = pytest.importorskip("mujoco", reason="pip install 'rr-toolkit[mujoco]'")
from rr_toolkit.loop.mujoco_plant import MujocoPlant  # noqa: E402

ROBOTS = rr_toolkit.robot_names()
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request: pytest.FixtureRequest) -> Robot:
    return load_robot(request.param)


def _mass_and_bias(plant: MujocoPlant, theta: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
    data = plant.mj_data
    data.qpos[:] = theta
    data.qvel[:] = v
    mujoco.mj_forward(plant.mj_model, data)
    inertia = np.zeros((theta.size, theta.size))
    mujoco.mj_fullM(plant.mj_model, data, inertia)
    return inertia, data.qfrc_bias.copy()


def test_mass_matrix_and_bias_forces_equal_pinocchios(robot: Robot) -> None:
    """mj_fullM = CRBA and qfrc_bias = RNEA(θ, θ̇, 0) to 1e-6 at random poses and speeds.

    On perturbed true placements (the plant's, not the URDF's) and with an armature, so both
    the parameters and the armature reach MuJoCo.  Both are exact O(n) algorithms on the same
    numbers: they agree to ~1e-14 (measured), the issue's bar is 1e-6.
    """
    rng = np.random.default_rng(2)
    perturbed = robot.with_true_parameters(robot.true_parameters + rng.normal(0, 0.01, robot.l))
    plant = MujocoPlant(perturbed, armature_kg_m2=0.02)
    pinocchio = perturbed.dynamics_model(perturbed.true_parameters)
    pinocchio.model.armature[:] = 0.02
    for _ in range(20):
        theta = rng.uniform(-math.pi, math.pi, robot.n)
        v = rng.normal(scale=2.0, size=robot.n)
        inertia, bias = _mass_and_bias(plant, theta, v)
        np.testing.assert_allclose(inertia, pinocchio.mass_matrix(theta), rtol=0, atol=1e-6)
        np.testing.assert_allclose(bias, pinocchio.nonlinear_effects(theta, v), rtol=0, atol=1e-6)
    # Different placements make a different arm: the comparison can fail.
    other = robot.dynamics_model(robot.true_parameters)
    assert np.max(np.abs(inertia - other.mass_matrix(theta))) > 1e-4


def _urdf_without_geometry(path: Path, fixed: tuple[str, ...]) -> str:
    """The URDF text with visual and collision elements removed, ``fixed`` joints made fixed."""
    text = re.sub(r"<(visual|collision)\b.*?</\1>", "", path.read_text(), flags=re.S)
    for name in fixed:
        text = re.sub(rf'(<joint name="{name}" type=")\w+(")', r"\1fixed\2", text)
    return text


def _urdf_path(name: str) -> tuple[Path, tuple[str, ...]]:
    if name == "jaco2":
        return ROOT / "robots" / "jaco2_j2n6s300_dh.urdf", ()
    from rr_toolkit.robots import example_robot_data_dir

    if name == "panda":
        urdf = example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"
        return urdf, ("panda_finger_joint1", "panda_finger_joint2")
    return example_robot_data_dir() / "kinova_description" / "robots" / "kinova.urdf", ()


def test_mujocos_own_urdf_import_agrees_with_the_plants_model(robot: Robot) -> None:
    """MuJoCo's URDF parser on the same file (meshes stripped; panda's fingers fixed, as the
    robot locks them at 0) gives the mass matrix and bias of the plant's model: the MJCF the
    plant writes from Pinocchio's reading is the URDF's arm.  1e-6 as above."""
    path, fixed = _urdf_path(robot.name)
    if not path.is_file():
        pytest.skip(f"{path} not installed")
    from_urdf = mujoco.MjModel.from_xml_string(_urdf_without_geometry(path, fixed))
    assert from_urdf.nv == robot.n
    # The same joints in the same order (θ's): MuJoCo's dof i is θ_i.
    names = [from_urdf.joint(i).name for i in range(from_urdf.njnt)]
    pinocchio_names = list(robot.dynamics_model(robot.true_parameters).model.names)[1:]
    assert names == pinocchio_names
    plant = MujocoPlant(robot.with_true_parameters(robot.urdf_parameters))
    data = mujoco.MjData(from_urdf)
    rng = np.random.default_rng(4)
    for _ in range(10):
        theta = rng.uniform(-math.pi, math.pi, robot.n)
        v = rng.normal(size=robot.n)
        data.qpos[:], data.qvel[:] = theta, v
        mujoco.mj_forward(from_urdf, data)
        inertia = np.zeros((robot.n, robot.n))
        mujoco.mj_fullM(from_urdf, data, inertia)
        expected_inertia, expected_bias = _mass_and_bias(plant, theta, v)
        np.testing.assert_allclose(inertia, expected_inertia, rtol=0, atol=1e-6)
        np.testing.assert_allclose(data.qfrc_bias, expected_bias, rtol=0, atol=1e-6)


def test_the_same_closed_loop_on_both_engines_agrees() -> None:
    """1 s of the chapter's regulation (exact solver, saturated start) on both dynamic plants.

    Tolerance.  Both apply the same held τ with the same semi-implicit Euler step (MuJoCo's
    implicitfast is that step when no damping or actuator derivative is present: jaco2 has no
    friction); they differ only in how θ̈ = M⁻¹(τ − h) is evaluated (ABA vs MuJoCo's sparse
    factorisation), each backward stable: |δθ̈| ≤ κ(M)·eps·|θ̈| ≈ 2e4 · 2.2e-16 · 3e3 rad/s²
    ≈ 1.3e-8 rad/s² per inner step (κ ≤ 2e4 measured on these robots, |θ̈| ≤ 3e3 rad/s² while
    the servo saturates).  The servo (pole −ω, ω = 188 s⁻¹) keeps the velocity difference
    near δθ̈/ω ≈ 7e-11 rad/s, so over T = 1 s |δθ| ≲ 7e-11 rad; the position loop and the QP
    above it feed that back at most with a gain of e^{kT} ≈ 3e3 (k = 8 s⁻¹) before the error
    converges: 2e-7 rad.  The test allows 1e-6 rad on θ (measured: 5e-10), and 1e-6 m on x.
    A wrong integrator moves θ by more than that within 0.1 s (the next test).
    """
    base = dataclasses.replace(load_scenario("regulation"), duration_s=1.0)
    logs = {
        p: run_scenario(dataclasses.replace(base, plant=p), "exact")[0]
        for p in ("dynamic", "mujoco")
    }
    pin_log, mj_log = logs["dynamic"], logs["mujoco"]
    assert pin_log.meta["plant"] == "dynamic" and mj_log.meta["plant"] == "mujoco"
    np.testing.assert_allclose(mj_log.theta, pin_log.theta, rtol=0, atol=1e-6)
    np.testing.assert_allclose(mj_log.x, pin_log.x, rtol=0, atol=1e-6)
    assert np.max(np.abs(pin_log.theta[-1] - pin_log.theta[0])) > 0.1  # the arm did move


def test_a_wrong_engine_setting_shows_in_the_comparison() -> None:
    """RK4 in MuJoCo against Euler in Pinocchio: the comparison above would catch it."""
    robot = load_robot("jaco2")
    pin_plant = DynamicPlant(robot, torque_limits="none", gravity="true")
    mj_plant = MujocoPlant(robot, torque_limits="none", gravity="true", integrator="rk4")
    u = np.array([2.0, -2.0, 2.0, -2.0, 2.0, -2.0])
    for _ in range(100):
        a, b = pin_plant.step(u, 1e-3), mj_plant.step(u, 1e-3)
    assert np.max(np.abs(a - b)) > 1e-6


def test_torque_limits_hold_on_mujoco(robot: Robot) -> None:
    """The torque MuJoCo's arm received, recovered from its step, stays within the limits.

    Without friction implicitfast is semi-implicit Euler: M(θ)(θ̇⁺ − θ̇)/h + bias = τ, so the
    recovered τ carries roundoff ~eps·|θ̇|/h·|M| ≈ 1e-11 N·m (the 1e-9 margin).
    """
    plant = MujocoPlant(robot, friction_Nms_per_rad=0.0)
    limits = plant.torque_limits_Nm
    h = 1.0 / plant.inner_rate_hz
    plant.reset(robot.default_theta)
    command = np.where(np.arange(robot.n) % 2 == 0, 2.0, -2.0)
    worst = np.zeros(robot.n)
    for _ in range(800):
        theta, v = plant.theta, plant.velocity
        inertia, bias = _mass_and_bias_at(plant, theta, v)
        plant.step(command, h)
        applied = inertia @ ((plant.velocity - v) / h) + bias
        worst = np.maximum(worst, np.abs(applied))
    assert np.all(worst <= limits + 1e-9), (worst, limits)
    assert plant.statistics().time_scaled_s > 0  # the limits were reached, not just respected


def _mass_and_bias_at(
    plant: MujocoPlant, theta: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, ...]:
    """M and bias at (θ, θ̇) on a scratch MjData (the plant's own state is left alone)."""
    data = mujoco.MjData(plant.mj_model)
    data.qpos[:], data.qvel[:] = theta, v
    mujoco.mj_forward(plant.mj_model, data)
    inertia = np.zeros((theta.size, theta.size))
    mujoco.mj_fullM(plant.mj_model, data, inertia)
    return inertia, data.qfrc_bias.copy()


def test_without_mujoco_the_plant_names_the_install_command(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError
    with pytest.raises(SolverUnavailableError, match=r"pip install 'rr-toolkit\[mujoco\]'"):
        make_plant("mujoco", load_robot("jaco2"))
